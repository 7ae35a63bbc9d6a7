"""Every number of a netx file is checked where it enters: the reader refuses NaN, infinite,
fractional, non-numeric or out-of-range values by file, layer and field (with or without the
integer parameters), a damaged file by name, and the partitioner a weight beyond the target's
bits. Float arrays that hold integers, as lava-dl writes them, read as before."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from snn_deploy.compiler.netx_layers import partition_geometry
from snn_deploy.errors import UserError
from snn_deploy.netx import read_netx
from snn_deploy.netx.testing import conv_layer, dense_layer, input_layer, neuron, write_layers


@pytest.fixture
def net(tmp_path):
    """input (4, 4, 2) -> conv 3 x 3 (padding 1) -> dense 5, float32 weights holding integers."""
    path = tmp_path / "n.net"
    w = np.arange(-36, 36, dtype=np.float32).reshape(4, 2, 3, 3) * 2
    write_layers(path, [
        input_layer((4, 4, 2)),
        conv_layer(w, (4, 4, 4), padding=(1, 1), bias=np.arange(4, dtype=np.float32)),
        dense_layer(np.full((5, 64), -4.0, np.float32), neuron_cfg=neuron(), flatten=True),
    ])  # fmt: skip
    return path


def test_float_integers_read_as_int64_with_their_span(net):
    network = read_netx(net, params=True)
    conv, dense = network.layers[1], network.layers[2]
    assert conv.weight.dtype == np.int64 and conv.weight.min() == -72 and conv.weight.max() == 70
    assert conv.weight_span == (-72, 70) and dense.weight_span == (-4, -4)
    # the span is read without the parameters too: the partitioner checks it
    assert read_netx(net).layers[1].weight_span == (-72, 70)


def _replace(path, key, value):
    with h5py.File(path, "r+") as f:
        old = f[key][()]
        new = value(old) if callable(value) else value
        del f[key]
        f[key] = new


def _first(value):
    def f(old):
        a = np.array(old, dtype=np.float64)
        a.flat[0] = value
        return a

    return f


@pytest.mark.parametrize("params", [False, True])
@pytest.mark.parametrize(
    "key, value, says",
    [
        ("layer/1/weight", _first(np.nan), "layer/1: 'weight' holds 1 NaN or infinite value"),
        ("layer/1/weight", _first(-np.inf), "layer/1: 'weight' holds 1 NaN or infinite value"),
        ("layer/1/weight", _first(0.5), "layer/1: 'weight' must hold integers, 1 of 72"),
        ("layer/1/weight", _first(3e9), "layer/1: 'weight' must be in [-2147483648, 2147483647]"),
        ("layer/3/weight", lambda w: np.array([b"1"] * w.size, object).reshape(w.shape),
         "layer/3: 'weight' must be numeric, found object data"),
        ("layer/1/bias", _first(np.nan), "layer/1: 'bias' holds 1 NaN"),
        ("layer/1/neuron/vThMant", np.float64(np.nan), "layer/1: neuron: 'vThMant' holds 1 NaN"),
        ("layer/1/neuron/vThMant", np.int64(-1), "neuron: 'vThMant' must be in [0, 2147483647]"),
        ("layer/3/neuron/vDecay", np.int64(4097), "neuron: 'vDecay' must be in [0, 4096]"),
        ("layer/0/neuron/iDecay", np.int64(-1), "layer/0: neuron: 'iDecay' must be in [0, 4096]"),
        ("layer/1/padding", np.array([-1, -1]), "layer/1: 'padding' must be in [0,"),
        ("layer/1/stride", np.array([0, 1]), "layer/1: 'stride' must be in [1,"),
        ("layer/1/shape", np.array([4, 4, -4]), "layer/1: 'shape' must be in [1,"),
    ],
)  # fmt: skip
def test_each_bad_number_is_named(net, key, value, says, params):
    _replace(net, key, value)
    with pytest.raises(UserError) as exc:
        read_netx(net, params=params)
    assert str(exc.value).startswith(f"{net}: ") and says in str(exc.value)


@pytest.mark.parametrize("bits", [99, -1])
def test_message_widths_lava_cannot_send_are_refused(net, bits):
    with h5py.File(net, "r+") as f:
        f["layer/1/neuron"].create_dataset("messageBits", data=bits)
    with pytest.raises(UserError, match=r"layer/1: neuron: 'messageBits' must be in \[0, 24\]"):
        read_netx(net)


def test_weights_beyond_the_targets_bits_are_refused(net):
    network = read_netx(net)
    assert len(partition_geometry(network, weight_bits=8)) == 3  # [-256, 254] holds -72 .. 70
    with pytest.raises(UserError, match=r"layer1: 'weight' holds values from -72 to 70, beyond"):
        partition_geometry(network, weight_bits=6)  # [-64, 62]


def test_a_soft_link_loop_is_a_damaged_file(net):
    with h5py.File(net, "r+") as f:
        del f["layer/1/weight"]
        f["layer/1/weight"] = h5py.SoftLink("/layer/1/weight")
    with pytest.raises(UserError, match="damaged netx file"):
        read_netx(net)
