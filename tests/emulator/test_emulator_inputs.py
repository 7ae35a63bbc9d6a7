"""Reading a user's .npy for a netx file (``snn_deploy.emulator.inputs``), ``snn-deploy emulate``
and ``energy`` of an SDNN file (no Lava needed)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_runner import cli

from snn_deploy.emulator.inputs import load_netx_input
from snn_deploy.errors import UserError
from snn_deploy.netx import ConvBlock, CubaNeuron, DenseBlock, InputBlock, SdnnNeuron, write_netx
from snn_deploy.netx.testing import lava_dl_test_data

NETX_TESTS = lava_dl_test_data("pilotnet_sdnn")
needs_gts = pytest.mark.skipif(NETX_TESTS is None, reason="lava-dl's netx test data is absent")


@pytest.fixture
def conv_net(tmp_path):
    path = tmp_path / "conv.net"
    weight = np.ones((2, 1, 2, 2))
    write_netx(path, [InputBlock((4, 4, 1)), ConvBlock((3, 3, 2), weight, CubaNeuron(4096, 0, 1))])
    return path


@pytest.fixture
def bias_net(tmp_path):
    path = tmp_path / "bias.net"
    dense = DenseBlock(np.ones((2, 6)), CubaNeuron(4096, 0, 1), flatten=True)
    write_netx(path, [InputBlock((3, 2, 1), CubaNeuron(4096, 0, 1)), dense])
    return path


def _save(tmp_path, arr, name="x.npy"):
    np.save(tmp_path / name, arr)
    return tmp_path / name


def test_bool_and_integer_spikes_are_accepted(tmp_path, conv_net):
    rng = np.random.default_rng(0)
    spikes = rng.random((4, 4, 1, 5)) < 0.5
    a = load_netx_input(conv_net, _save(tmp_path, spikes))
    b = load_netx_input(conv_net, _save(tmp_path, spikes.astype(np.uint8), "u8.npy"))
    assert a.kind == "input spikes" and a.num_steps == 5 and a.input_message_bits == 0
    assert np.array_equal(a.spikes, b.spikes) and a.spikes.dtype == np.int64


def test_graded_values_under_binary_input_are_refused_with_the_flag(tmp_path, conv_net):
    x = _save(tmp_path, np.arange(1, 4 * 4 * 2 + 1).reshape(4, 4, 1, 2) % 256)
    for bits in (None, 0):
        with pytest.raises(UserError, match="--input-message-bits 6"):
            load_netx_input(conv_net, x, input_message_bits=bits)
    graded = load_netx_input(conv_net, x, input_message_bits=8)
    assert graded.kind == "graded input spikes" and graded.network.layers[0].input_message_bits == 8


def test_bias_and_spike_train_are_told_apart_by_shape(tmp_path, bias_net):
    bias = _save(tmp_path, np.full((3, 2, 1), 7))
    with pytest.raises(UserError, match="give --steps"):
        load_netx_input(bias_net, bias)
    inp = load_netx_input(bias_net, bias, num_steps=4)
    assert inp.kind == "input-layer bias" and inp.spikes is None and inp.num_steps == 4
    train = _save(tmp_path, np.ones((3, 2, 1, 4)), "train.npy")
    with pytest.raises(UserError, match=r"of shape \(3, 2, 1\)"):
        load_netx_input(bias_net, train, num_steps=4)


def test_wrong_shape_lists_the_expected_one(tmp_path, conv_net):
    with pytest.raises(UserError, match=r"\(4, 4, 1\) \+ \(T,\)"):
        load_netx_input(conv_net, _save(tmp_path, np.ones((4, 4, 1))))
    with pytest.raises(UserError, match="non-integer"):
        load_netx_input(conv_net, _save(tmp_path, np.full((4, 4, 1, 2), 0.5)))


def test_sdnn_input_layer_takes_graded_values_whatever_the_flag(tmp_path):
    path = tmp_path / "sdnn.net"
    write_netx(path, [InputBlock((3,), SdnnNeuron(vth=1)),
                      DenseBlock(np.ones((2, 3)), SdnnNeuron(vth=1))])  # fmt: skip
    inp = load_netx_input(path, _save(tmp_path, np.array([[-50, 3], [200, 4], [0, 9]])))
    assert inp.kind == "graded input" and inp.network.layers[1].input_message_bits == 16


@needs_gts
def test_emulate_pilotnet_sdnn_writes_lava_sink_layout(tmp_path, capsys):
    root = NETX_TESTS / "gts/pilotnet_sdnn"
    out = tmp_path / "t.npz"
    code, text, err = cli(["emulate", root / "network.net", "--input", root / "input.npy",
                           "--steps", 9, "-o", out], capsys)  # fmt: skip
    assert code == 0, err
    with np.load(out) as t:
        assert t.files == [f"layer{i}" for i in range(9)]
        assert t["layer0"].shape == (100, 33, 3, 9) and t["layer8"].shape == (1, 9)
        assert np.array_equal(t["layer8"], np.load(root / "output.npy"))


def test_emulate_repeats_a_short_input_like_lavas_ringbuffer(tmp_path, capsys, conv_net):
    rng = np.random.default_rng(1)
    short = (rng.random((4, 4, 1, 3)) < 0.6).astype(np.int8)
    full = np.concatenate([short, short, short[..., :1]], axis=-1)
    for name, arr in (("short", short), ("full", full)):
        x = _save(tmp_path, arr, f"{name}.npy")
        args = ["--steps", 7, "--state", "-o", tmp_path / f"{name}.npz"]
        code, _, err = cli(["emulate", conv_net, "--input", x, *args], capsys)
        assert code == 0, err
    with np.load(tmp_path / "short.npz") as a, np.load(tmp_path / "full.npz") as b:
        assert a.files == b.files and "layer0_u" in a.files
        assert all(np.array_equal(a[k], b[k]) for k in a.files)
        assert a["layer0"].any()


def test_emulate_refuses_bad_input_in_one_line_and_writes_nothing(tmp_path, capsys, conv_net):
    out = tmp_path / "t.npz"
    bad = _save(tmp_path, np.full((4, 4, 1, 2), 9))
    code, _, err = cli(["emulate", conv_net, "--input", bad, "-o", out], capsys)
    assert code == 1 and err.strip().count("\n") == 0 and "--input-message-bits" in err
    assert not out.exists()


@needs_gts
def test_energy_prices_pilotnet_sdnn_with_graded_messages(capsys):
    root = NETX_TESTS / "gts/pilotnet_sdnn"
    args = ["--steps", 9, "--format", "json", "--target", "loihi2"]
    code, text, err = cli(["energy", root / "network.net", "--input", root / "input.npy", *args],
                          capsys)  # fmt: skip
    assert code == 0, err
    report = json.loads(text)
    assert report["network"]["input_kind"] == "graded input"
    assert report["table_vi"]["network"]["macs"] > 0  # graded synaptic ops multiply


def test_emulate_with_netx_reset_equals_the_recorded_lava_trace(tmp_path, capsys):
    """A CUBA file with netx's reset and graded input: emulate's arrays are Lava's (the trace
    recorded by scripts/record_lava_traces.py with the same keywords)."""
    import json
    from pathlib import Path

    traces = Path(__file__).resolve().parent / "lava_traces"
    with np.load(traces / "conv_graded8.npz") as d:
        kw = json.loads(str(d["netx_keywords"]))
        lava = {k: d[k] for k in d.files if k.startswith("layer")}
        x = _save(tmp_path, d["input_spikes"])
    assert kw["reset_interval"] is not None
    args = ["--input-message-bits", kw["input_message_bits"], "--steps", 10, "--state"]
    args += ["--reset-interval", kw["reset_interval"], "--reset-offset", kw["reset_offset"]]
    code, _, err = cli(["emulate", traces / "conv_graded8.net", "--input", x, *args,
                        "-o", tmp_path / "t.npz"], capsys)  # fmt: skip
    assert code == 0, err
    with np.load(tmp_path / "t.npz") as t:
        for key, want in lava.items():
            name = key[: -len("_s")] if key.endswith("_s") else key
            assert np.array_equal(t[name], want), key


def test_a_one_array_npz_is_read_and_named_and_several_are_refused(tmp_path, capsys, conv_net):
    rng = np.random.default_rng(2)
    spikes = (rng.random((4, 4, 1, 3)) < 0.5).astype(np.int64)
    np.save(tmp_path / "x.npy", spikes)
    np.savez(tmp_path / "one.npz", frames=spikes)
    a, b = (
        load_netx_input(conv_net, tmp_path / "x.npy"),
        load_netx_input(conv_net, tmp_path / "one.npz"),
    )
    assert np.array_equal(a.spikes, b.spikes) and "array 'frames' of one.npz" in b.kind
    code, text, err = cli(["emulate", conv_net, "--input", tmp_path / "one.npz", "-o",
                           tmp_path / "t.npz"], capsys)  # fmt: skip
    assert code == 0 and "'frames'" in text, err
    np.savez(tmp_path / "two.npz", a=spikes, b=spikes)
    with pytest.raises(UserError, match=r"two\.npz: an \.npz input must hold exactly one array, "
                       r"this one holds 2 \('a', 'b'\)"):  # fmt: skip
        load_netx_input(conv_net, tmp_path / "two.npz")


def test_a_fifo_input_is_refused_without_blocking(tmp_path, conv_net):
    import os
    import threading

    fifo = tmp_path / "x.npy"
    os.mkfifo(fifo)
    errors = []
    reader = threading.Thread(target=lambda: errors.append(_refusal(conv_net, fifo)), daemon=True)
    reader.start()
    reader.join(timeout=20)
    assert errors and "x.npy: is a FIFO, not a numpy file" in errors[0], "reading a FIFO blocked"


def _refusal(net, path) -> str:
    try:
        load_netx_input(net, path)
    except UserError as exc:
        return str(exc)
    return "accepted"


def _average_tail_net(path):
    """lava-dl's ntidigits layout in small: input shape, flatten, two dense, then an
    ``average`` block netx does not build."""
    import h5py

    write_netx(path, [InputBlock((2, 3, 1)),
                      DenseBlock(np.ones((4, 6)), CubaNeuron(4096, 0, 1), flatten=True),
                      DenseBlock(np.ones((3, 4)), CubaNeuron(4096, 0, 1))])  # fmt: skip
    with h5py.File(path, "r+") as f:
        n = len(f["layer"])
        f["layer"].create_group(str(n)).create_dataset("type", data=[b"average"])
    return n


def test_num_layers_reads_the_first_blocks_as_netx_does(tmp_path, capsys):
    """--num-layers N: the first N blocks (HDF5 groups), as netx's num_layers; lava-dl's
    ntidigits file needs it for its trailing average block."""
    net = tmp_path / "avg.net"
    blocks = _average_tail_net(net)
    x = _save(tmp_path, np.ones((2, 3, 1, 4), np.int64))
    code, _, err = cli(["emulate", net, "--input", x, "-o", tmp_path / "a.npz"], capsys)
    assert code == 1 and "layer type 'average' is not implemented by netx" in err
    code, _, err = cli(["emulate", net, "--input", x, "--num-layers", blocks,
                        "-o", tmp_path / "a.npz"], capsys)  # fmt: skip
    assert code == 0, err
    with np.load(tmp_path / "a.npz") as t:
        assert t.files == ["layer0", "layer1"] and t["layer1"].shape == (3, 4)
    code, out, err = cli(["partition", net, "--num-layers", blocks, "--json"], capsys)
    assert code == 0, err
    assert [layer["name"] for layer in json.loads(out)["layers"]] == ["layer0", "layer1"]
    code, out, err = cli(["energy", net, "--input", x, "--num-layers", blocks, "--format",
                          "json", "--target", "loihi2", "--repeats", 1], capsys)  # fmt: skip
    assert code == 0, err
    assert json.loads(out)["network"]["netx_keywords"]["num_layers"] == blocks
    assert load_netx_input(net, x, num_layers=blocks).netx_kwargs["num_layers"] == blocks


@needs_gts
def test_ntidigits_runs_with_num_layers_5():
    root = NETX_TESTS / "gts/ntidigits"
    with pytest.raises(UserError, match="'average' is not implemented"):
        load_netx_input(root / "ntidigits.net", root / "input.npy")
    inp = load_netx_input(root / "ntidigits.net", root / "input.npy", num_layers=5)
    assert [layer.kind for layer in inp.network.layers] == ["dense"] * 3


def test_one_layer_naming_across_partition_energy_and_emulate(tmp_path, capsys):
    """A file with an input layer and a flatten block, so that the HDF5 group (the dense layer
    is layer/3) and netx's order (layer2) differ: every command says layer2."""
    net = tmp_path / "f.net"
    rng = np.random.default_rng(3)
    write_netx(net, [InputBlock((4, 4, 1), CubaNeuron(4096, 0, 1)),
                     ConvBlock((3, 3, 2), 2 * rng.integers(-3, 4, (2, 1, 2, 2)),
                               CubaNeuron(4096, 0, 1)),
                     DenseBlock(2 * rng.integers(-3, 4, (5, 18)), CubaNeuron(4096, 0, 1),
                                flatten=True)])  # fmt: skip
    bias = _save(tmp_path, np.full((4, 4, 1), 100, np.int64))
    want = ["layer0", "layer1", "layer2"]
    code, out, err = cli(["partition", net, "--json"], capsys)
    assert code == 0, err
    assert [layer["name"] for layer in json.loads(out)["layers"]] == want
    code, out, err = cli(["energy", net, "--input", bias, "--steps", 4, "--format", "json",
                          "--target", "loihi2", "--repeats", 1], capsys)  # fmt: skip
    assert code == 0, err
    assert [layer["name"] for layer in json.loads(out)["layers"]] == want
    code, out, err = cli(["emulate", net, "--input", bias, "--steps", 4, "-o", tmp_path / "t.npz"],
                         capsys)  # fmt: skip
    assert code == 0, err
    with np.load(tmp_path / "t.npz") as t:
        assert t.files == want


def test_a_deploys_backbone_takes_its_manifests_input_shape(tmp_path, conv_net):
    """A conv-first file without an input layer: given netx's input_shape (a DEPLOY's manifest),
    a wrong-shaped array is refused naming (x, y, f) + (T,); without it, the channels."""
    path = tmp_path / "c.net"
    write_netx(path, [ConvBlock((3, 3, 2), np.ones((2, 1, 2, 2)), CubaNeuron(4096, 0, 1))])
    x = _save(tmp_path, np.zeros((5, 5, 3, 2), np.int64))
    with pytest.raises(UserError, match=r"takes input spikes of shape \(4, 4, 1\) \+ \(T,\)"):
        load_netx_input(path, x, input_shape=(4, 4, 1))
    with pytest.raises(
        UserError, match=r"layer0 is a conv of 1 input channel\(s\).*\(x, y, 1, T\)"
    ):
        load_netx_input(path, x)
    ok = _save(tmp_path, np.zeros((4, 4, 1, 2), np.int64), "ok.npy")
    assert load_netx_input(path, ok, input_shape=(4, 4, 1)).input_shape == (4, 4, 1)
