"""The layer-major schedule of ``Emulator.run`` against the step-by-step one: the same integers
for every evaluation, over chunk boundaries, in batches, with streaming after a run, and for the
fused C kernel's int16 and int32 sums (no Lava runtime; test_emulator_lava holds both to Lava)."""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import snn_deploy.emulator.layer_major as lm
from snn_deploy.emulator import Emulator, messages, native
from snn_deploy.netx import read_netx
from snn_deploy.netx.testing import conv_layer, dense_layer, neuron, random_case, write_layers

NATIVES = (False, True) if native.available() else (False,)


def _same(a, b, where=""):
    for i, (la, lb) in enumerate(zip(a.layers, b.layers, strict=True)):
        for k in ("u", "v", "s"):
            assert np.array_equal(getattr(la, k), getattr(lb, k)), (where, i, k)


def _network(tmp_path, seed, first, bits, depth=3):
    path = tmp_path / f"lm_{seed}_{first}_{bits}.net"
    kw, inputs = random_case(path, seed, first, bits, depth=depth)
    return path, kw, inputs


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    first_bits=st.sampled_from(
        [("conv", 0), ("conv", 8), ("conv", 24), ("dense", 0), ("input", 0)]
    ),  # fmt: skip
    chunk=st.sampled_from([None, 1, 3]),
)
def test_layer_major_equals_step_by_step(tmp_path_factory, seed, first_bits, chunk):
    first, bits = first_bits
    path, kw, inputs = _network(tmp_path_factory.mktemp("lm"), seed, first, bits)
    steps = 11
    base = Emulator.from_netx(path, schedule="step", native=False, **kw).run(steps, **inputs)
    for use_native in NATIVES:
        for mode in ("dense", "sparse"):
            emu = Emulator.from_netx(path, mode=mode, native=use_native, schedule="layer", **kw)
            emu.chunk_steps = chunk
            _same(base, emu.run(steps, **inputs), (mode, use_native, chunk))


@pytest.mark.skipif(not native.available(), reason="no C compiler")
def test_fused_kernel_int16_and_int32_sums_agree(tmp_path):
    """The kernel's int16 accumulation (taken where sum |W| < 2**15) and its int32 one."""
    rng = np.random.default_rng(5)
    w = rng.integers(-127, 128, (8, 4, 3, 3)) * 2
    layers = [
        conv_layer(w, (9, 7, 8), padding=(1, 1), neuron_cfg=neuron(vth=300)),
        conv_layer(rng.integers(-60, 61, (8, 8, 3, 3)) * 2, (9, 7, 8), padding=(1, 1)),
    ]
    path = tmp_path / "k.net"
    write_layers(path, layers)
    spikes = rng.random((3, 9, 7, 4, 12)) < 0.2
    kw = dict(input_shape=(9, 7, 4), mode="sparse", schedule="layer")
    wide = Emulator.from_netx(path, **kw)
    assert wide.layers[0].synapse.unit_bound < lm.INT16_SUMS  # the int16 path is taken
    narrow = wide.run(12, input_spikes=spikes)
    with mock.patch.object(lm, "INT16_SUMS", 0):
        _same(narrow, Emulator.from_netx(path, **kw).run(12, input_spikes=spikes))
    step = Emulator.from_netx(path, input_shape=(9, 7, 4), schedule="step", native=False)
    _same(narrow, step.run(12, input_spikes=spikes))


def test_streaming_after_a_layer_major_run_continues_the_state(tmp_path):
    """After ``run`` every layer's state and synapse buffer are those of the step schedule, so
    streaming steps can go on from there."""
    path, kw, inputs = _network(tmp_path, 11, "conv", 0, depth=3)
    spikes = inputs["input_spikes"]
    extra = np.random.default_rng(2).random((*spikes.shape[:-1], 4)) < 0.4
    emus = [
        Emulator.from_netx(path, schedule=s, mode="sparse", native=n, **kw)
        for s, n in (("layer", True), ("step", False))
        if n in NATIVES
    ]
    outs = []
    for emu in emus:
        emu.chunk_steps = 2
        trace = emu.run(7, input_spikes=spikes)
        steps = [[s.numpy().copy() for s in emu.step(extra[..., t])] for t in range(4)]
        outs.append((trace, steps, [emu.state(i) for i in range(len(emu))]))
    (t0, s0, st0), *rest = outs
    for t1, s1, st1 in rest:
        _same(t0, t1)
        for a, b in zip(s0, s1, strict=True):
            for x, y in zip(a, b, strict=True):
                assert np.array_equal(x, y)
        for (u0, v0), (u1, v1) in zip(st0, st1, strict=True):
            assert torch.equal(u0, u1) and torch.equal(v0, v1)


def test_batched_runs_reuse_buffers_without_leaking_state(tmp_path):
    """Buffers kept between runs (the workspace, the state) carry nothing from one run to the
    next: a run repeated after a different one gives the same integers."""
    path, kw, inputs = _network(tmp_path, 4, "conv", 0, depth=3)
    rng = np.random.default_rng(9)
    a = rng.random((4, *inputs["input_spikes"].shape)) < 0.3
    b = rng.random((4, *inputs["input_spikes"].shape)) < 0.6
    emu = Emulator.from_netx(path, mode="sparse", **kw)
    first = emu.run(9, input_spikes=a)
    emu.run(9, input_spikes=b)
    _same(first, emu.run(9, input_spikes=a))
    single = emu.run(9, input_spikes=a[2])
    for lb, ls in zip(first.layers, single.layers, strict=True):
        assert np.array_equal(lb.s[2], ls.s)


def test_dense_head_after_fused_convs(tmp_path):
    """A fused conv layer hands its spikes (bit masks) on to a dense layer that flattens them."""
    rng = np.random.default_rng(3)
    layers = [
        conv_layer(rng.integers(-40, 41, (6, 3, 3, 3)) * 2, (5, 4, 6), padding=(1, 1)),
        dense_layer(rng.integers(-60, 61, (7, 5 * 4 * 6)) * 2, neuron_cfg=neuron(vth=40),
                    flatten=True),
    ]  # fmt: skip
    path = tmp_path / "head.net"
    write_layers(path, layers)
    spikes = rng.random((2, 5, 4, 3, 10)) < 0.3
    kw = dict(input_shape=(5, 4, 3))
    step = Emulator.from_netx(path, schedule="step", native=False, **kw)
    base = step.run(10, input_spikes=spikes)
    emu = Emulator.from_netx(path, mode="sparse", schedule="layer", **kw)
    emu.chunk_steps = 4
    _same(base, emu.run(10, input_spikes=spikes))


def test_masks_round_trip_and_tiles_cover_the_output(tmp_path):
    x = torch.rand(3, 5, 70) < 0.3
    assert torch.equal(messages.unpack_masks(messages.pack_masks(x), 70), x)
    rng = np.random.default_rng(0)
    layers = [conv_layer(rng.integers(-9, 10, (4, 2, 3, 2)) * 2, (6, 5, 4), stride=(2, 1),
                         padding=(1, 0), dilation=(1, 2))]  # fmt: skip
    path = tmp_path / "t.net"
    write_layers(path, layers)
    spec = read_netx(path, input_shape=(11, 9, 2), params=True).layers[0]
    emu = Emulator.from_netx(path, input_shape=(11, 9, 2))
    rows, _ = emu.layers[0].synapse.sparse().native_tables()
    with mock.patch.object(lm, "TILE_NEURONS", 40):  # two output rows a tile
        work = lm.tiles(rows, spec).numpy()
    x_out, y_out, _ = spec.shape
    covered = np.concatenate([np.arange(p0, p1) for p0, p1, _, _ in work])
    assert np.array_equal(covered, np.arange(x_out * y_out))
    r = rows.numpy()
    for p0, p1, q0, q1 in work:  # every input pixel with a tap in the tile lies in [q0, q1)
        inside = np.nonzero(((r >= p0) & (r < p1)).any(1))[0]
        assert inside.min() >= q0 and inside.max() < q1


def test_batched_conv_with_an_output_of_width_one(tmp_path):
    """oneDNN leaves some outputs of a batched (3, 1, 6, 3) -> (3, 1, 5, 1) convolution
    (2x2 kernel, stride (1, 2)) unwritten; the layer-major schedule batches the steps of a chunk
    exactly like that (found by the test above)."""
    kw, inputs = random_case(tmp_path / "w1.net", 222348, "conv", 0, depth=3)
    base = Emulator.from_netx(tmp_path / "w1.net", schedule="step", native=False, **kw)
    want = base.run(11, **inputs)
    emu = Emulator.from_netx(
        tmp_path / "w1.net", mode="dense", native=False, schedule="layer", **kw
    )
    assert emu.specs[0].stride == (1, 2) and emu.specs[0].shape[1] == 1
    _same(want, emu.run(11, **inputs))
