"""KITTI AP on hand-computed cases and the edge cases."""

import numpy as np
import pytest

from snn_deploy.evaluation.kitti_ap import GroundTruth, evaluate, score_thresholds
from snn_deploy.models.decode import Detection


def car(x, y=0.0, difficulty=0, cls="Car"):
    return GroundTruth(cls, np.array([x, y, -0.8, 4.0, 1.8, 1.5, 0.0]), difficulty)


def det(x, score, y=0.0, cls="Car", dx=0.0):
    return Detection(cls, score, np.array([x + dx, y, -0.8, 4.0, 1.8, 1.5, 0.0]))


def test_perfect_detections_give_100():
    gt = [[car(10), car(20)], [car(15, 5)]]
    dets = [[det(10, 0.9), det(20, 0.8)], [det(15, 0.7, 5)]]
    ap = evaluate(gt, dets)
    assert ap["car"]["bev"] == {"easy": 100.0, "moderate": 100.0, "hard": 100.0}
    assert ap["car"]["3d"]["moderate"] == 100.0


def test_no_detections_gives_zero_and_no_gt_gives_none():
    ap = evaluate([[car(10)]], [[]])
    assert ap["car"]["bev"]["easy"] == 0.0
    assert ap["pedestrian"]["bev"] == {"easy": None, "moderate": None, "hard": None}
    ap = evaluate([[]], [[det(10, 0.9)]])
    assert ap["car"]["bev"]["easy"] is None


def test_all_wrong_gives_zero():
    gt = [[car(10), car(30)]]
    dets = [[det(10, 0.9, dx=2.0), det(50, 0.8), det(30, 0.7, cls="Cyclist")]]
    ap = evaluate(gt, dets)
    assert ap["car"]["bev"]["easy"] == 0.0 and ap["car"]["3d"]["hard"] == 0.0


def test_false_positive_ranked_first_halves_precision():
    # 2 objects; ranking FP (0.95), TP (0.9), TP (0.8): recall 1/2 at precision 1/2, recall 1
    # at precision 2/3. Interpolated precision is 2/3 at every recall point: AP = 66.67.
    gt = [[car(10), car(20)]]
    dets = [[det(40, 0.95), det(10, 0.9), det(20, 0.8)]]
    assert evaluate(gt, dets)["car"]["bev"]["easy"] == pytest.approx(200 / 3)


def test_half_recall():
    # one of two found, no false positive: precision 1 up to recall 1/2 -> 20 of 40 points
    gt = [[car(10), car(20)]]
    assert evaluate(gt, [[det(10, 0.9)]])["car"]["bev"]["easy"] == pytest.approx(50.0)


def test_iou_threshold_per_class():
    # shifted 0.6 m along x: BEV IoU (3.4 / 4.6) = 0.739 for a car (>= 0.7 counts)
    assert evaluate([[car(10)]], [[det(10, 0.9, dx=0.6)]])["car"]["bev"]["easy"] == 100.0
    # shifted 0.9 m: IoU 3.1 / 4.9 = 0.633 < 0.7 -> miss for a car
    assert evaluate([[car(10)]], [[det(10, 0.9, dx=0.9)]])["car"]["bev"]["easy"] == 0.0
    # ... but a pedestrian-sized 0.5 threshold with the same geometry would match
    ped = [[car(10, cls="Pedestrian")]]
    ap = evaluate(ped, [[det(10, 0.9, dx=0.9, cls="Pedestrian")]])
    assert ap["pedestrian"]["bev"]["easy"] == 100.0


def test_difficulty_filtering_and_ignored_objects():
    # a moderate object: not counted for easy (and a detection on it is no FP there)
    gt = [[car(10, difficulty=0), car(20, difficulty=1)]]
    only_easy_found = [[det(10, 0.9)]]
    ap = evaluate(gt, only_easy_found)["car"]["bev"]
    assert ap["easy"] == 100.0 and ap["moderate"] == pytest.approx(50.0)
    both = [[det(20, 0.95), det(10, 0.9)]]
    assert evaluate(gt, both)["car"]["bev"]["easy"] == 100.0
    # difficulty -1 (e.g. outside the grid) is ignored at every level
    gt = [[car(10), car(20, difficulty=-1)]]
    ap = evaluate(gt, [[det(20, 0.95), det(10, 0.9)]])["car"]["bev"]
    assert ap == {"easy": 100.0, "moderate": 100.0, "hard": 100.0}


def test_van_is_ignored_for_car_not_a_false_positive():
    gt = [[car(10), car(20, cls="Van")]]
    ap = evaluate(gt, [[det(20, 0.95), det(10, 0.9)]])
    assert ap["car"]["bev"]["easy"] == 100.0


def test_one_detection_cannot_match_two_objects():
    gt = [[car(10), car(10.3)]]  # overlapping objects, one detection
    ap = evaluate(gt, [[det(10.15, 0.9)]])
    assert ap["car"]["bev"]["easy"] == pytest.approx(50.0)


def test_score_thresholds_one_per_recall_point():
    t = score_thresholds([0.9, 0.5], num_gt=2)
    assert len(t) == 41 and t[0] == 0.9 and t[20] == 0.9 and t[21] == 0.5 and t[40] == 0.5
    assert score_thresholds([0.9], num_gt=4) == [0.9] * 11  # recall 1/4 reaches k <= 10


def test_frame_count_mismatch():
    with pytest.raises(ValueError):
        evaluate([[]], [])
