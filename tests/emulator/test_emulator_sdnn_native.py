"""The C kernels of the graded emulator (``sdnn_run``, ``sparse_conv_i32``, ``delay_dense_step``)
against its pure torch / numpy paths, and the neuron kernel against Lava's own SDN model methods
over the whole int32 range: equality of every layer's outputs and state, never tolerances."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from snn_deploy.emulator import Emulator, native
from snn_deploy.emulator.sigma_delta import SigmaDeltaStateNumpy, sigma_delta_step_numpy
from snn_deploy.errors import UserError
from snn_deploy.netx import (
    ConvBlock,
    DenseBlock,
    InputBlock,
    SdnnNeuron,
    SigmaDeltaParams,
    read_netx,
    write_netx,
)
from snn_deploy.netx.testing import lava_dl_test_data, random_sdnn_case

pytestmark = pytest.mark.skipif(not native.available(), reason="no C compiler")

RECORD = ("s", "sigma", "act", "residue", "u", "v")
NETX_TESTS = lava_dl_test_data("pilotnet_sdnn")
NDNS = Path(__file__).resolve().parents[3] / "shared/anchors/ndns/sdnn_delays.net"
INT32 = np.iinfo(np.int32)


def _assert_equal(a, b, where) -> None:
    for i, (la, lb) in enumerate(zip(a.layers, b.layers, strict=True)):
        for name in RECORD:
            va, vb = getattr(la, name), getattr(lb, name)
            assert (va is None) == (vb is None), (where, i, name)
            if va is not None:
                assert va.dtype == vb.dtype and np.array_equal(va, vb), (where, i, name)


def _native_equals_fallback(specs, inputs, steps: int, schedules=("layer", "step")) -> None:
    """Every mode and schedule, single and batched: native == numpy neurons == torch neurons."""
    for mode in ("dense", "sparse"):
        for schedule in schedules:
            kw = dict(mode=mode, schedule=schedule)
            fast = Emulator(specs, native=True, **kw)
            assert fast.native and any(layer.native for layer in fast.layers)
            slow = [Emulator(specs, native=False, numpy_neurons=numpy_neurons, **kw)
                    for numpy_neurons in (True, False)]  # fmt: skip
            for x in inputs:
                want = fast.run(steps, input_spikes=x, record=RECORD)
                for emu in slow:
                    got = emu.run(steps, input_spikes=x, record=RECORD)
                    _assert_equal(want, got, (mode, schedule, x.ndim))


@pytest.mark.skipif(NETX_TESTS is None, reason="lava-dl's netx test data is absent")
def test_pilotnet_sdnn_native_equals_the_fallback():
    root = NETX_TESTS / "gts/pilotnet_sdnn"
    specs = Emulator.from_netx(root / "network.net").specs
    x = np.load(root / "input.npy")
    batch = np.stack([x, np.roll(x, 5, axis=0), -x])
    _native_equals_fallback(specs, (x, batch), 10)
    # and against lava-dl's recorded Lava output, through the kernels
    trace = Emulator(specs, native=True, mode="sparse").run(9, input_spikes=x)
    gt = np.load(root / "output.npy")
    assert np.array_equal(trace.layers[-1].s[..., : gt.shape[-1]], gt)


@pytest.mark.parametrize("seed", range(4))
def test_kernels_split_over_threads_give_the_same_integers(tmp_path, monkeypatch, seed):
    """Frames split over two threads (every call, however small), each frame written once."""
    monkeypatch.setattr(native, "PARALLEL_MIN_WORK", 1)
    net = tmp_path / "n.net"
    kw, inputs = random_sdnn_case(net, seed, ("input", "conv")[seed % 2])
    specs = list(read_netx(net, params=True, **kw).layers)
    x = inputs["input_spikes"]
    batch = np.stack([x, np.roll(x, 1, axis=-1), -x])
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        _native_equals_fallback(specs, (batch,), 5, schedules=("layer",))
    finally:
        torch.set_num_threads(threads)


@pytest.mark.skipif(not NDNS.is_file(), reason="the N-DNS anchors are absent")
def test_ndns_with_delays_native_equals_the_fallback():
    specs = Emulator.from_netx(NDNS).specs
    emu = Emulator(specs, native=True)
    assert all(layer.delayed.native for layer in emu.layers if layer.delayed is not None)
    rng = np.random.default_rng(7)
    x = np.cumsum(rng.integers(-300, 301, size=(257, 8)), axis=-1)
    _native_equals_fallback(specs, (x, np.stack([x, -x])), 70, schedules=("step",))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), first=st.sampled_from(["input", "conv", "dense"]),
       delays=st.booleans(), recurrent=st.booleans())  # fmt: skip
def test_random_sdnn_native_equals_the_fallback(tmp_path_factory, seed, first, delays, recurrent):
    net = tmp_path_factory.mktemp("native") / "n.net"
    kw, inputs = random_sdnn_case(net, seed, first, delays=delays, recurrent=recurrent)
    specs = list(read_netx(net, params=True, **kw).layers)
    try:
        Emulator(specs)
    except UserError:  # a delay beyond netx's 62, refused by every path
        assume(False)
    x = inputs["input_spikes"]
    _native_equals_fallback(specs, (x, np.stack([x, np.roll(x, 1, axis=-1)])), x.shape[-1] + 3)


@pytest.mark.parametrize("height", [80, 100, 110, 1000])
def test_int32_synapses_near_their_bounds(tmp_path, height):
    """Positive weights and inputs whose sums pass 2**23 (the conv's 24-bit wrap fires; the
    dense mode's float32 convolution up to 2**24, beyond it the exact fallback) and 2**31 (the
    C scatter's int32 bound: the exact fallback)."""
    conv = ConvBlock((4, 3, 3), np.full((3, 2, 3, 3), 127), SdnnNeuron(vth=0))
    dense = DenseBlock(np.full((5, 36), 127), SdnnNeuron(vth=0), flatten=True)
    write_netx(tmp_path / "n.net", [InputBlock((6, 5, 2), SdnnNeuron(vth=0)), conv, dense])
    specs = list(read_netx(tmp_path / "n.net", params=True).layers)
    steps = np.concatenate([np.full((6, 5, 2, 1), height), np.zeros((6, 5, 2, 2), int)], -1)
    x = steps + np.random.default_rng(height).integers(0, 3, size=(6, 5, 2, 3))
    sums = Emulator(specs, native=False).run(3, input_spikes=x, record=("sigma",))
    if height in (100, 110):  # the wrap fired: sigma of the first step went negative
        assert sums.layers[1].sigma[..., 1].min() < 0
    _native_equals_fallback(specs, (x, np.stack([x, x // 2])), 5)


@pytest.mark.parametrize("c_in, c_out", [(18, 32), (70, 64), (17, 64), (16, 36)])
@pytest.mark.parametrize("top", [0, 30000, 40000])  # 0: binary input spikes
def test_wide_convs_native_equals_the_fallback(tmp_path, c_in, c_out, top):
    """The C scatter's per-pixel forms (c_out 32 or 64: int32 rows held in registers; int16
    channel pairs where every |input| < 2**15, even c_in) on inputs of either sign."""
    rng = np.random.default_rng(c_in * 1000 + top)
    weight = rng.integers(-20, 21, size=(c_out, c_in, 3, 3))
    block = ConvBlock((4, 5, c_out), weight, SdnnNeuron(vth=int(rng.integers(0, 3))))
    write_netx(tmp_path / "w.net", [block])
    bits = 16 if top else 0
    net = read_netx(tmp_path / "w.net", params=True, input_shape=(6, 7, c_in),
                    input_message_bits=bits)  # fmt: skip
    x = rng.integers(-top, top + 1, size=(6, 7, c_in, 4)) if top else rng.random((6, 7, c_in, 4))
    x = np.where(rng.random(x.shape) < 0.5, 0, x if top else x < 0.5).astype(np.int64)
    _native_equals_fallback(list(net.layers), (x, np.stack([x, -x])), 6)


def _extreme_int32(rng, shape) -> np.ndarray:
    """int32 values where Lava's arithmetic wraps: the limits, near them, small and large."""
    pool = np.array([INT32.min, INT32.min + 1, INT32.max, INT32.max - 1, 0, 1, -1, 2**23, -(2**23),
                     2**19, -(2**19)], np.int64)  # fmt: skip
    values = rng.integers(INT32.min, INT32.max, size=shape, endpoint=True)
    small = rng.integers(-5000, 5000, size=shape)
    pick = rng.integers(0, 3, size=shape)
    out = np.where(pick == 0, rng.choice(pool, size=shape), np.where(pick == 1, small, values))
    return out.astype(np.int32)


def _run_kernel(process, e, state_exp, vth, bias, inputs, state, split=False):
    """The C kernel over ``inputs`` (T, frames, n) in one call: (messages, states, max);
    ``split``: the frames over two threads, however few."""
    t_state = tuple(torch.from_numpy(v.copy()) for v in state)
    kernel = native.SdnnNeurons(process, e, state_exp, t_state, torch.from_numpy(bias), vth)
    s = torch.empty(inputs.shape, dtype=torch.int32)
    rec = tuple(torch.empty(inputs.shape, dtype=torch.int32) for _ in range(3))
    a = torch.from_numpy(inputs)
    threads, min_work = torch.get_num_threads(), native.PARALLEL_MIN_WORK
    if split:
        torch.set_num_threads(2)
        native.PARALLEL_MIN_WORK = 1
    try:
        got_max = kernel(a[0], a[1:], s, rec)
    finally:
        torch.set_num_threads(threads)
        native.PARALLEL_MIN_WORK = min_work
    return s.numpy(), [r.numpy() for r in rec], got_max


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       process=st.sampled_from(["delta", "sigma", "sigma_delta"]),
       e_state=st.sampled_from([(12, 6), (0, 0), (31, 31), (7, 3), (20, 0)]))  # fmt: skip
def test_sdnn_kernel_equals_the_numpy_step_over_int32(seed, process, e_state):
    rng = np.random.default_rng(seed)
    e, state_exp = e_state
    frames, n, steps = int(rng.integers(1, 4)), int(rng.integers(1, 40)), int(rng.integers(1, 6))
    vth = int(_extreme_int32(rng, ()))
    bias = _extreme_int32(rng, (frames, n) if rng.random() < 0.5 else (n,))
    state = tuple(_extreme_int32(rng, (frames, n)) for _ in range(3))
    inputs = _extreme_int32(rng, (steps, frames, n))
    split = frames > 1 and rng.random() < 0.5
    s, rec, got_max = _run_kernel(process, e, state_exp, vth, bias, inputs, state, split)
    params = SigmaDeltaParams(process, 0, np.zeros(n, np.int32), 16, e - state_exp, state_exp)
    ref = SigmaDeltaStateNumpy(*(v.copy() for v in state))
    for k in range(steps):
        want = sigma_delta_step_numpy(ref, inputs[k], params, np.int32(vth), bias)
        assert np.array_equal(s[k], want), k
        names = ("sigma", "act", "residue") if process != "delta" else ("act", "residue")
        for name in names:
            assert np.array_equal(rec[("sigma", "act", "residue").index(name)][k],
                                  getattr(ref, name)), (k, name)  # fmt: skip
    assert got_max == int(np.abs(s.astype(np.int64)).max())


@pytest.mark.lava
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), process=st.sampled_from(["delta", "sigma_delta"]))
def test_sdnn_kernel_equals_lavas_own_model_methods(seed, process):
    """Lava's PyDeltaModelFixed / PySigmaDeltaModelFixed step bodies, called without a runtime
    on the same int32 values (the state they hold, ``vth`` and ``bias`` as the process scaled
    them)."""
    from lava.proc.sdn.models import PyDeltaModelFixed, PySigmaDeltaModelFixed
    from lava.proc.sdn.process import ActivationMode

    rng = np.random.default_rng(seed)
    n, steps, e, state_exp = int(rng.integers(1, 30)), 4, 12, 6
    vth = int(_extreme_int32(rng, ()))
    bias = _extreme_int32(rng, (n,))
    state = tuple(_extreme_int32(rng, (1, n)) for _ in range(3))
    inputs = _extreme_int32(rng, (steps, 1, n))
    s, rec, _ = _run_kernel(process, e, state_exp, vth, bias, inputs, state)
    if process == "delta":
        m = PyDeltaModelFixed({})
    else:
        m = PySigmaDeltaModelFixed({"act_mode": ActivationMode.RELU})
        m.bias = bias.copy()
    m.sigma, m.act, m.residue = (v[0].copy() for v in state)
    m.vth, m.cum_error = np.int32(vth), False
    m.spike_exp, m.state_exp = np.int32(e - state_exp), np.int32(state_exp)
    for k in range(steps):
        with np.errstate(over="ignore"):
            if process == "delta":  # PyDeltaModelFixed.run_spk without its ports
                a = np.left_shift(inputs[k, 0], m.spike_exp + m.state_exp)
                out = m.delta_dynamics(a)
                m.act = a
            else:
                out = m.dynamics(inputs[k, 0])
            out = np.right_shift(out, m.state_exp)
        assert np.array_equal(s[k, 0], out), k
        assert np.array_equal(rec[1][k, 0], m.act) and np.array_equal(rec[2][k, 0], m.residue)
        if process != "delta":
            assert np.array_equal(rec[0][k, 0], m.sigma)


def test_an_empty_batch_is_refused_by_every_path(tmp_path):
    net = tmp_path / "n.net"
    kw, inputs = random_sdnn_case(net, 1, "input")
    specs = list(read_netx(net, params=True, **kw).layers)
    x = inputs["input_spikes"][None][:0]
    for use_native in (True, False):
        with pytest.raises(UserError, match="a batch of no frames"):
            Emulator(specs, native=use_native).run(3, input_spikes=x)


def test_without_native_kernels_the_default_is_the_fallback(tmp_path):
    """With SNN_DEPLOY_NO_NATIVE the graded emulator takes its torch / numpy paths by default,
    and gives the integers the kernels give."""
    net = tmp_path / "n.net"
    kw, inputs = random_sdnn_case(net, 3, "conv")
    x = inputs["input_spikes"]
    np.save(tmp_path / "x.npy", x)
    code = (
        "import sys, numpy as np\n"
        "from snn_deploy.emulator import Emulator\n"
        "from snn_deploy.netx import read_netx\n"
        f"specs = list(read_netx(sys.argv[1], params=True, **{kw!r}).layers)\n"
        "emu = Emulator(specs, mode='sparse')\n"
        "assert not emu.native and not any(layer.native for layer in emu.layers)\n"
        f"trace = emu.run(9, input_spikes=np.load(sys.argv[2]), record={RECORD!r})\n"
        "np.savez(sys.argv[3], *[getattr(layer, v) for layer in trace.layers for v in "
        f"{RECORD!r} if getattr(layer, v) is not None])\n"
    )
    env = {**os.environ, native.DISABLE_ENV: "1"}
    out = tmp_path / "fallback.npz"
    subprocess.run([sys.executable, "-c", code, str(net), str(tmp_path / "x.npy"), str(out)],
                   env=env, check=True)  # fmt: skip
    specs = list(read_netx(net, params=True, **kw).layers)
    emu = Emulator(specs, mode="sparse")
    assert emu.native
    trace = emu.run(9, input_spikes=x, record=RECORD)
    want = [getattr(layer, v) for layer in trace.layers for v in RECORD
            if getattr(layer, v) is not None]  # fmt: skip
    with np.load(out) as got:
        assert len(got.files) == len(want)
        for i, w in enumerate(want):
            assert np.array_equal(got[f"arr_{i}"], w), i


def test_conv2d_exact_stays_exact_where_torch_would_take_nnpack():
    """Without oneDNN (a spatial size of 1) torch gives batches of 16 or more to NNPACK, whose
    Winograd convolution rounds; conv2d_exact keeps float32 integer sums exact there."""
    from snn_deploy.emulator.synapse import conv2d_exact

    rng = np.random.default_rng(0)
    x = torch.as_tensor(rng.integers(-16000, 16000, size=(18, 2, 1, 4)))
    w = torch.as_tensor(rng.integers(-128, 128, size=(3, 2, 1, 3)))
    want = torch.nn.functional.conv2d(x.double(), w.double())
    got = conv2d_exact(x.float(), w.float())
    assert torch.equal(got.double(), want)
