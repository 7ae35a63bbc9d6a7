"""The netx reader against lava-dl's own ``netx.hdf5.Network`` on every netx file lava-dl ships
and on a slayer ``export_hdf5`` output: same layers, types, shapes, strides and weights, and the
same refusals."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from snn_deploy.errors import UserError
from snn_deploy.netx import (
    ConvBlock,
    CubaNeuron,
    DenseBlock,
    InputBlock,
    infer_input_shape,
    read_netx,
    write_netx,
)

pytestmark = pytest.mark.lava


def _lava_dl_netx_files() -> list[Path]:
    import lava.lib.dl.netx as netx_pkg

    site = Path(netx_pkg.__file__).resolve().parents[4]
    return sorted((site / "tests/lava/lib/dl/netx").rglob("*.net"))


def _netx():
    from snn_deploy.lava.env import prepare_lava

    prepare_lava()
    from lava.lib.dl import netx

    return netx


def _slayer_export(path: Path) -> None:
    import torch

    _netx()
    import lava.lib.dl.slayer as slayer

    params = {"threshold": 1.25, "current_decay": 0.25, "voltage_decay": 0.03}
    torch.manual_seed(0)
    blocks = torch.nn.ModuleList([
        slayer.block.cuba.Input(params),
        slayer.block.cuba.Conv(params, 2, 4, 3, stride=2, padding=1, weight_scale=2),
        slayer.block.cuba.Conv(params, 4, 6, (3, 2), stride=(1, 2), dilation=(2, 1),
                               weight_scale=2),
        slayer.block.cuba.Flatten(),
        slayer.block.cuba.Dense(params, 18, 5, weight_scale=2),
    ])  # fmt: skip
    x = torch.rand(1, 2, 10, 12, 4)  # N, C, H, W, T
    for block in blocks:
        x = block(x)
    with h5py.File(path, "w") as f:
        group = f.create_group("layer")
        for i, block in enumerate(blocks):
            block.export_hdf5(group.create_group(str(i)))


def _compare(ours, theirs) -> None:
    from lava.lib.dl.netx.utils import optimize_weight_bits

    assert len(ours.layers) == len(theirs.layers)
    for mine, block in zip(ours.layers, theirs.layers, strict=True):
        assert type(block).__name__.lower() == mine.kind, mine.index
        assert tuple(block.shape) == mine.shape, mine.index
        assert block.input_message_bits == mine.input_message_bits, mine.index
        out_bits = block.output_message_bits  # netx hands a stored messageBits on unread
        out_bits = out_bits.f[()] if hasattr(out_bits, "f") else out_bits
        assert int(out_bits) == mine.message_bits, mine.index
        if mine.kind == "conv":
            syn = block.synapse
            assert tuple(syn.stride.init) == mine.stride
            assert tuple(syn.padding.init) == mine.padding
            assert tuple(syn.dilation.init) == mine.dilation
            assert int(syn.groups.init) == mine.groups
            assert tuple(syn.input_shape) == mine.input_shape
            # netx flips the stored (out, in, ky, kx) kernel and transposes it to (out, kx, ky, in)
            want = mine.weight[:, :, ::-1, ::-1].transpose(0, 3, 2, 1)
            assert np.array_equal(syn.weight.init, want)
            assert (syn.weight.init.shape[1], syn.weight.init.shape[2]) == mine.kernel
        elif mine.kind == "dense":
            want = optimize_weight_bits(mine.weight)[0]
            assert np.array_equal(block.synapse.weights.init, want)
            assert int(np.prod(block.inp.shape)) == int(np.prod(mine.input_shape))
        if mine.neuron is not None:
            lif = block.neuron
            assert int(np.asarray(lif.vth.init)) == mine.neuron.vth
            assert np.array_equal(np.asarray(lif.du.init), mine.neuron.du)
            assert np.array_equal(np.asarray(lif.dv.init), mine.neuron.dv)


def test_reads_every_netx_file_lava_dl_ships_like_netx():
    netx = _netx()
    files = _lava_dl_netx_files()
    assert len(files) >= 6, files
    built = refused = 0
    for path in files:
        try:
            theirs = netx.hdf5.Network(net_config=str(path))
        except (NotImplementedError, RuntimeError):
            with pytest.raises(UserError):
                read_netx(path, params=True)
            refused += 1
            continue
        _compare(read_netx(path, params=True), theirs)
        built += 1
    assert built >= 5 and refused >= 1  # ntidigits has an 'average' block netx does not build


def test_reads_a_slayer_export_like_netx(tmp_path):
    netx = _netx()
    path = tmp_path / "slayer.net"
    _slayer_export(path)
    ours = read_netx(path, params=True)
    assert [layer.kind for layer in ours.layers] == ["input", "conv", "conv", "dense"]
    assert ours.layers[2].dilation == (1, 2) and ours.layers[2].stride == (2, 1)
    _compare(ours, netx.hdf5.Network(net_config=str(path)))


def test_written_blocks_read_back_like_netx(tmp_path):
    netx = _netx()
    rng = np.random.default_rng(0)
    path = tmp_path / "w.net"
    blocks = [
        ConvBlock((5, 4, 3), 2 * rng.integers(-9, 9, (3, 2, 3, 2)), CubaNeuron(4096, 512, 40),
                  stride=(2, 1), padding=(1, 0), dilation=(1, 2), bias=rng.integers(-5, 5, 3)),
        DenseBlock(2 * rng.integers(-9, 9, (4, 60)), CubaNeuron(1024, 0, 9, message_bits=8),
                   flatten=True),
    ]  # fmt: skip
    write_netx(path, blocks)
    with h5py.File(path) as f:  # strings as lava-dl writes them
        assert f["layer/0/type"].dtype == np.dtype("S10")
        assert h5py.check_string_dtype(f["layer/0/neuron/type"].dtype) is not None
    kw = {"input_shape": (9, 8, 2), "input_message_bits": 3}
    ours = read_netx(path, params=True, **kw)
    assert ours.layers[0].weight.tolist() == np.asarray(blocks[0].weight).tolist()
    _compare(ours, netx.hdf5.Network(net_config=str(path), **kw))


@pytest.mark.parametrize("missing", ["stride", "padding", "dilation", "groups", "neuron", "weight"])
def test_conv_fields_netx_requires_are_required(tmp_path, missing):
    path = tmp_path / "c.net"
    conv = ConvBlock((4, 4, 2), np.ones((2, 1, 3, 3)), CubaNeuron(4096, 0, 10))
    write_netx(path, [InputBlock((6, 6, 1)), conv])
    with h5py.File(path, "a") as f:
        del f[f"layer/1/{missing}"]
    with pytest.raises(UserError, match=f"layer/1: no '{missing}'"):
        read_netx(path)


def test_conv_first_needs_an_input_shape_and_inference_is_explicit(tmp_path):
    path = tmp_path / "c.net"
    write_netx(path, [ConvBlock((4, 3, 2), np.ones((2, 1, 3, 3)), CubaNeuron(4096, 0, 10),
                                stride=(2, 1), padding=(1, 0))])  # fmt: skip
    with pytest.raises(UserError, match="needs an input shape"):
        read_netx(path)
    shape, note = infer_input_shape(path)
    assert shape == (7, 5, 1) and "inferred" in note
    assert read_netx(path, input_shape=shape).layers[0].shape == (4, 3, 2)
    with pytest.raises(UserError, match="conv output would be"):
        read_netx(path, input_shape=(9, 9, 1))


def test_dense_rec_geometry_counts_its_own_outputs(tmp_path):
    path = tmp_path / "r.net"
    write_netx(path, [InputBlock((64,), CubaNeuron(1024, 512, 80)),
                      DenseBlock(np.ones((30, 64)), CubaNeuron(1024, 512, 80),
                                 weight_rec=np.ones((30, 30)))])  # fmt: skip
    geom = read_netx(path).geometry[1]
    assert geom.recurrent and geom.fan_in == 64 + 30 and geom.synapses == 30 * 94


def test_damaged_files_are_user_errors(tmp_path):
    path = tmp_path / "x.net"
    path.write_bytes(b"not hdf5")
    with pytest.raises(UserError, match="not a readable netx HDF5 file"):
        read_netx(path)
    with h5py.File(path, "w") as f:
        f.create_dataset("layer/0/type", (1,), "S10", [b"conv"])
        f.create_dataset("layer/2/type", (1,), "S10", [b"conv"])
    with pytest.raises(UserError, match="not numbered"):
        read_netx(path)
