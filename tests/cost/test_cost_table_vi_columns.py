"""The Table VI block of ``energy``'s report has M_Sensor and M_Feat only where they apply: a
LiDAR deployment's sensor packets and tap features, never a netx file's."""

from __future__ import annotations

import numpy as np


def test_a_netx_report_has_no_sensor_or_feature_memory(small_net, tmp_path):
    from snn_deploy.app.energy import netx_report
    from snn_deploy.cost.tables import render_markdown

    rng = np.random.default_rng(1)
    npy = tmp_path / "in.npy"
    np.save(npy, (rng.random((8, 6, 1, 5)) < 0.4).astype(np.int64))
    doc = netx_report(small_net, npy, progress=False, target_names=("loihi2",))
    row = doc["table_vi"]["network"]
    assert "m_sensor_bytes" not in row and "m_feat_bytes" not in row
    text = render_markdown(doc)
    assert "| Backbone | Spars. | MACs | ACs |\n" in text
    assert "M_Sensor" not in text and "M_Feat" not in text and "0.0000 MB" not in text


def test_a_deployment_report_keeps_its_memory_columns():
    from snn_deploy.cost.tables import build_report, render_markdown

    vi = {"SCNet (streaming)": {"sparsity": 0.99, "macs": 1e6, "acs": 2e8,
                                "m_sensor_bytes": 2.0e4, "m_feat_bytes": 4.8e5}}  # fmt: skip
    text = render_markdown(build_report({"frames": 1}, [], table_vi=vi))
    assert "| Backbone | Spars. | MACs | ACs | M_Sensor | M_Feat |" in text
    assert "| SCNet (streaming) | 0.9900 | 1e+06 | 2e+08 | 0.0200 MB | 0.4800 MB |" in text
