"""The vectorised scorer against a line-by-line transliteration of the devkit's loops.

``_devkit_ap`` below follows ``evaluate_object.cpp`` (``cleanData``, ``computeStatistics``,
``getThresholds``, ``eval_class``) statement by statement, with plain Python loops; overlaps come
from ``evaluation.iou`` (tested on their own). Random frames with all three classes, their
neighbouring classes, DontCare regions, small and occluded objects, and noisy detections.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from snn_deploy.data.labels import Object3D
from snn_deploy.evaluation.iou import bev_iou, image_iou, iou_3d
from snn_deploy.evaluation.kitti_ap import camera_boxes, evaluate_objects, image_boxes

MIN_HEIGHT = [40, 25, 25]
MAX_OCC = [0, 1, 2]
MAX_TRUNC = [0.15, 0.3, 0.5]
MIN_OV = {"car": 0.7, "pedestrian": 0.5, "cyclist": 0.5}
NO_DET = -10000000


def _clean(cls, gt, det, diff):
    ignored_gt, ignored_det, dc, n_gt = [], [], [], 0
    for g in gt:
        height = g.bbox2d[3] - g.bbox2d[1]
        if g.cls.lower() == cls:
            valid = 1
        elif cls == "pedestrian" and g.cls.lower() == "person_sitting":
            valid = 0
        elif cls == "car" and g.cls.lower() == "van":
            valid = 0
        else:
            valid = -1
        ignore = (
            g.occlusion > MAX_OCC[diff]
            or g.truncation > MAX_TRUNC[diff]
            or (height <= MIN_HEIGHT[diff])
        )
        if valid == 1 and not ignore:
            ignored_gt.append(0)
            n_gt += 1
        elif valid == 0 or (ignore and valid == 1):
            ignored_gt.append(1)
        else:
            ignored_gt.append(-1)
    for i, g in enumerate(gt):
        if g.cls.lower() == "dontcare":
            dc.append(i)
    for d in det:
        valid = 1 if d.cls.lower() == cls else -1
        height = int(math.fabs(d.bbox2d[1] - d.bbox2d[3]))
        if height < MIN_HEIGHT[diff]:
            ignored_det.append(1)
        elif valid == 1:
            ignored_det.append(0)
        else:
            ignored_det.append(-1)
    return ignored_gt, ignored_det, dc, n_gt


def _stats(ov, dc_ov, det, ignored_gt, ignored_det, dc, compute_fp, min_ov, thresh=0.0):
    tp = fp = fn = 0
    v = []
    assigned = [False] * len(det)
    ignored_threshold = [compute_fp and d.score < thresh for d in det]
    for i in range(len(ignored_gt)):
        if ignored_gt[i] == -1:
            continue
        det_idx, valid_detection, max_overlap, assigned_ignored = -1, NO_DET, 0.0, False
        for j in range(len(det)):
            if ignored_det[j] == -1 or assigned[j] or ignored_threshold[j]:
                continue
            overlap = ov[j, i]
            if not compute_fp and overlap > min_ov and det[j].score > valid_detection:
                det_idx, valid_detection = j, det[j].score
            elif (compute_fp and overlap > min_ov and (overlap > max_overlap or assigned_ignored)
                  and ignored_det[j] == 0):  # fmt: skip
                max_overlap, det_idx, valid_detection, assigned_ignored = overlap, j, 1, False
            elif (
                compute_fp
                and overlap > min_ov
                and valid_detection == NO_DET
                and (ignored_det[j] == 1)
            ):
                det_idx, valid_detection, assigned_ignored = j, 1, True
        if valid_detection == NO_DET and ignored_gt[i] == 0:
            fn += 1
        elif valid_detection != NO_DET and (ignored_gt[i] == 1 or ignored_det[det_idx] == 1):
            assigned[det_idx] = True
        elif valid_detection != NO_DET:
            tp += 1
            v.append(det[det_idx].score)
            assigned[det_idx] = True
    if compute_fp:
        for i in range(len(det)):
            if not (assigned[i] or ignored_det[i] in (-1, 1) or ignored_threshold[i]):
                fp += 1
        nstuff = 0
        if dc_ov is not None:
            for k in range(len(dc)):
                for j in range(len(det)):
                    if assigned[j] or ignored_det[j] in (-1, 1) or ignored_threshold[j]:
                        continue
                    if dc_ov[j, k] > min_ov:
                        assigned[j] = True
                        nstuff += 1
        fp -= nstuff
    return tp, fp, fn, v


def _thresholds(v, n_gt):
    v = sorted(v, reverse=True)
    t, current = [], 0.0
    for i in range(len(v)):
        left = (i + 1) / n_gt
        right = (i + 2) / n_gt if i < len(v) - 1 else left
        if (right - current) < (current - left) and i < len(v) - 1:
            continue
        t.append(v[i])
        current += 1.0 / 40.0
    return t


def _devkit_ap(gts, dets, cls, metric, diff):
    frames = []
    for gt, det in zip(gts, dets, strict=True):
        if metric == "2d":
            ov = image_iou(image_boxes(det), image_boxes(gt))
        else:
            fn = bev_iou if metric == "bev" else iou_3d
            ov = fn(camera_boxes(det), camera_boxes(gt))
        dcs = [g for g in gt if g.cls == "DontCare"]
        dc_ov = image_iou(image_boxes(det), image_boxes(dcs), "a") if metric == "2d" else None
        frames.append((ov, dc_ov, det) + _clean(cls, gt, det, diff))
    n_gt = sum(f[-1] for f in frames)
    if n_gt == 0:
        return None
    v = []
    for ov, dc_ov, det, ig, idt, dc, _ in frames:
        v += _stats(ov, dc_ov, det, ig, idt, dc, False, MIN_OV[cls])[3]
    thresholds = _thresholds(v, n_gt)
    precision = [0.0] * 41
    for t, thr in enumerate(thresholds):
        tp = fp = 0
        for ov, dc_ov, det, ig, idt, dc, _ in frames:
            s = _stats(ov, dc_ov, det, ig, idt, dc, True, MIN_OV[cls], thr)
            tp, fp = tp + s[0], fp + s[1]
        precision[t] = tp / (tp + fp)
    for t in range(len(thresholds)):
        precision[t] = max(precision[t:])
    return sum(precision[1:]) / 40 * 100, sum(precision[0::4]) / 11 * 100


DIMS = {"Car": (1.5, 1.6, 3.9), "Van": (2.0, 1.9, 5.0), "Pedestrian": (1.75, 0.6, 0.8),
        "Person_sitting": (1.2, 0.6, 0.8), "Cyclist": (1.7, 0.6, 1.8)}  # fmt: skip


def _scene(rng, frames=30):
    classes = ["Car"] * 5 + ["Pedestrian"] * 3 + ["Cyclist"] * 2 + ["Van", "Person_sitting"]
    gts, dets = [], []
    for _ in range(frames):
        gt, det = [], []
        for _ in range(rng.integers(3, 9)):
            cls = classes[rng.integers(len(classes))]
            x, z = rng.uniform(-15, 15), rng.uniform(5, 50)
            h, w, l = DIMS[cls]
            u, top = 620 + 720 * x / z, 175 - 720 * 0.2 / z
            height = 720 * h / z
            box = np.array([u - 720 * l / z / 2, top, u + 720 * l / z / 2, top + height])
            occ, trunc = int(rng.integers(0, 3)), float(rng.choice([0.0, 0.0, 0.2, 0.4, 0.6]))
            ry = rng.uniform(-3, 3)
            gt.append(Object3D(cls, trunc, occ, -10, box, np.array([h, w, l]),
                               np.array([x, 1.6, z]), ry))  # fmt: skip
            for _ in range(rng.integers(0, 3)):  # noisy detections, sometimes of another class
                dcls = cls if rng.random() < 0.85 else classes[rng.integers(len(classes))]
                if dcls in ("Van", "Person_sitting"):
                    dcls = {"Van": "Car", "Person_sitting": "Pedestrian"}[dcls]
                det.append(Object3D(dcls, 0.0, 0, -10, box + rng.normal(0, 4, 4),
                                    np.array([h, w, l]) * (1 + rng.normal(0, 0.08, 3)),
                                    np.array([x, 1.6, z]) + rng.normal(0, 0.25, 3),
                                    ry + rng.normal(0, 0.2), float(rng.random())))  # fmt: skip
        for _ in range(rng.integers(0, 3)):  # false positives, some inside DontCare regions
            u, v = rng.uniform(0, 1200), rng.uniform(150, 300)
            box = np.array([u, v, u + rng.uniform(10, 80), v + rng.uniform(15, 90)])
            if rng.random() < 0.5:
                gt.append(Object3D.dont_care(box + np.array([-5, -5, 5, 5])))
            cls = ["Car", "Pedestrian", "Cyclist"][rng.integers(3)]
            det.append(Object3D(cls, 0.0, 0, -10, box, np.array(DIMS[cls]),
                                np.array([rng.uniform(-15, 15), 1.6, rng.uniform(5, 50)]),
                                0.0, float(rng.random())))  # fmt: skip
        gts.append(gt)
        dets.append(det)
    return gts, dets


@pytest.mark.parametrize("seed", [0, 1])
def test_vectorised_scorer_equals_the_devkit_loops(seed):
    gts, dets = _scene(np.random.default_rng(seed))
    ev = evaluate_objects(gts, dets, small_sets="devkit")
    r40, r11 = ev.table("R40"), ev.table("R11")
    checked = 0
    for cls in ("car", "pedestrian", "cyclist"):
        for metric in ("bev", "3d", "2d"):
            for diff, name in enumerate(("easy", "moderate", "hard")):
                want = _devkit_ap(gts, dets, cls, metric, diff)
                if want is None:
                    assert r40[cls][metric][name] is None
                    continue
                assert r40[cls][metric][name] == pytest.approx(want[0], abs=1e-9)
                assert r11[cls][metric][name] == pytest.approx(want[1], abs=1e-9)
                checked += want[0] > 0
    assert checked >= 12  # most entries are non-trivial
