"""``energy`` for any netx file: spikes from a .npy, or an input layer driven by its bias."""

from __future__ import annotations

import numpy as np
import pytest

from snn_deploy.errors import UserError


def test_netx_report_from_input_spikes(small_net, tmp_path):
    from snn_deploy.app.energy import netx_report

    rng = np.random.default_rng(1)
    spikes = (rng.random((8, 6, 1, 5)) < 0.4).astype(np.int64)
    npy = tmp_path / "in.npy"
    np.save(npy, spikes)
    doc = netx_report(small_net, npy, progress=False, target_names=("loihi2", "rtx2080"))
    loihi = doc["targets"]["loihi2"]
    # layer 0 sees every input spike with its fan-out (4 output channels, borders thinned)
    assert doc["layers"][0]["synops"] > 0 and doc["layers"][0]["acs"] == doc["layers"][0]["synops"]
    assert doc["network"]["steps_per_frame"] == 5
    # no sensor: steps back to back, so the whole latency is backbone time
    assert loihi["T_BbTot"]["value"] == pytest.approx(loihi["T_Bb"]["value"])
    assert doc["targets"]["rtx2080"]["T_Bb"]["basis"] == "modelled"


def test_netx_report_from_an_input_layer_bias(tmp_path, netx_writer):
    from snn_deploy.app.energy import netx_report

    net = tmp_path / "biased.net"
    netx_writer(net, (6, 6, 2), [(3, 3, 1, 1)], input_layer=True)
    bias = np.full((6, 6, 2), 30, dtype=np.int64)  # netx input-layer bias_mant, Lava order
    npy = tmp_path / "bias.npy"
    np.save(npy, bias)
    with pytest.raises(UserError, match="--steps"):
        netx_report(net, npy, progress=False)
    doc = netx_report(net, npy, num_steps=6, progress=False, target_names=("loihi2",))
    assert doc["network"]["input_kind"] == "input-layer bias"
    assert [lc["kind"] for lc in doc["layers"]] == ["input", "conv"]
    assert doc["layers"][0]["out_spikes"] > 0  # the bias drives the input layer
    assert doc["layers"][1]["synops"] > 0
