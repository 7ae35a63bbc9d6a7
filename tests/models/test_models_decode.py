"""Numpy decoding of head outputs into boxes."""

import numpy as np
import pytest

from snn_deploy.models.decode import (
    HEAD_OUTPUTS,
    DecodeConfig,
    Detection,
    decode_head_outputs,
    max_pool_keep,
)

CFG = DecodeConfig(("Car", "Pedestrian"), x_min=0.0, y_min=-4.0, cell_x=1.0, cell_y=0.5, top_k=5)


def _outputs(h=6, w=8):
    o = {
        "heatmap": np.full((1, 2, h, w), -10.0, np.float32),
        "offset": np.zeros((1, 2, h, w), np.float32),
        "z": np.zeros((1, 1, h, w), np.float32),
        "dims": np.zeros((1, 3, h, w), np.float32),
        "rot": np.zeros((1, 2, h, w), np.float32),
        "iou": np.full((1, 1, h, w), 10.0, np.float32),
    }
    o["rot"][:, 1] = 1.0
    return o


def test_decode_single_peak_to_box():
    o = _outputs()
    o["heatmap"][0, 0, 2, 3] = 3.0
    o["offset"][0, :, 2, 3] = (0.25, 0.5)
    o["z"][0, 0, 2, 3] = -0.9
    o["dims"][0, :, 2, 3] = np.log([4.0, 1.8, 1.5])
    o["rot"][0, :, 2, 3] = (1.0, 0.0)  # sin, cos -> yaw = pi/2
    dets = decode_head_outputs(o, CFG, score_threshold=0.3)
    assert len(dets) == 1 and len(dets[0]) == 1
    d = dets[0][0]
    assert d.cls == "Car"
    # x = 0 + (2 + 0.25) * 1, y = -4 + (3 + 0.5) * 0.5
    np.testing.assert_allclose(d.box, [2.25, -2.25, -0.9, 4.0, 1.8, 1.5, np.pi / 2], atol=1e-5)
    p = 1 / (1 + np.exp(-3.0))
    q = 1 / (1 + np.exp(-10.0))
    assert d.score == pytest.approx(p**0.5 * q**0.5, rel=1e-5)


def test_decode_tuple_equals_dict_and_suppresses_neighbours():
    o = _outputs()
    o["heatmap"][0, 1, 4, 4] = 2.0
    o["heatmap"][0, 1, 4, 5] = 1.0  # a weaker neighbour: not a local max
    a = decode_head_outputs(o, CFG, score_threshold=0.2)
    b = decode_head_outputs(tuple(o[n] for n in HEAD_OUTPUTS), CFG, score_threshold=0.2)
    assert [(d.cls, d.score) for d in a[0]] == [(d.cls, d.score) for d in b[0]]
    assert [d.cls for d in a[0]] == ["Pedestrian"]


def test_decode_empty_and_bad_shapes():
    assert decode_head_outputs(_outputs(), CFG, score_threshold=0.5) == [[]]
    o = _outputs()
    o["z"] = o["z"][:, :, :3]
    with pytest.raises(ValueError, match="z"):
        decode_head_outputs(o, CFG)
    with pytest.raises(ValueError, match="expected 6"):
        decode_head_outputs((o["heatmap"],), CFG)


def test_max_pool_keep():
    p = np.array([[[0.1, 0.9, 0.2], [0.3, 0.4, 0.8]]])
    assert max_pool_keep(p, 3).tolist() == [[[False, True, False], [False, False, False]]]
    assert max_pool_keep(p, 1).all()


def test_detection_validates_box():
    with pytest.raises(ValueError):
        Detection("Car", 0.5, np.zeros(6))
    with pytest.raises(ValueError):
        Detection("Car", 0.5, np.array([np.nan] * 7))


def test_decode_config_from_recipe_dict():
    cfg = DecodeConfig.from_recipe(
        {
            "encoding": {
                "grid": {"x_range": [0, 40], "y_range": [-20, 20], "dx": 0.25, "dy": 0.25}
            },
            "model": {"num_blocks": 7, "classes": ["Car"], "head": {"top_k": 7}},
        }
    )
    assert (cfg.cell_x, cfg.cell_y, cfg.top_k, cfg.y_min) == (2.0, 2.0, 7, -20.0)


def test_two_classes_peaking_at_one_cell_are_two_detections_on_one_box():
    """CenterPoint's rule, kept: top K over class x position. KITTI scores each class on its
    own, so a pedestrian and a cyclist peak at one cell are two detections; the regression
    at that cell gives both the same box (the BEV picture draws it once, with both labels)."""
    o = _outputs()
    o["heatmap"][0, 0, 2, 3] = 2.0  # Car
    o["heatmap"][0, 1, 2, 3] = 1.0  # Pedestrian, the same cell
    o["dims"][0, :, 2, 3] = np.log([0.8, 0.6, 1.7])
    dets = decode_head_outputs(o, CFG, score_threshold=0.3)[0]
    assert [d.cls for d in dets] == ["Car", "Pedestrian"]
    assert dets[0].score > dets[1].score
    assert np.array_equal(dets[0].box, dets[1].box)
