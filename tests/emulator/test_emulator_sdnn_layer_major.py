"""The layer-major schedule on sigma-delta networks (every layer over a chunk of steps before the
next) against its step schedule: the same integers, every layer, step and state variable."""

from __future__ import annotations

import numpy as np
import pytest
from trace_equality import traces_equal

from snn_deploy.emulator import Emulator, native
from snn_deploy.errors import UserError
from snn_deploy.netx import read_netx
from snn_deploy.netx.testing import random_sdnn_case

RECORD = ("s", "sigma", "act", "residue", "u", "v")


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("first", ["input", "conv", "dense"])
def test_layer_major_equals_the_step_schedule(tmp_path, seed, first):
    net = tmp_path / "n.net"
    kw, inputs = random_sdnn_case(net, seed, first)
    network = read_netx(net, params=True, **kw)
    x = inputs["input_spikes"]
    steps = x.shape[-1] + 3  # the input repeats past its end
    batch = np.stack([x, np.roll(x, 1, axis=-1)])
    # the C kernels where built, and numpy / torch neurons without them
    paths = [dict(native=False, numpy_neurons=True), dict(native=False, numpy_neurons=False)]
    if native.available():
        paths.append(dict(native=True))
    for path in paths:
        step = Emulator(list(network.layers), schedule="step", **path)
        for chunk in (1, 3, 64):
            layer = Emulator(list(network.layers), schedule="layer", chunk_steps=chunk, **path)
            for inp in (x, batch):
                a = step.run(steps, input_spikes=inp, record=RECORD)
                b = layer.run(steps, input_spikes=inp, record=RECORD)
                assert traces_equal(a, b, RECORD), (seed, first, path, chunk, inp.ndim)


def test_layer_major_serves_only_plain_sigma_delta_layers(tmp_path):
    net = tmp_path / "d.net"
    kw, _ = random_sdnn_case(net, 0, "input", delays=True)
    delayed = Emulator(list(read_netx(net, params=True, **kw).layers))
    assert not all(layer.process.plain for layer in delayed.layers)
    net = tmp_path / "p.net"
    kw, _ = random_sdnn_case(net, 0, "input")
    plain = Emulator(list(read_netx(net, params=True, **kw).layers))
    if all(layer.spec.sdnn is not None for layer in plain.layers):
        assert all(layer.process.plain for layer in plain.layers)
    with pytest.raises(UserError, match="schedule must be one of"):
        Emulator(list(read_netx(net, params=True, **kw).layers), schedule="fast")
    with pytest.raises(UserError, match="chunk_steps must be >= 1"):
        Emulator(list(read_netx(net, params=True, **kw).layers), chunk_steps=0)
