"""The one engine: every layer a process (synapse kind x neuron model) run by a process model
the run configuration picks; the two models, the schedules and streaming give one set of
integers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from trace_equality import traces_equal

from snn_deploy.emulator import Emulator
from snn_deploy.emulator.integer import IntegerLayer
from snn_deploy.emulator.lif import LifLayer
from snn_deploy.emulator.process import LayerProcess
from snn_deploy.errors import UserError
from snn_deploy.netx import read_netx
from snn_deploy.netx.testing import random_case, random_sdnn_case

SDNN_RECORD = ("s", "sigma", "act", "residue", "u", "v")


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("first", ["input", "conv", "dense"])
def test_cuba_layers_in_the_integer_model_give_the_lif_models_integers(tmp_path, seed, first):
    """The LIF model (float and C kernels chosen by bounds, internal layout) against the integer
    model (cuba_step in Lava's layout) on the same random CUBA networks, both schedules."""
    net = tmp_path / "c.net"
    kw, inputs = random_case(net, seed, first, bits=8 if seed % 2 else 0)
    network = read_netx(net, params=True, **kw)
    steps = 9
    reference = Emulator.from_network(network, model="integer", schedule="step")
    assert all(isinstance(layer, IntegerLayer) for layer in reference.layers)
    want = reference.run(steps, record=("u", "v", "s"), **inputs)
    for mode in ("dense", "sparse"):
        for schedule in ("step", "layer"):
            emu = Emulator.from_network(network, mode=mode, schedule=schedule)
            assert all(isinstance(layer, LifLayer) for layer in emu.layers)
            got = emu.run(steps, record=("u", "v", "s"), **inputs)
            assert traces_equal(want, got), (seed, first, mode, schedule)
    assert any(np.count_nonzero(layer.u) for layer in want.layers)  # not a silent case


@pytest.mark.parametrize("seed", range(6))
def test_a_sigma_delta_network_streams_the_integers_of_its_run(tmp_path, seed):
    """``reset_state`` / ``step`` on a sigma-delta network (CUBA layers mixed in where the
    random case puts one): every layer's output and state after every step, those of ``run``."""
    net = tmp_path / "s.net"
    kw, inputs = random_sdnn_case(net, seed, ("input", "conv", "dense")[seed % 3])
    emu = Emulator.from_network(read_netx(net, params=True, **kw))
    x = inputs["input_spikes"]
    steps = x.shape[-1] + 2
    trace = emu.run(steps, input_spikes=x, record=SDNN_RECORD)
    emu.reset_state()
    for t in range(steps):
        out = emu.step(x[..., t % x.shape[-1]])
        for i, (process, layer) in enumerate(zip(emu.processes, trace.layers, strict=True)):
            assert np.array_equal(out[i].numpy(), layer.s[..., t]), (seed, t, i)
            assert out[i].dtype == (torch.int32 if process.graded else torch.bool)
            for name, value in zip(process.variables, emu.state(i), strict=True):
                assert np.array_equal(value.numpy(), getattr(layer, name)[..., t]), (t, i, name)
    assert any(np.count_nonzero(layer.s) for layer in trace.layers[1:])


def test_mixed_networks_take_the_layer_major_schedule_across_both_models(tmp_path):
    """A CUBA layer among sigma-delta ones runs in the LIF model, and the run is layer-major
    through both models, with the step schedule's integers."""
    for seed in range(40):
        net = tmp_path / f"m{seed}.net"
        kw, inputs = random_sdnn_case(net, seed, "conv")
        network = read_netx(net, params=True, **kw)
        layer_major = Emulator.from_network(network, chunk_steps=3)
        kinds = {type(layer) for layer in layer_major.layers}
        if kinds == {LifLayer, IntegerLayer}:
            break
    else:
        pytest.fail("no random case mixes CUBA and sigma-delta layers")
    assert layer_major._layer_major()
    step = Emulator.from_network(network, schedule="step")
    x = inputs["input_spikes"]
    a = step.run(x.shape[-1] + 4, input_spikes=x, record=SDNN_RECORD)
    b = layer_major.run(x.shape[-1] + 4, input_spikes=x, record=SDNN_RECORD)
    assert traces_equal(a, b)


def test_a_layer_is_a_synapse_kind_and_a_neuron_model(tmp_path):
    net = tmp_path / "d.net"
    kw, _ = random_sdnn_case(net, 0, "input", delays=True)
    processes = [LayerProcess.of(layer) for layer in read_netx(net, params=True, **kw).layers]
    assert processes[0].synapse == "input" and processes[0].neuron == "delta"
    assert {p.synapse for p in processes[1:]} >= {"delay_dense"}
    assert processes[0].variables == ("act", "residue") and processes[0].graded
    assert not any(p.plain for p in processes if p.synapse == "delay_dense")
    net = tmp_path / "r.net"
    kw, _ = random_sdnn_case(net, 0, "conv", recurrent=True)
    processes = [LayerProcess.of(layer) for layer in read_netx(net, params=True, **kw).layers]
    assert "dense_rec" in {p.synapse for p in processes}
    spec = read_netx(net, params=True, **kw).layers[-1]
    with pytest.raises(ValueError, match="synapse kind must be one of"):
        LayerProcess(spec, "pool", "sigma_delta")
    with pytest.raises(ValueError, match="neuron model must be one of"):
        LayerProcess(spec, "dense", "rf")
    with pytest.raises(UserError, match="RF neurons are not supported"):
        LayerProcess.of(dataclasses.replace(spec, neuron=None, sdnn=None, neuron_type="RF"))
    with pytest.raises(UserError, match="emulator model must be one of"):
        Emulator([spec], model="fast")


def test_a_run_records_only_the_layers_asked_for(tmp_path):
    """``layers``: the other layers' trace entries are None, the asked ones' the full run's,
    and the predicted memory is the smaller records'; an index past the network is refused."""
    net = tmp_path / "c.net"
    kw, inputs = random_case(net, 3, "conv", bits=0, depth=3)
    emu = Emulator.from_network(read_netx(net, params=True, **kw), mode="sparse")
    full = emu.run(7, record=("s", "u"), **inputs)
    part = emu.run(7, record=("s", "u"), layers=[2], **inputs)
    assert part.layers[0].s is None and part.layers[1].u is None
    assert np.array_equal(part.layers[2].s, full.layers[2].s)
    assert np.array_equal(part.layers[2].u, full.layers[2].u)
    sizes = [spec.num_neurons for spec in emu.specs]
    saved = emu.run_bytes(7, 1, ("s", "u")) - emu.run_bytes(7, 1, ("s", "u"), [2])
    assert saved == 7 * 5 * (sizes[0] + sizes[1])  # one byte of s and four of u per step
    with pytest.raises(UserError, match="no layer 3 in a network of 3"):
        emu.run(7, record=("s",), layers=[3], **inputs)


@pytest.mark.parametrize("first", ["conv", "dense", "sdnn"])
def test_a_run_without_input_is_a_run_of_zero_input(tmp_path, first):
    """No ``input_spikes`` for a network that takes them: every step's input is zero, as in a
    run of an all-zero input (the neurons still move: biases)."""
    net = tmp_path / "z.net"
    if first == "sdnn":
        kw, inputs = random_sdnn_case(net, 4, "input")
    else:
        kw, inputs = random_case(net, 4, first, bits=8)
    emu = Emulator.from_network(read_netx(net, params=True, **kw))
    zeros = np.zeros_like(inputs["input_spikes"])
    assert traces_equal(emu.run(6), emu.run(6, input_spikes=zeros)), first
