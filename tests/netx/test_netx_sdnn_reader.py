"""The netx reader's sigma-delta parameters and delays, as lava-dl netx builds them."""

from __future__ import annotations

import numpy as np
import pytest

from snn_deploy.errors import UserError
from snn_deploy.netx import DenseBlock, InputBlock, SdnnNeuron, read_netx, write_netx
from snn_deploy.netx.testing import lava_dl_test_data

NETX_TESTS = lava_dl_test_data("pilotnet_sdnn")


@pytest.mark.skipif(NETX_TESTS is None, reason="lava-dl's netx test data is absent")
def test_pilotnet_sdnn_processes_thresholds_and_biases():
    import h5py

    path = NETX_TESTS / "gts/pilotnet_sdnn/network.net"
    net = read_netx(path, params=True)
    assert [layer.sdnn.process for layer in net.layers] == (
        ["delta"] + ["sigma_delta"] * 7 + ["sigma"]
    )
    assert [layer.sdnn.vth for layer in net.layers] == [0, 13, 0, 0, 0, 23, 1, 6, 0]
    assert all(layer.neuron is None for layer in net.layers)
    assert [layer.input_message_bits for layer in net.layers] == [0] + [16] * 8
    with h5py.File(path) as f:
        stored = f["layer/1/bias"][()]
    conv1 = net.layers[1].sdnn.bias
    assert conv1.dtype == np.int32 and conv1.shape == (49, 16, 24)
    assert np.array_equal(conv1[3, 5], stored.astype(int))  # netx truncates the float bias
    assert not net.layers[0].sdnn.bias.any()  # netx gives an input layer no bias


def _dense_net(tmp_path, delay, n_out=3, n_in=4):
    path = tmp_path / "d.net"
    blocks = [InputBlock((n_in,), SdnnNeuron(vth=0)),
              DenseBlock(np.ones((n_out, n_in)), SdnnNeuron(vth=0), delay=delay)]  # fmt: skip
    write_netx(path, blocks)
    return path


def test_delays_expand_as_netx_does(tmp_path):
    per_out = read_netx(_dense_net(tmp_path, np.array([1, 2, 3])), params=True).layers[1].delay
    assert per_out.tolist() == [[1] * 4, [2] * 4, [3] * 4]
    per_in = read_netx(_dense_net(tmp_path, np.array([0, 5, 70, 9])), params=True).layers[1].delay
    assert per_in.tolist() == [[0, 5, 62, 9]] * 3  # clipped to netx's 62
    scalar = read_netx(_dense_net(tmp_path, np.array(2.7)), params=True).layers[1].delay
    assert scalar.tolist() == [[2] * 4] * 3  # netx's astype(int) truncates
    full = np.arange(12).reshape(3, 4)
    assert np.array_equal(read_netx(_dense_net(tmp_path, full), params=True).layers[1].delay, full)


def test_bad_delays_are_refused_by_name(tmp_path):
    with pytest.raises(UserError, match="layer/1: delay of shape"):
        read_netx(_dense_net(tmp_path, np.array([1, 2])), params=True)
    with pytest.raises(UserError, match="negative delay"):
        read_netx(_dense_net(tmp_path, np.array([1, -2, 3])), params=True)
    assert read_netx(_dense_net(tmp_path, np.array([1, 2]))).layers[1].has_delay  # geometry only
