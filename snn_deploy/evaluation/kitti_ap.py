"""KITTI-style average precision for BEV and 3D detection (the official devkit's procedure).

For each class, metric (``bev``, ``3d``) and difficulty (easy, moderate, hard):

1. Ground truth of the class counts when ``0 <= difficulty <= level`` (Object3D.difficulty:
   0 easy, 1 moderate, 2 hard); a harder one, one without a difficulty (-1), and one of the
   neighbouring class (Van for Car, Person_sitting for Pedestrian) is *ignored*: missing it is no
   miss, and a detection matched to it is neither a true nor a false positive. Other classes
   (and DontCare) take no part. Detections carry no 2D image box here, so the devkit's minimum
   detection height filter does not apply.
2. Per frame, each ground-truth box takes the unassigned detection of the class with overlap
   above the class threshold (IoU 0.7 for Car, 0.5 for Pedestrian and Cyclist): the highest
   scoring one to collect the scores of true positives, the best-overlapping one when counting.
3. From the true-positive scores, one score threshold per recall point ``k / 40`` (k = 0..40,
   see ``score_thresholds``); at each, precision = TP / (TP + FP); precision is made monotone
   (max over higher recalls) and AP is the mean of the 40 values at recall 1/40 .. 1 ("R40"),
   in percent.

A class/difficulty with no ground truth to find has no AP: it is reported as None (JSON null).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from snn_deploy.evaluation.iou import bev_iou, iou_3d
from snn_deploy.models.decode import Detection

DIFFICULTIES: tuple[str, ...] = ("easy", "moderate", "hard")
METRICS: tuple[str, ...] = ("bev", "3d")
MIN_OVERLAP: dict[str, float] = {"Car": 0.7, "Pedestrian": 0.5, "Cyclist": 0.5}
"""KITTI's IoU thresholds per class (BEV and 3D); other classes default to 0.5."""
NEIGHBOUR_CLASS: dict[str, str] = {"Car": "Van", "Pedestrian": "Person_sitting"}
NUM_SAMPLE_POINTS = 41


@dataclass(frozen=True)
class GroundTruth:
    """One labelled object: KITTI class name, LiDAR box ``[x,y,z,l,w,h,yaw]``, difficulty
    (0 easy, 1 moderate, 2 hard, -1 none: always ignored)."""

    cls: str
    box: np.ndarray
    difficulty: int

    def __post_init__(self) -> None:
        box = np.asarray(self.box, dtype=np.float64).reshape(-1)
        if box.shape != (7,):
            raise ValueError(f"GroundTruth box needs 7 values, got {box.shape}")
        if self.difficulty not in (-1, 0, 1, 2):
            raise ValueError(f"difficulty must be -1, 0, 1 or 2, got {self.difficulty}")
        object.__setattr__(self, "box", box)


def class_key(cls: str) -> str:
    """JSON key of a class: ``Car`` -> ``car``."""
    return cls.lower()


def _gt_flags(gts: Sequence[GroundTruth], cls: str, level: int) -> np.ndarray:
    """Per ground truth: 0 counts, 1 ignored, -1 not this class (devkit ``clean_data``)."""
    flags = np.full(len(gts), -1, dtype=np.int64)
    neighbour = NEIGHBOUR_CLASS.get(cls)
    for i, g in enumerate(gts):
        if g.cls == cls:
            flags[i] = 0 if 0 <= g.difficulty <= level else 1
        elif neighbour is not None and g.cls == neighbour:
            flags[i] = 1
    return flags


def _statistics(
    overlaps: np.ndarray,
    gt_flags: np.ndarray,
    det_flags: np.ndarray,
    scores: np.ndarray,
    min_overlap: float,
    threshold: float,
    compute_fp: bool,
) -> tuple[int, int, int, list[float]]:
    """Devkit ``compute_statistics`` for one frame: (tp, fp, fn, tp scores).

    ``overlaps`` is (num_det, num_gt); ``det_flags`` 0 valid, 1 ignored, -1 other class.
    """
    num_det = len(scores)
    assigned = np.zeros(num_det, dtype=bool)
    below = scores < threshold if compute_fp else np.zeros(num_det, dtype=bool)
    usable = (det_flags != -1) & ~below
    tp = fp = fn = 0
    tp_scores: list[float] = []
    for i in np.flatnonzero(gt_flags != -1):
        cand = usable & ~assigned & (overlaps[:, i] > min_overlap)
        det = -1
        if cand.any():
            if not compute_fp:
                idx = np.flatnonzero(cand)
                det = int(idx[np.argmax(scores[idx])])
            else:
                valid = np.flatnonzero(cand & (det_flags == 0))
                if len(valid):
                    det = int(valid[np.argmax(overlaps[valid, i])])
                else:
                    det = int(np.flatnonzero(cand & (det_flags == 1))[0])
        if det < 0:
            if gt_flags[i] == 0:
                fn += 1
        elif gt_flags[i] == 1 or det_flags[det] == 1:
            assigned[det] = True
        else:
            tp += 1
            tp_scores.append(float(scores[det]))
            assigned[det] = True
    if compute_fp:
        fp = int(np.sum(~assigned & (det_flags == 0) & ~below))
    return tp, fp, fn, tp_scores


def score_thresholds(tp_scores: Sequence[float], num_gt: int) -> list[float]:
    """Score threshold of each of the 41 recall points ``r_k = k / 40`` (k = 0..40).

    ``r_k``'s threshold is the score of the ``ceil(r_k * num_gt)``-th best true positive (the
    first, for k = 0): the highest threshold whose recall reaches ``r_k``. Recall points beyond
    the reachable recall get none, so the list may be shorter than 41. (The devkit's
    ``get_thresholds`` advances one recall step per true positive, which caps AP at
    ``(num_gt - 1) / 40`` when there are fewer than 40 objects; this picks the same thresholds
    when there are many.)
    """
    scores = sorted(tp_scores, reverse=True)
    thresholds = []
    for k in range(NUM_SAMPLE_POINTS):
        needed = max(1, -(-k * num_gt // (NUM_SAMPLE_POINTS - 1)))  # ceil(k * n / 40)
        if needed > len(scores):
            break
        thresholds.append(scores[needed - 1])
    return thresholds


def average_precision(
    overlaps: list[np.ndarray],
    gt_flags: list[np.ndarray],
    det_flags: list[np.ndarray],
    scores: list[np.ndarray],
    min_overlap: float,
) -> float | None:
    """AP_R40 in percent over frames (lists of per-frame arrays); None without ground truth."""
    num_gt = int(sum(int(np.sum(f == 0)) for f in gt_flags))
    if num_gt == 0:
        return None
    tp_scores: list[float] = []
    for ov, gf, df, sc in zip(overlaps, gt_flags, det_flags, scores, strict=True):
        tp_scores += _statistics(ov, gf, df, sc, min_overlap, 0.0, compute_fp=False)[3]
    thresholds = score_thresholds(tp_scores, num_gt)
    precision = np.zeros(NUM_SAMPLE_POINTS)
    at_threshold: dict[float, float] = {}  # few objects: many recall points share a threshold
    for t, thr in enumerate(thresholds):
        if thr not in at_threshold:
            tp = fp = 0
            for ov, gf, df, sc in zip(overlaps, gt_flags, det_flags, scores, strict=True):
                s = _statistics(ov, gf, df, sc, min_overlap, thr, compute_fp=True)
                tp += s[0]
                fp += s[1]
            at_threshold[thr] = tp / (tp + fp) if tp + fp else 0.0
        precision[t] = at_threshold[thr]
    for t in range(len(thresholds)):
        precision[t] = precision[t:].max()
    return float(precision[1:].sum() / (NUM_SAMPLE_POINTS - 1) * 100.0)


def evaluate(
    gt: Sequence[Sequence[GroundTruth]],
    dets: Sequence[Sequence[Detection]],
    classes: Sequence[str] = ("Car", "Pedestrian", "Cyclist"),
    min_overlap: dict[str, float] | None = None,
) -> dict[str, dict[str, dict[str, float | None]]]:
    """KITTI AP: ``{class_key: {"bev"|"3d": {"easy"|"moderate"|"hard": AP % or None}}}``.

    ``gt[i]`` and ``dets[i]`` belong to the same frame.
    """
    if len(gt) != len(dets):
        raise ValueError(f"{len(gt)} ground-truth frames but {len(dets)} detection frames")
    thresholds = {**MIN_OVERLAP, **(min_overlap or {})}
    result: dict[str, dict[str, dict[str, float | None]]] = {}
    for cls in classes:
        # per frame: this class's detections (score order) against all of the frame's GT
        frame_scores, frame_det_flags, frame_gts, overlap = [], [], [], {m: [] for m in METRICS}
        for gts, ds in zip(gt, dets, strict=True):
            own = sorted((d for d in ds if d.cls == cls), key=lambda d: -d.score)
            det_boxes = np.array([d.box for d in own]).reshape(-1, 7)
            gt_boxes = np.array([g.box for g in gts]).reshape(-1, 7)
            frame_scores.append(np.array([d.score for d in own], dtype=np.float64))
            frame_det_flags.append(np.zeros(len(own), dtype=np.int64))
            frame_gts.append(gts)
            overlap["bev"].append(bev_iou(det_boxes, gt_boxes))
            overlap["3d"].append(iou_3d(det_boxes, gt_boxes))
        per_metric: dict[str, dict[str, float | None]] = {}
        for metric in METRICS:
            per_metric[metric] = {}
            for level, name in enumerate(DIFFICULTIES):
                gt_flags = [_gt_flags(g, cls, level) for g in frame_gts]
                per_metric[metric][name] = average_precision(
                    overlap[metric],
                    gt_flags,
                    frame_det_flags,
                    frame_scores,
                    thresholds.get(cls, 0.5),
                )
        result[class_key(cls)] = per_metric
    return result


def ground_truth_from_frame(frame, bev_range: tuple[tuple[float, float], ...] | None = None):
    """A data ``Frame``'s labels as ``GroundTruth`` (DontCare dropped: BEV/3D ignore it).

    With ``bev_range`` ``((x0, x1), (y0, y1))``, objects whose centre lies outside are kept but
    ignored (difficulty -1): a detector cannot see beyond its grid, so they are neither missed
    nor a reason to reject a detection.
    """
    out = []
    for obj in frame.objects:
        if obj.cls == "DontCare":
            continue
        box = obj.to_lidar_box(frame.calib)
        difficulty = obj.difficulty
        if bev_range is not None:
            (x0, x1), (y0, y1) = bev_range
            if not (x0 <= box[0] < x1 and y0 <= box[1] < y1):
                difficulty = -1
        out.append(GroundTruth(obj.cls, box, difficulty))
    return out
