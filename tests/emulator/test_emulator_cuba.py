"""``cuba_step`` and the synapse ops against Lava's own fixed-point process-model code.

Lava's model classes are instantiated without a runtime and their methods called on the same
integers (fast: no processes), over the whole int32 range where Lava's arithmetic wraps.
"""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from snn_deploy.emulator.cuba import cuba_step, wrap_int
from snn_deploy.emulator.synapse import (
    conv_synapse,
    dense_synapse,
    netx_dense_weights,
)

SHAPE = (4, 3, 2)


def lava_lif_step(u, v, a_in, du, dv, bias_mant, vth):
    """Lava's PyLifModelBitAcc.run_spk body, on its own methods (bias_exp 6 as netx sets)."""
    from lava.proc.lif.models import PyLifModelBitAcc

    m = PyLifModelBitAcc({})
    m.u, m.v = u.copy(), v.copy()
    m.du, m.dv, m.vth = du, dv, vth
    m.bias_mant = bias_mant.astype(np.int16)
    m.bias_exp = np.full(bias_mant.shape, 6, np.int16)
    m.scale_bias()
    m.scale_threshold()
    m.subthr_dynamics(activation_in=a_in.copy())
    s = m.spiking_activation()
    m.reset_voltage(s)
    return m.u, m.v, s


@pytest.mark.lava
@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), wide=st.booleans())
def test_cuba_step_equals_lava_lif_model(seed, wide):
    rng = np.random.default_rng(seed)
    lim = 2**31 if wide else 2**23
    u = rng.integers(-lim, lim, SHAPE).astype(np.int32)
    v = rng.integers(-(2**23) + 1, 2**23, SHAPE).astype(np.int32)
    a_in = rng.integers(-lim, lim, SHAPE).astype(np.int32)
    du = int(rng.choice([-1, 4095, rng.integers(-1, 4096)]))
    dv = int(rng.choice([0, 4096, rng.integers(0, 4097)]))
    bias = rng.integers(-(2**15), 2**15, SHAPE)
    vth = int(rng.choice([0, 2**17 - 1, rng.integers(0, 2**17)]))
    ref_u, ref_v, ref_s = lava_lif_step(u, v, a_in, du, dv, bias, vth)
    got_u, got_v, got_s = cuba_step(
        torch.from_numpy(u), torch.from_numpy(v), torch.from_numpy(a_in), du, dv,
        torch.from_numpy(bias), 6, vth,
    )  # fmt: skip
    assert np.array_equal(got_u.numpy(), ref_u)
    assert np.array_equal(got_v.numpy(), ref_v)
    assert np.array_equal(got_s.numpy(), ref_s)


def test_cuba_step_documented_corner_cases():
    z = torch.zeros(4, dtype=torch.int64)
    # a_in << 6 = 2**23 + 64: one wrap, to -2**23 + 64 (u is not clipped, v is)
    a = torch.tensor([2**17 + 1, 2**17, -(2**17), 3 * 2**17])
    u, v, s = cuba_step(z, z, a, 4095, 0, 0, 6, 2**18)  # vth beyond 17 bits: no spike
    assert u.tolist() == [-(2**23) + 64, 2**23, 2**23, 3 * 2**23 - 2**24]
    assert v.tolist() == [-(2**23) + 64, 2**23 - 1, 2**23 - 1, 2**23 - 1]
    # threshold is strict: v == vth << 6 does not fire
    u, v, s = cuba_step(z[:1], z[:1], torch.tensor([10]), 4095, 0, 0, 6, 10)
    assert not s.item() and v.item() == 640
    u, v, s = cuba_step(z[:1], z[:1], torch.tensor([11]), 4095, 0, 0, 6, 10)
    assert s.item() and v.item() == 0 and u.item() == 704
    # decay rounds toward zero; bias_mant wraps at int16
    u, v, s = cuba_step(torch.tensor([-4097]), torch.tensor([5]), torch.tensor([0]), 2047, 2048,
                        40000, 6, 10**5)  # fmt: skip
    assert u.item() == -2048  # trunc(-4097 * 2048 / 4096)
    assert v.item() == 2 + -2048 + (40000 - 65536) * 64
    # reset zeroes u and v before the dynamics
    u, v, s = cuba_step(torch.tensor([100]), torch.tensor([100]), torch.tensor([1]), -1, 0, 0, 6,
                        10, reset=True)  # fmt: skip
    assert (u.item(), v.item()) == (64, 64)


def test_wrap_int():
    x = torch.tensor([2**23, -(2**23) - 1, 5, 2**31 + 7])
    assert wrap_int(x, 24).tolist() == [-(2**23), 2**23 - 1, 5, 7]


@pytest.mark.lava
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), graded=st.sampled_from([0, 8, 32]))
def test_conv_synapse_equals_lava_conv(seed, graded):
    from lava.proc.conv import utils

    rng = np.random.default_rng(seed)
    c_in = int(rng.integers(1, 4))
    groups = int(rng.choice([1, c_in]))
    c_out = groups * int(rng.integers(1, 3))
    kx, ky = (int(k) for k in rng.integers(1, 4, 2))
    x, y = (int(n) for n in rng.integers(5, 9, 2))
    stride, pad, dil = rng.integers(1, 3, 2), rng.integers(0, 2, 2), rng.integers(1, 3, 2)
    lim = {0: 1, 8: 2**8, 32: 2**31}[graded]
    s = rng.integers(-lim, lim, (x, y, c_in)) * (rng.random((x, y, c_in)) < 0.5)
    w_lava = rng.integers(-256, 256, (c_out, kx, ky, c_in // groups)).astype(np.int32)
    with np.errstate(invalid="ignore"):
        ref = utils.signed_clamp(utils.conv(
            (s if graded else s != 0).astype(np.int32), w_lava, (kx, ky), stride, pad, dil,
            groups), bits=24)  # fmt: skip
    # the HDF5 kernel (out, in, ky, kx) that netx turns into w_lava (flip + transpose)
    w_h5 = w_lava.transpose(0, 3, 2, 1)[:, :, ::-1, ::-1].copy()
    got = conv_synapse(
        torch.from_numpy(s.transpose(2, 1, 0)[None].copy()), torch.from_numpy(w_h5),
        tuple(stride[::-1]), tuple(pad[::-1]), tuple(dil[::-1]), groups, graded,
    )  # fmt: skip
    assert np.array_equal(got[0].numpy().transpose(2, 1, 0), ref)


@pytest.mark.lava
@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_netx_dense_weights_equal_netx_and_lava(seed):
    from lava.lib.dl.netx.utils import optimize_weight_bits
    from lava.utils.weightutils import clip_weights, determine_sign_mode, truncate_weights

    rng = np.random.default_rng(seed)
    lo, hi = sorted(int(b) for b in rng.integers(-400, 400, 2))
    w = rng.integers(lo, hi + 1, (3, 5)) * int(rng.choice([1, 2, 4]))
    with contextlib.redirect_stdout(io.StringIO()), np.errstate(divide="ignore"):
        try:
            shifted, bits, exp, _ = optimize_weight_bits(w)
        except (OverflowError, ValueError):
            with pytest.raises(ValueError):
                netx_dense_weights(w)
            return
    mode = determine_sign_mode(shifted.astype(np.int32))
    ref = truncate_weights(clip_weights(shifted.astype(np.int32), mode, num_bits=8), mode, bits)
    got = netx_dense_weights(w)
    assert (got.weight_exp, got.num_weight_bits) == (exp, bits)
    assert np.array_equal(got.weights, ref)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), graded=st.booleans())
def test_dense_synapse_equals_lava_dense(seed, graded):
    rng = np.random.default_rng(seed)
    w = rng.integers(-256, 256, (4, 6)).astype(np.int32)
    weight_exp = int(rng.integers(-7, 3))
    lim = 2**31 if graded else 2
    s = rng.integers(-lim if graded else 0, lim, 6).astype(np.int32)
    # PyDenseModelBitAcc.run_spk's accumulate-and-shift
    with np.errstate(over="ignore"):
        acc = w.dot(s) if graded else w[:, s.astype(bool)].sum(axis=1)
        ref = np.left_shift(acc, weight_exp) if weight_exp > 0 else np.right_shift(acc, -weight_exp)
    ref = ref.astype(np.int32)  # the int32 channel to the neuron
    got = dense_synapse(torch.from_numpy(s)[None], torch.from_numpy(w), weight_exp, 8 * graded)
    assert np.array_equal(got[0].numpy(), ref)
