"""``conv_lif_tracked`` (the layer-major native conv that steps only the pixels input events
reached, the rest as one background trajectory per channel) against ``conv_lif_run`` (every
neuron stepped) and the torch step schedule: integer equality of every layer's u, v and s."""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint
from snn_deploy.data.calib import Calib
from snn_deploy.data.simulator.dataset import simulate_frame
from snn_deploy.data.simulator.scanner import ScannerConfig
from snn_deploy.deploy import load_deployment
from snn_deploy.emulator import Emulator, layer_major, native
from snn_deploy.encoding.spikecloud import encode_points
from snn_deploy.netx.testing import conv_layer, neuron, write_layers

pytestmark = pytest.mark.skipif(not native.available(), reason="no C compiler")


def _same(a, b, where=""):
    for i, (la, lb) in enumerate(zip(a.layers, b.layers, strict=True)):
        for k in ("u", "v", "s"):
            assert np.array_equal(getattr(la, k), getattr(lb, k)), (where, i, k)


def _bias(rng, channels: int, vth: int) -> np.ndarray:
    """Per channel: 0, negative, just below the threshold, or driving the neuron to spike on
    its own (bias_mant > vThMant: the untouched neurons of that channel spike)."""
    kinds = rng.integers(0, 4, channels)
    return np.select(
        [kinds == 0, kinds == 1, kinds == 2],
        [0, -rng.integers(1, 200, channels), max(vth - 1, 0)],
        vth + rng.integers(1, 50, channels),
    ).astype(np.int64)


def _network(path, rng, size, c_in, spiking_bias: bool) -> list[dict]:
    layers, c_prev, (x, y) = [], c_in, size
    for i in range(3):
        c_out = int(rng.choice([8, 16, 5]))
        stride = 2 if i == 1 else 1
        x, y = (x + 1) // stride if stride == 2 else x, (y + 1) // stride if stride == 2 else y
        vth = int(rng.integers(20, 300))
        w = rng.integers(-60, 61, (c_out, c_prev, 3, 3)) * 2
        bias = _bias(rng, c_out, vth) if spiking_bias or rng.random() < 0.5 else None
        if bias is not None and not spiking_bias:
            bias = np.minimum(bias, vth - 1)  # no bias alone reaches the threshold
        cfg = neuron(i_decay=int(rng.choice([4096, 0, 1024])), v_decay=int(rng.choice([0, 128])),
                     vth=vth)  # fmt: skip
        layers.append(conv_layer(w, (x, y, c_out), stride=(stride, stride), padding=(1, 1),
                                 bias=bias, neuron_cfg=cfg))  # fmt: skip
        c_prev = c_out
    write_layers(path, layers)
    return layers


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    density=st.sampled_from([0.0, 0.003, 0.03, 0.3]),
    bits=st.sampled_from([0, 8]),
    reset=st.sampled_from([None, 2, 3, 7]),
    chunk=st.sampled_from([None, 1, 4]),
    batch=st.sampled_from([None, 2]),
    spiking_bias=st.booleans(),
)
def test_tracked_equals_every_neuron_stepped(
    tmp_path_factory, seed, density, bits, reset, chunk, batch, spiking_bias
):
    rng = np.random.default_rng(seed)
    size, c_in, steps = (int(rng.integers(5, 14)), int(rng.integers(5, 14))), 2, 11
    path = tmp_path_factory.mktemp("tracked") / "net.net"
    _network(path, rng, size, c_in, spiking_bias)
    lead = () if batch is None else (batch,)
    x = rng.random((*lead, *size, c_in, steps)) < density
    if bits:
        x = x * rng.integers(1, 2**bits, x.shape)
    kw = dict(input_shape=(*size, c_in), input_message_bits=bits, reset_interval=reset,
              reset_offset=int(rng.integers(0, 3)))  # fmt: skip
    base = Emulator.from_netx(path, schedule="step", native=False, **kw).run(steps, input_spikes=x)
    traces = []
    for track in (True, False):
        emu = Emulator.from_netx(path, mode="sparse", schedule="layer", **kw)
        emu.chunk_steps, emu.track_touched = chunk, track
        traces.append(emu.run(steps, input_spikes=x))
    _same(traces[0], traces[1], "tracked / every neuron")
    _same(traces[0], base, "tracked / torch step schedule")


def _sparse_case(tmp_path, spiking_channel: bool):
    rng = np.random.default_rng(7)
    size, c_in = (12, 10), 2
    path = tmp_path / "case.net"
    layers = _network(path, rng, size, c_in, spiking_bias=False)
    if spiking_channel:  # channel 0 of layer 0: its bias alone crosses the threshold
        vth = int(layers[0]["neuron"]["vThMant"])
        layers[0]["bias"] = np.zeros(layers[0]["weight"].shape[0], dtype=np.int64)
        layers[0]["bias"][0] = vth + 5
        write_layers(path, layers)
    x = np.zeros((*size, c_in, 9), dtype=bool)
    x[3, 4, 1, 2] = x[9, 2, 0, 5] = True  # two events: most pixels stay untouched
    return path, dict(input_shape=(*size, c_in)), x


def test_the_shortcut_is_taken_and_untouched_pixels_stay_untouched(tmp_path):
    path, kw, x = _sparse_case(tmp_path, spiking_channel=False)
    emu = Emulator.from_netx(path, mode="sparse", schedule="layer", **kw)
    trace = emu.run(9, input_spikes=x)
    flags = emu.layers[0].neurons.tracking.flags
    assert 0 < int(flags.sum()) < flags.numel() // 2  # the two events' receptive fields only
    plain = Emulator.from_netx(path, mode="sparse", schedule="layer", **kw)
    plain.track_touched = False
    _same(trace, plain.run(9, input_spikes=x))
    # the state the run leaves is the full state: streaming goes on from it in both
    more = np.random.default_rng(1).random(x.shape[:-1]) < 0.2
    for a, b in zip(emu.step(more), plain.step(more), strict=True):
        assert torch.equal(a, b)
    for i in range(len(emu)):
        assert all(torch.equal(p, q) for p, q in zip(emu.state(i), plain.state(i), strict=True))


def test_a_bias_that_makes_untouched_neurons_spike(tmp_path):
    """Channel 0's bias alone crosses the threshold: every untouched neuron of it spikes at the
    same steps, sent on like any spike (the next layer is then reached everywhere)."""
    path, kw, x = _sparse_case(tmp_path, spiking_channel=True)
    emu = Emulator.from_netx(path, mode="sparse", schedule="layer", **kw)
    trace = emu.run(9, input_spikes=x)
    s0 = trace.layers[0].s
    assert s0[:, :, 0].all(axis=(0, 1)).any()  # a step at which channel 0 fires everywhere
    base = Emulator.from_netx(path, schedule="step", native=False, **kw).run(9, input_spikes=x)
    _same(trace, base)
    empty = np.zeros_like(x)  # no input at all: only the background moves
    base = Emulator.from_netx(path, schedule="step", native=False, **kw).run(9, input_spikes=empty)
    _same(emu.run(9, input_spikes=empty), base)


def test_streaming_before_a_run_chunk_counts_as_touched(tmp_path):
    """A state stepped neuron by neuron (streaming) is not described by touched flags: the
    next layer-major chunk steps every neuron, and the integers stay the step schedule's."""
    path, kw, x = _sparse_case(tmp_path, spiking_channel=True)
    emu = Emulator.from_netx(path, mode="sparse", schedule="layer", **kw)
    ref = Emulator.from_netx(path, schedule="step", native=False, **kw)
    for e in (emu, ref):
        e.reset_state()
        for t in range(3):
            e.step(x[..., t])
    assert emu.layers[0].neurons.tracking is None
    emu.chunk_steps = 4
    seq = layer_major.input_sequences(emu, torch.as_tensor(x[None, ..., 3:7]), 1.0, 1)
    records = [{} for _ in emu.layers]
    layer_major.run_chunk(emu, seq(0, 4), 3, 4, records)
    for t in range(3, 7):
        ref.step(x[..., t])
    for i in range(len(emu)):
        assert all(torch.equal(p, q) for p, q in zip(emu.state(i), ref.state(i), strict=True))


@pytest.fixture(scope="module")
def edge_deployment(tmp_path_factory):
    out = tmp_path_factory.mktemp("edge") / "dep"
    compile_checkpoint("edge", out, CompileOptions(progress=False))
    return load_deployment(out)


def test_the_trained_edge_network_on_a_simulated_frame(edge_deployment):
    """The packaged edge network on one simulated frame: the tracked run, every neuron
    stepped, and the dense mode's step schedule (oneDNN + lif_step) give the same integers."""
    dep = edge_deployment
    frame = simulate_frame("urban", ScannerConfig(), Calib.kitti_default(),
                           np.random.default_rng([3, 0]))  # fmt: skip
    x = dep.graded_input(encode_points(frame.points, dep.recipe.encoding, frame.scanline))
    assert np.count_nonzero(x) > 100
    steps = dep.schedule.num_steps
    tracked = dep.emulator("cpu", "sparse")
    # every layer takes the shortcut, however many pixels its input reaches (the edge range's
    # ground points reach most: the bound alone would step every neuron there)
    always = lambda kt, masks, neurons: neurons.tracking is not None  # noqa: E731
    with mock.patch.object(layer_major, "_few_touched", always):
        trace = tracked.run(steps, input_spikes=x)
    assert sum(int(layer.s.sum()) for layer in trace.layers) > 0
    flags = [layer.neurons.tracking.flags for layer in tracked.layers]
    assert any(int(f.sum()) < f.numel() for f in flags)  # pixels were left untouched
    plain = dep.emulator("cpu", "sparse")
    plain.track_touched = False
    _same(trace, plain.run(steps, input_spikes=x), "every neuron")
    dense = dep.emulator("cpu", "dense")
    _same(trace, dense.run(steps, input_spikes=x), "dense step schedule")
