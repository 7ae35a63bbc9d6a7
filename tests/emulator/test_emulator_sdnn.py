"""The emulator's sigma-delta networks against lava-dl's recorded vectors (no Lava needed).

PilotNet-SDNN (``gts/pilotnet_sdnn``): ``output.npy`` is what lava-dl's ``test_pilotnet_sdnn``
asserts for Lava's fixed_pt run (9 steps, ``input.npy`` into the input layer's neuron);
``act0.npy`` / ``sigma1.npy`` / ``sigma2.npy`` are, per step, the input layer's messages and the
first two conv layers' ``sigma`` (lava-dl's Loihi test feeds ``act0`` to the network without its
input layer); the ``*_square`` arrays are the conv layers' ``sigma`` of ``square_network.net``
fed ``act0[:33, :33]`` (``test_pilotnet_sdnn_square``). ``gts/tinynet_sdnn``: lava-dl's block
tests (Delta input of ``input_bias`` x sine, SigmaDelta conv, Sigma dense).
"""

from __future__ import annotations

import numpy as np
import pytest

from snn_deploy.emulator import Emulator
from snn_deploy.emulator.integer import IntegerLayer
from snn_deploy.emulator.lif import LifLayer
from snn_deploy.errors import UserError
from snn_deploy.netx import (
    ConvBlock,
    CubaNeuron,
    DenseBlock,
    InputBlock,
    SdnnNeuron,
    read_netx,
    write_netx,
)
from snn_deploy.netx.testing import lava_dl_test_data

NETX_TESTS = lava_dl_test_data("pilotnet_sdnn")
pytestmark = pytest.mark.skipif(NETX_TESTS is None, reason="lava-dl's netx test data is absent")


def _gts(case: str):
    return NETX_TESTS / "gts" / case


@pytest.mark.parametrize("mode", ["dense", "sparse"])
@pytest.mark.parametrize("numpy_neurons", [True, False])
def test_pilotnet_sdnn_every_recorded_layer(mode, numpy_neurons):
    root = _gts("pilotnet_sdnn")
    emu = Emulator.from_netx(root / "network.net", mode=mode)
    assert all(p.neuron in ("delta", "sigma_delta", "sigma") for p in emu.processes)
    emu = Emulator(emu.specs, mode=mode, numpy_neurons=numpy_neurons)
    trace = emu.run(20, input_spikes=np.load(root / "input.npy"), record=("s", "sigma"))
    assert np.array_equal(trace.layers[0].s, np.load(root / "act0.npy"))
    assert np.array_equal(trace.layers[1].sigma, np.load(root / "sigma1.npy"))
    assert np.array_equal(trace.layers[2].sigma, np.load(root / "sigma2.npy"))
    gt = np.load(root / "output.npy")
    assert np.array_equal(trace.layers[-1].s[..., : gt.shape[-1]], gt)
    assert np.count_nonzero(gt) > 5


def test_pilotnet_sdnn_square_sigmas():
    root = _gts("pilotnet_sdnn")
    layers = read_netx(root / "square_network.net", params=True).layers
    assert layers[0].kind == "input"
    emu = Emulator(list(layers[1:]))  # fed as lava-dl's test does: past the input layer
    trace = emu.run(20, input_spikes=np.load(root / "act0.npy")[:33, :33], record=("sigma",))
    for i in range(4):
        want = np.load(root / f"sigma{i + 1}_square.npy")
        assert np.array_equal(trace.layers[i].sigma, want), i


def test_pilotnet_sdnn_batched_equals_single():
    root = _gts("pilotnet_sdnn")
    emu = Emulator.from_netx(root / "network.net")
    x = np.load(root / "input.npy")
    other = np.roll(x, 7, axis=0)
    batched = emu.run(6, input_spikes=np.stack([x, other]), record=("s", "sigma", "act"))
    for b, inp in enumerate((x, other)):
        single = emu.run(6, input_spikes=inp, record=("s", "sigma", "act"))
        for got, want in zip(batched.layers, single.layers, strict=True):
            for var in ("s", "sigma", "act"):
                a, w = getattr(got, var), getattr(want, var)
                if w is not None:
                    assert np.array_equal(a[b], w)


def test_tinynet_sdnn_blocks(tmp_path):
    root = _gts("tinynet_sdnn")
    n = 15  # lava-dl's test_input: Delta (vth 20) fed input_bias x sine over 15 steps
    x = np.repeat(np.load(root / "input_bias.npy")[..., None], n, axis=3)
    x = (x * np.sin(2 * np.pi * np.arange(n) / n)).astype(int)
    write_netx(tmp_path / "in.net", [InputBlock((16, 16, 3), SdnnNeuron(vth=20))])
    trace = Emulator.from_netx(tmp_path / "in.net").run(n, input_spikes=x)
    encoded = np.load(root / "input.npy")
    assert np.array_equal(trace.layers[0].s, encoded)
    # test_conv: SigmaDelta conv (vth 20), one step; the kernel in Lava's (out, x, y, in) order
    kernel = np.load(root / "layer1_kernel.npy").transpose(0, 3, 2, 1)[:, :, ::-1, ::-1]
    block = ConvBlock((6, 6, 24), kernel, SdnnNeuron(vth=20), stride=(2, 2),
                      bias=np.load(root / "layer1_bias.npy"))  # fmt: skip
    write_netx(tmp_path / "conv.net", [block])
    emu = Emulator.from_netx(tmp_path / "conv.net", input_shape=(16, 16, 3), input_message_bits=16)
    want = np.load(root / "layer1.npy")
    assert np.array_equal(emu.run(1, input_spikes=encoded).layers[0].s[..., 0], want[..., 0])
    # test_dense: a Sigma dense block, binary input (the block's default message bits)
    block = DenseBlock(np.load(root / "layer2_weight.npy"), SdnnNeuron(vth=0, sigma_output=True))
    write_netx(tmp_path / "dense.net", [block])
    trace = Emulator.from_netx(tmp_path / "dense.net").run(16, input_spikes=want.reshape(-1, 16))
    assert np.array_equal(trace.layers[0].s, np.load(root / "layer2.npy"))


def test_delay_moves_messages_in_time(tmp_path):
    """One input, a dense layer with per-output delays 0, 3 and 70 (netx clips it to 62): each
    output's first message comes 1 + delay steps after the input's."""
    w = np.array([[64], [64], [64]])
    blocks = [InputBlock((1,), SdnnNeuron(vth=0)),
              DenseBlock(w, SdnnNeuron(vth=0), delay=np.array([0, 3, 70]))]  # fmt: skip
    write_netx(tmp_path / "d.net", blocks)
    net = read_netx(tmp_path / "d.net", params=True)
    assert net.layers[1].delay[:, 0].tolist() == [0, 3, 62]
    x = np.zeros((1, 80), np.int64)
    x[0, 0] = 5
    s = Emulator.from_network(net).run(80, input_spikes=x).layers[1].s
    first = [int(np.flatnonzero(row)[0]) for row in s]
    assert first == [1, 4, 63]


def test_dense_rec_feeds_its_own_messages_back(tmp_path):
    """A one-neuron SDNN dense_rec with a recurrent weight: under a constant input (one input
    message) its sigma keeps growing, a plain dense one's holds."""

    def run(weight_rec):
        dense = DenseBlock(np.array([[64]]), SdnnNeuron(vth=0), weight_rec=weight_rec)
        write_netx(tmp_path / "r.net", [InputBlock((1,), SdnnNeuron(vth=0)), dense])
        x = np.full((1, 1), 3)
        return Emulator.from_netx(tmp_path / "r.net").run(6, input_spikes=x, record=("sigma",))

    plain = run(None).layers[1].sigma[0]
    rec = run(np.array([[32]])).layers[1].sigma[0]
    assert plain[2:].tolist() == [plain[1]] * 4 and plain[1] > 0
    assert rec[1] == plain[1] and np.all(np.diff(rec[1:]) > 0)


def test_unsupported_layers_are_refused_by_name(tmp_path):
    ntidigits = lava_dl_test_data("ntidigits")
    if ntidigits is not None:
        with pytest.raises(UserError, match="'average'"):
            Emulator.from_netx(ntidigits / "gts/ntidigits/ntidigits.net")
    blocks = [InputBlock((2,), SdnnNeuron(vth=0)),
              DenseBlock(np.ones((2, 2)), SdnnNeuron(vth=0, sigma_output=True),
                         bias=np.ones(2))]  # fmt: skip
    write_netx(tmp_path / "s.net", blocks)
    with pytest.raises(UserError, match="sigma_output neuron with a bias"):
        Emulator.from_netx(tmp_path / "s.net")


def test_cuba_network_keeps_the_fast_path(tmp_path):
    blocks = [DenseBlock(np.ones((2, 3)), CubaNeuron(4096, 0, 1))]
    write_netx(tmp_path / "c.net", blocks)
    assert isinstance(Emulator.from_netx(tmp_path / "c.net").layers[0], LifLayer)
    blocks = [DenseBlock(np.ones((2, 3)), CubaNeuron(4096, 0, 1), delay=np.array([1, 2]))]
    write_netx(tmp_path / "c.net", blocks)
    emu = Emulator.from_netx(tmp_path / "c.net")
    assert isinstance(emu.layers[0], IntegerLayer) and emu.processes[0].synapse == "delay_dense"
