"""KITTI AP (devkit rules) on hand-built cases whose devkit answer is known by construction.

Most cases use 50 objects, one per frame: above 40 objects the threshold rule is the devkit's
``get_thresholds`` in both ``small_sets`` modes, so the expected figures are the devkit's.
"""

import numpy as np
import pytest

from snn_deploy.data.labels import Object3D
from snn_deploy.evaluation.kitti_ap import (
    FrameTruth,
    devkit_thresholds,
    evaluate,
    evaluate_objects,
    recall_position_thresholds,
)

DIMS = {"Car": (1.5, 1.6, 3.9), "Van": (2.0, 1.9, 5.0), "Pedestrian": (1.75, 0.6, 0.8),
        "Person_sitting": (1.2, 0.6, 0.8), "Cyclist": (1.7, 0.6, 1.8)}  # fmt: skip
N = 50


def obj(cls="Car", x=0.0, z=20.0, y=1.6, ry=0.3, box2d=(500, 150, 600, 250), trunc=0.0, occ=0,
        score=None, dx=0.0):  # fmt: skip
    return Object3D(cls, trunc, occ, -10.0, np.array(box2d, float), np.array(DIMS[cls]),
                    np.array([x + dx, y, z]), ry, score)  # fmt: skip


def det(cls="Car", score=0.9, **kw):
    return obj(cls, score=score, **kw)


def scored(gt, dets, **options):
    return evaluate_objects(gt, dets, **options)


def one_per_frame(cls="Car", n=N, scores=None):
    """n frames with one object each and its perfect detection (scores descending)."""
    scores = np.linspace(0.99, 0.5, n) if scores is None else scores
    return [[obj(cls)] for _ in range(n)], [[det(cls, float(s))] for s in scores]


@pytest.mark.parametrize("cls", ["Car", "Pedestrian", "Cyclist"])
def test_perfect_detections_give_100_everywhere(cls):
    gt, dets = one_per_frame(cls)
    for small_sets in ("recall-positions", "devkit"):
        ev = scored(gt, dets, small_sets=small_sets)
        for sampling in ("R40", "R11"):
            table = ev.table(sampling)[cls.lower()]
            for metric in ("bev", "3d", "2d"):
                assert table[metric] == {"easy": 100.0, "moderate": 100.0, "hard": 100.0}
    others = [c for c in ("car", "pedestrian", "cyclist") if c != cls.lower()]
    assert all(ev.table()[c]["bev"]["easy"] is None for c in others)


def test_one_miss():
    # 50 objects, 49 found: recall 0.98 reaches the recall steps 1/40 .. 39/40 (R40 39 of 40
    # points) and 0.0 .. 0.9 (R11 10 of 11 points)
    gt, dets = one_per_frame()
    dets[-1] = []
    ev = scored(gt, dets)
    assert ev.table("R40")["car"]["bev"]["moderate"] == pytest.approx(97.5)
    assert ev.table("R11")["car"]["3d"]["hard"] == pytest.approx(1000 / 11)


def test_one_false_positive_ranked_first():
    # the false positive outranks every true positive: precision 50/51 at the last threshold,
    # and the interpolated (monotone) precision is that everywhere
    gt, dets = one_per_frame()
    dets[0].append(det(score=1.0, x=8.0, box2d=(900, 150, 1000, 250)))
    ev = scored(gt, dets)
    for sampling in ("R40", "R11"):
        for metric in ("bev", "3d", "2d"):
            assert ev.table(sampling)["car"][metric]["easy"] == pytest.approx(100 * 50 / 51)


def test_false_positive_below_every_threshold_costs_nothing():
    gt, dets = one_per_frame()
    dets[0].append(det(score=0.01, x=8.0, box2d=(900, 150, 1000, 250)))
    assert evaluate(gt, dets)["car"]["bev"]["easy"] == 100.0


def test_dontcare_region_absorbs_a_2d_false_positive_only():
    gt, dets = one_per_frame()
    gt[0].append(Object3D.dont_care(np.array([880.0, 140.0, 1010.0, 260.0])))
    dets[0].append(det(score=1.0, x=8.0, box2d=(900, 150, 1000, 250)))
    table = evaluate(gt, dets)["car"]
    assert table["2d"]["easy"] == 100.0  # inside the DontCare box: not a false positive
    assert table["bev"]["easy"] == pytest.approx(100 * 50 / 51)  # DontCare has no 3D extent
    assert table["3d"]["easy"] == pytest.approx(100 * 50 / 51)


def test_ground_truth_below_the_height_limit_is_ignored_at_easy_only():
    # a 30 px object, never detected: too small for easy (40 px), a miss at moderate and hard
    gt, dets = one_per_frame()
    gt[0].append(obj(x=-6.0, box2d=(100, 150, 150, 180)))
    table = evaluate(gt, dets)["car"]["bev"]
    assert table["easy"] == 100.0
    assert table["moderate"] < 100.0 and table["moderate"] == table["hard"]
    # exactly 40 px is still too small for easy (the devkit ignores height <= 40)
    gt[0][-1] = obj(x=-6.0, box2d=(100, 150, 150, 190))
    assert evaluate(gt, dets)["car"]["bev"]["easy"] == 100.0


def test_detection_below_the_height_limit_is_no_false_positive():
    gt, dets = one_per_frame()
    # 39.9 px: the devkit truncates to 39 < 40, ignored at easy, a false positive at moderate
    dets[0].append(det(score=1.0, x=8.0, box2d=(900, 150, 930, 189.9)))
    table = evaluate(gt, dets)["car"]["bev"]
    assert table["easy"] == 100.0
    assert table["moderate"] == pytest.approx(100 * 50 / 51)
    # 20 px: ignored at every difficulty
    dets[0][-1] = det(score=1.0, x=8.0, box2d=(900, 150, 930, 170))
    assert evaluate(gt, dets)["car"]["bev"] == {"easy": 100.0, "moderate": 100.0, "hard": 100.0}


def test_occlusion_and_truncation_limits():
    gt, dets = one_per_frame()
    gt[0].append(obj(x=-6.0, box2d=(100, 150, 200, 250), occ=1))  # not easy, moderate
    gt[1].append(obj(x=-6.0, box2d=(100, 150, 200, 250), trunc=0.4))  # hard only
    ev = scored(gt, dets)
    assert ev.num_gt["car"] == {"easy": 50, "moderate": 51, "hard": 52}
    table = ev.table()["car"]["bev"]
    assert table["easy"] == 100.0
    # recall 50/51 and 50/52: the devkit's last threshold is the last true positive's score
    assert table["moderate"] == pytest.approx(97.5) and table["hard"] == pytest.approx(97.5)


def test_neighbouring_class_is_neither_missed_nor_a_false_positive():
    gt, dets = one_per_frame()
    gt[0].append(obj("Van", x=-6.0, box2d=(100, 150, 200, 250)))
    gt[1].append(obj("Van", x=-6.0, box2d=(100, 150, 200, 250)))
    on_van = det(score=1.0, x=-6.0, box2d=(100, 150, 200, 250))  # a car detection on the van
    on_van.dims_hwl = np.array(DIMS["Van"])
    dets[1].append(on_van)
    assert evaluate(gt, dets)["car"]["bev"]["easy"] == 100.0
    # a cyclist on a car is of no other class's concern: a miss for the car it replaces
    gt2, dets2 = one_per_frame()
    dets2[0] = [det("Cyclist", score=0.9)]
    ap = evaluate(gt2, dets2)
    assert ap["car"]["bev"]["easy"] == pytest.approx(97.5)
    assert ap["cyclist"]["bev"]["easy"] is None


def test_iou_is_taken_in_the_camera_frame():
    # 0.5 m lower (camera y points down): BEV unchanged, 3D overlap 1.0 m of 1.5 m -> IoU 0.5
    gt, dets = one_per_frame()
    dets = [[det(score=d[0].score, y=2.1)] for d in dets]
    table = evaluate(gt, dets)["car"]
    assert table["bev"]["easy"] == 100.0 and table["3d"]["easy"] == 0.0
    # 0.6 m along the car's heading: BEV IoU 3.3 / 4.5 = 0.733 (>= 0.7); 0.9 m: 0.625 (< 0.7)
    for shift, expected in ((0.6, 100.0), (0.9, 0.0)):
        moved = [
            [det(score=d[0].score, ry=0.0, dx=shift)] for d in one_per_frame()[1]
        ]  # fmt: skip
        same = [[obj(ry=0.0)] for _ in range(N)]
        assert evaluate(same, moved)["car"]["bev"]["easy"] == expected


def test_small_sets_default_is_the_devkit_rule_and_the_variant_is_named():
    # 5 objects found perfectly: the devkit's rule gives one threshold per true positive and
    # AP_R40 = (5 - 1) / 40; the recall-position rule (a project variant) samples every step
    gt, dets = one_per_frame(n=5)
    default = scored(gt, dets)
    assert default.table("R40")["car"]["bev"]["easy"] == pytest.approx(10.0)
    assert default.table("R11")["car"]["bev"]["easy"] == pytest.approx(200 / 11)
    doc = default.as_dict()
    assert doc["small_sets"] == "devkit" and doc["variants"] == []
    assert "project variant" not in doc["metric"]
    variant = scored(gt, dets, small_sets="recall-positions")
    assert variant.table("R40")["car"]["bev"]["easy"] == 100.0
    doc = variant.as_dict()
    assert doc["small_sets"] == "recall-positions"
    assert len(doc["variants"]) == 1 and "small_sets recall-positions" in doc["variants"][0]
    assert "project variants" in doc["metric"]
    both = scored([FrameTruth(g, None, np.ones(len(g), bool)) for g in gt], dets,
                  small_sets="recall-positions", region="bev-grid").as_dict()  # fmt: skip
    assert [v.split(":")[0] for v in both["variants"]] == [
        "region bev-grid",
        "small_sets recall-positions",
    ]


def test_the_cli_offers_the_scorer_s_rules_with_its_default():
    from snn_deploy.cli.commands.eval import command
    from snn_deploy.evaluation.kitti_ap import SMALL_SETS

    (opt,) = [p for p in command.params if p.name == "small_sets"]
    assert tuple(opt.type.choices) == SMALL_SETS and opt.default == SMALL_SETS[0] == "devkit"


def test_scope_and_warnings_count_frames_and_objects():
    gt, dets = one_per_frame(n=5)
    ev = scored(gt, dets)
    assert ev.frames == 5 and ev.num_gt["car"] == {"easy": 5, "moderate": 5, "hard": 5}
    assert ev.scope().startswith("5 frames;") and "car 5/5/5" in ev.scope()
    few_frames, few_objects = ev.warnings()
    assert "only 5 frames" in few_frames and "fewer than 20" in few_frames
    assert "fewer than 40 counted objects" in few_objects
    # pedestrians and cyclists: none counted, so no AP and nothing to warn about
    assert "for car:" in few_objects and "pedestrian" not in few_objects
    assert "cyclist" not in few_objects
    gt, dets = one_per_frame(n=39)  # 39 frames, 39 cars: enough frames, too few objects
    assert [w.split(" ")[0] for w in scored(gt, dets, classes=["Car"]).warnings()] == ["fewer"]
    gt, dets = one_per_frame(n=40)
    ev = scored(gt, dets, classes=["Car"])
    assert ev.warnings() == [] and ev.as_dict()["warnings"] == []
    assert ev.as_dict()["frames_scored"] == 40


def test_devkit_thresholds_on_known_lists():
    scores = list(np.linspace(1.0, 0.02, 50))  # 50 true positives of 100 objects
    t = devkit_thresholds(scores, 100)
    assert len(t) == 21  # recall 0 .. 0.5 in steps of 1/40
    assert t[0] == scores[0] and t[-1] == scores[-1]
    assert recall_position_thresholds([0.9, 0.8], 2) == [0.9] * 21 + [0.8] * 20


def test_outside_the_bev_grid_counts_unless_the_variant_is_named():
    gt, dets = one_per_frame()
    gt[0].append(obj(x=-6.0, box2d=(100, 150, 200, 250)))
    truth = [FrameTruth(g, None, np.array([True] * (len(g) - 1) + [i != 0])) for i, g in
             enumerate(gt)]  # fmt: skip
    assert evaluate(truth, dets)["car"]["bev"]["easy"] < 100.0  # KITTI: a miss
    assert evaluate(truth, dets, region="bev-grid")["car"]["bev"]["easy"] == 100.0


def test_no_detections_zero_and_no_ground_truth_none():
    gt, _ = one_per_frame()
    ap = evaluate(gt, [[] for _ in gt])
    assert ap["car"]["bev"]["easy"] == 0.0
    assert ap["pedestrian"]["bev"] == {"easy": None, "moderate": None, "hard": None}
    with pytest.raises(ValueError, match="frames"):
        evaluate(gt, [[]])


def test_the_few_objects_warning_names_a_class_counted_at_some_difficulty_only():
    from snn_deploy.evaluation.kitti_ap import Evaluation

    counts = {"car": {"easy": 50, "moderate": 60, "hard": 70},
              "pedestrian": {"easy": 0, "moderate": 3, "hard": 5},
              "cyclist": {"easy": 0, "moderate": 0, "hard": 0}}  # fmt: skip
    (few,) = Evaluation({}, counts, "all", "devkit", frames=40).warnings()
    assert "for pedestrian:" in few and "cyclist" not in few and "car" not in few
    none = {c: {"easy": 0, "moderate": 0, "hard": 0} for c in ("car", "cyclist")}
    assert Evaluation({}, none, "all", "devkit", frames=40).warnings() == []
