"""MAC counting and the dense timing helpers."""

from __future__ import annotations

import torch


def test_conv_macs_by_hand():
    from snn_deploy.runtime.full_scan import conv_macs

    net = torch.nn.Sequential(torch.nn.Conv2d(2, 3, 3, padding=1), torch.nn.Flatten(),
                              torch.nn.Linear(48, 5))  # fmt: skip
    macs = dict(conv_macs(net, torch.zeros(1, 2, 4, 4)))
    assert macs == {"0": 3 * 4 * 4 * (3 * 3 * 2), "2": 48 * 5}


def test_dense_reference_runs_on_the_recipe(tiny_recipe, sim_data):
    from snn_deploy.data.kitti import KittiDataset
    from snn_deploy.encoding.config import EncodingConfig
    from snn_deploy.encoding.spikecloud import encode_points
    from snn_deploy.runtime.full_scan import FullScanReference

    frame = KittiDataset(sim_data, "all").load("000000")
    cloud = encode_points(frame.points, EncodingConfig.model_validate(tiny_recipe["encoding"]))
    timing, outputs, nonzero = FullScanReference(tiny_recipe).run(cloud, repeats=1)
    assert timing.backbone_s > 0 and timing.head_s > 0
    # four 3x3 blocks, 4 channels, strides 2, 1, 2, 1 on 32 x 32: 16x16, 16x16, 8x8, 8x8
    assert [m for _, m in timing.backbone_macs] == [16 * 16 * 4 * 9, 16 * 16 * 4 * 36,
                                                    8 * 8 * 4 * 36, 8 * 8 * 4 * 36]  # fmt: skip
    assert set(outputs) == {"heatmap", "offset", "z", "dims", "rot", "iou"}
    assert 0 <= nonzero <= 4 * (8 * 8 + 8 * 8)


def test_dense_netx_update_times_every_layer_kind():
    from snn_deploy.netx import LayerGeometry
    from snn_deploy.runtime.full_scan import time_dense_netx_update

    layers = [
        LayerGeometry(0, "in", "input", (6, 6, 1), (6, 6, 1)),
        LayerGeometry(1, "c", "conv", (6, 6, 1), (3, 3, 2), (3, 3), (2, 2), (1, 1)),
        LayerGeometry(2, "fc", "dense", (18,), (4,)),
    ]
    runs = time_dense_netx_update(layers, repeats=2)
    assert len(runs) == 2 and min(runs) > 0
