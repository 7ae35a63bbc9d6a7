"""KITTI object-detection AP by the rules of the official devkit (``evaluate_object.cpp``).

Inputs are KITTI label lines (``Object3D``): ground truth as in ``label_2`` (DontCare included),
detections as in a result file (a score, a 2D box, the 3D box in the rectified camera frame).
For each class (Car, Pedestrian, Cyclist), metric (``2d`` image box, ``bev``, ``3d``) and
difficulty (easy, moderate, hard), as the devkit does:

1. ``clean_data``: ground truth of the class counts when occlusion <= 0/1/2, truncation <=
   0.15/0.30/0.50 and 2D height > 40/25/25 px; otherwise it is *ignored* (missing it is no miss,
   a detection matched to it is no false positive); so is the neighbouring class (Van for Car,
   Person_sitting for Pedestrian). A detection whose 2D box is shorter than the difficulty's
   minimum height (the devkit truncates the height to an integer first) is ignored too. Other
   classes take no part. Every labelled object counts, wherever it lies.
2. ``compute_statistics`` per frame: each ground truth takes an unassigned detection with
   overlap above the class's minimum (0.7 Car, 0.5 Pedestrian / Cyclist): the highest scoring
   one while collecting true-positive scores, the best-overlapping valid one when counting (an
   ignored one only if no valid one overlaps). Unassigned valid detections are false
   positives, except those covering a DontCare region (2D overlap / detection area above the
   minimum; DontCare boxes have no 3D extent, so this acts on the ``2d`` metric).
3. ``get_thresholds``: from the true-positive scores, one score threshold per recall step of
   1/40; at each, precision = TP / (TP + FP), made monotone (max over the later thresholds).
   AP_R40 = mean of precision[1..40], AP_R11 = mean of precision[0, 4, ..., 40], in percent.

Overlaps are in the rectified camera frame: BEV in the (x, z) plane with heading ``-rotation_y``,
3D with the vertical extent along camera y (location = bottom centre), 2D as box IoU.

Where a class and difficulty has at most 40 counted objects, the devkit's threshold rule
advances one recall step per true positive and so caps even perfect detections at
``(n - 1) / 40``. ``small_sets="devkit"`` (the default) keeps the devkit's rule everywhere, so
the AP is the devkit's; ``small_sets="recall-positions"`` (a project variant, named as such in
every report that uses it) takes there, for each recall step k / 40, the highest score whose
recall reaches it, which is what the devkit's thresholds stand for on larger sets. Above 40
objects both are the devkit's ``get_thresholds``.

``region="bev-grid"`` (a project variant, not KITTI's) ignores ground truth whose centre lies
outside the model's BEV grid. A class/difficulty without counted ground truth has no AP (None).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from snn_deploy.data.labels import Object3D
from snn_deploy.evaluation.iou import bev_iou, image_iou, iou_3d
from snn_deploy.wording import plural

DIFFICULTIES: tuple[str, ...] = ("easy", "moderate", "hard")
METRICS: tuple[str, ...] = ("bev", "3d", "2d")
CLASSES: tuple[str, ...] = ("Car", "Pedestrian", "Cyclist")
MIN_OVERLAP: dict[str, float] = {"Car": 0.7, "Pedestrian": 0.5, "Cyclist": 0.5}
"""The devkit's overlap thresholds per class (the same for 2D, BEV and 3D)."""
NEIGHBOUR_CLASS: dict[str, str] = {"car": "van", "pedestrian": "person_sitting"}
MIN_HEIGHT = (40.0, 25.0, 25.0)
MAX_OCCLUSION = (0, 1, 2)
MAX_TRUNCATION = (0.15, 0.3, 0.5)
NUM_SAMPLE_POINTS = 41
REGIONS = ("all", "bev-grid")
SMALL_SETS = ("devkit", "recall-positions")
"""The devkit's threshold rule first (the default), then the project's variant."""
MIN_FRAMES = 20
MIN_OBJECTS = NUM_SAMPLE_POINTS - 1
"""Below these, reports warn: AP over fewer frames is noisy, and over at most 40 objects a
class/difficulty's AP moves in steps of 1/n (the devkit's rule caps it at (n - 1) / 40)."""
VARIANTS = {
    ("region", "bev-grid"): "region bev-grid: ground truth outside the model's BEV grid is "
    "ignored (a project variant, not KITTI's rule)",
    ("small_sets", "recall-positions"): "small_sets recall-positions: a class/difficulty with at "
    "most 40 objects is sampled at every recall step k/40 (a project variant of the devkit's "
    "get_thresholds)",
}
"""The options that make the AP differ from the devkit's, as reports name them."""


@dataclass
class FrameTruth:
    """One frame's labels (``Object3D``, DontCare included), its calibration (to turn LiDAR
    detections into KITTI lines) and, where known, which objects lie inside the model's BEV
    grid (for ``region="bev-grid"``)."""

    objects: list
    calib: object = None
    in_grid: np.ndarray | None = field(default=None)


def class_key(cls: str) -> str:
    """JSON key of a class: ``Car`` -> ``car``."""
    return cls.lower()


def camera_boxes(objects: Sequence) -> np.ndarray:
    """(N, 7) boxes ``[x, z, up, l, w, h, -rotation_y]`` of KITTI objects for the rotated IoU:
    the camera (x, z) plane as the ground, ``up = -(y - h/2)`` the centre height (camera y
    points down, the location is the bottom centre)."""
    out = np.zeros((len(objects), 7))
    for i, o in enumerate(objects):
        h, w, l = o.dims_hwl
        x, y, z = o.location_cam
        out[i] = (x, z, -(y - h / 2.0), l, w, h, -o.rotation_y)
    return out


def image_boxes(objects: Sequence) -> np.ndarray:
    return np.array([o.bbox2d for o in objects], dtype=np.float64).reshape(-1, 4)


def _gt_flags(objects: Sequence, cls: str, level: int, outside: np.ndarray | None) -> np.ndarray:
    """Devkit ``clean_data`` for ground truth: 0 counts, 1 ignored, -1 takes no part."""
    name, neighbour = cls.lower(), NEIGHBOUR_CLASS.get(cls.lower())
    flags = np.full(len(objects), -1, dtype=np.int64)
    for i, o in enumerate(objects):
        kind = o.cls.lower()
        if kind == name:
            height = o.bbox2d[3] - o.bbox2d[1]
            ignore = (
                o.occlusion > MAX_OCCLUSION[level]
                or o.truncation > MAX_TRUNCATION[level]
                or height <= MIN_HEIGHT[level]
                or (outside is not None and bool(outside[i]))
            )
            flags[i] = 1 if ignore else 0
        elif kind == neighbour:
            flags[i] = 1
    return flags


def _det_flags(dets: Sequence, cls: str, level: int) -> np.ndarray:
    """Devkit ``clean_data`` for detections: 1 below the height limit (of any class, as in the
    devkit), 0 this class, -1 another class."""
    heights = np.array([math.trunc(abs(d.bbox2d[1] - d.bbox2d[3])) for d in dets], dtype=float)
    own = np.array([d.cls.lower() == cls.lower() for d in dets], dtype=bool)
    return np.where(heights < MIN_HEIGHT[level], 1, np.where(own, 0, -1)).astype(np.int64)


def _statistics(
    overlaps: np.ndarray,
    gt_flags: np.ndarray,
    det_flags: np.ndarray,
    scores: np.ndarray,
    dc_overlaps: np.ndarray | None,
    min_overlap: float,
    threshold: float,
    compute_fp: bool,
) -> tuple[int, int, int, list[float]]:
    """Devkit ``computeStatistics`` for one frame: (tp, fp, fn, true-positive scores).

    ``overlaps`` (num_det, num_gt); ``dc_overlaps`` (num_det, num_dontcare) as intersection
    over detection area, or None where DontCare takes no part.
    """
    num_det = len(scores)
    assigned = np.zeros(num_det, dtype=bool)
    below = scores < threshold if compute_fp else np.zeros(num_det, dtype=bool)
    tp = fp = fn = 0
    tp_scores: list[float] = []
    for i in np.flatnonzero(gt_flags != -1):
        cand = (det_flags != -1) & ~assigned & ~below & (overlaps[:, i] > min_overlap)
        det = -1
        if cand.any():
            if not compute_fp:  # the highest score (first of equals, as the devkit's loop)
                idx = np.flatnonzero(cand)
                det = int(idx[np.argmax(scores[idx])])
            else:  # the largest overlap among valid ones, else the first ignored one
                valid = np.flatnonzero(cand & (det_flags == 0))
                if len(valid):
                    det = int(valid[np.argmax(overlaps[valid, i])])
                else:
                    det = int(np.flatnonzero(cand)[0])
        if det < 0:
            fn += int(gt_flags[i] == 0)
        elif gt_flags[i] == 1 or det_flags[det] == 1:
            assigned[det] = True
        else:
            tp += 1
            tp_scores.append(float(scores[det]))
            assigned[det] = True
    if compute_fp:
        free = ~assigned & (det_flags == 0) & ~below
        fp = int(np.sum(free))
        if dc_overlaps is not None and dc_overlaps.size:
            for k in range(dc_overlaps.shape[1]):  # each DontCare region takes what it covers
                hit = free & (dc_overlaps[:, k] > min_overlap)
                fp -= int(np.sum(hit))
                free &= ~hit
    return tp, fp, fn, tp_scores


def devkit_thresholds(tp_scores: Sequence[float], num_gt: int) -> list[float]:
    """The devkit's ``getThresholds``: scores nearest to each recall step of 1/40."""
    scores = sorted(tp_scores, reverse=True)
    thresholds: list[float] = []
    current = 0.0
    for i, score in enumerate(scores):
        left = (i + 1) / num_gt
        right = (i + 2) / num_gt if i < len(scores) - 1 else left
        if (right - current) < (current - left) and i < len(scores) - 1:
            continue
        thresholds.append(score)
        current += 1.0 / (NUM_SAMPLE_POINTS - 1.0)
    return thresholds


def recall_position_thresholds(tp_scores: Sequence[float], num_gt: int) -> list[float]:
    """Per recall step ``r_k = k / 40``: the score of the ``ceil(r_k * num_gt)``-th best true
    positive (the best one for k = 0), as far as the recall reaches."""
    scores = sorted(tp_scores, reverse=True)
    thresholds = []
    for k in range(NUM_SAMPLE_POINTS):
        needed = max(1, -(-k * num_gt // (NUM_SAMPLE_POINTS - 1)))  # ceil(k * n / 40)
        if needed > len(scores):
            break
        thresholds.append(scores[needed - 1])
    return thresholds


def score_thresholds(tp_scores: Sequence[float], num_gt: int, small_sets: str) -> list[float]:
    """The thresholds the AP is sampled at (see the module docstring for ``small_sets``)."""
    if small_sets == "recall-positions" and num_gt <= NUM_SAMPLE_POINTS - 1:
        return recall_position_thresholds(tp_scores, num_gt)
    return devkit_thresholds(tp_scores, num_gt)


def precision_curve(frames: list[tuple], min_overlap: float, small_sets: str) -> np.ndarray | None:
    """The devkit's 41 interpolated precisions over ``frames`` of (overlaps, gt flags, det flags,
    scores, DontCare overlaps); None without counted ground truth."""
    num_gt = int(sum(int(np.sum(f[1] == 0)) for f in frames))
    if num_gt == 0:
        return None
    tp_scores: list[float] = []
    for ov, gf, df, sc, dc in frames:
        tp_scores += _statistics(ov, gf, df, sc, dc, min_overlap, 0.0, compute_fp=False)[3]
    thresholds = score_thresholds(tp_scores, num_gt, small_sets)
    precision = np.zeros(NUM_SAMPLE_POINTS)
    at_threshold: dict[float, float] = {}  # recall steps that share a threshold share a count
    for t, thr in enumerate(thresholds[:NUM_SAMPLE_POINTS]):
        if thr not in at_threshold:
            tp = fp = 0
            for ov, gf, df, sc, dc in frames:
                s = _statistics(ov, gf, df, sc, dc, min_overlap, thr, compute_fp=True)
                tp += s[0]
                fp += s[1]
            at_threshold[thr] = tp / (tp + fp) if tp + fp else 0.0
        precision[t] = at_threshold[thr]
    for t in range(len(thresholds)):
        precision[t] = precision[t:].max()
    return precision


def ap_r40(precision: np.ndarray | None) -> float | None:
    return None if precision is None else float(precision[1:].sum() / 40.0 * 100.0)


def ap_r11(precision: np.ndarray | None) -> float | None:
    return None if precision is None else float(precision[0::4].sum() / 11.0 * 100.0)


def _overlaps(metric: str, dets: Sequence, gts: Sequence) -> np.ndarray:
    if metric == "2d":
        return image_iou(image_boxes(dets), image_boxes(gts))
    a, b = camera_boxes(dets), camera_boxes(gts)
    return bev_iou(a, b) if metric == "bev" else iou_3d(a, b)


def describe_scored(frames: int, ground_truth: dict) -> str:
    """``N frames; objects counted (easy/moderate/hard): car a/b/c, ...``"""
    per_class = ", ".join(
        f"{c} {'/'.join(str(n[d]) for d in DIFFICULTIES)}" for c, n in ground_truth.items()
    )
    return f"{plural(frames, 'frame')}; objects counted (easy/moderate/hard): {per_class}"


@dataclass
class Evaluation:
    """Precision curves ``curves[class_key][metric][difficulty]`` and counted ground truth."""

    curves: dict
    num_gt: dict
    region: str
    small_sets: str
    frames: int = 0

    @property
    def variants(self) -> list[str]:
        """The project variants this evaluation used (empty: the devkit's AP)."""
        used = (("region", self.region), ("small_sets", self.small_sets))
        return [VARIANTS[k] for k in used if k in VARIANTS]

    def scope(self) -> str:
        """What was scored: frames and counted objects (easy / moderate / hard) per class."""
        return describe_scored(self.frames, self.num_gt)

    def scored(self, split: str) -> dict:
        """The split, frames and counted objects scored, and the warnings, for a report."""
        return {
            "split": split,
            "frames": self.frames,
            "ground_truth": self.num_gt,
            "warnings": self.warnings(),
        }

    def warnings(self) -> list[str]:
        """Why these figures are rough: too few frames, or classes with too few objects."""
        out = []
        if self.frames < MIN_FRAMES:
            out.append(
                f"only {plural(self.frames, 'frame')} scored (fewer than {MIN_FRAMES}): the AP "
                "is noisy"
            )
        # a difficulty with no counted object has no AP (None), so nothing to warn about
        few = [c for c, n in self.num_gt.items() if any(0 < k < MIN_OBJECTS for k in n.values())]
        if few:
            out.append(
                f"fewer than {MIN_OBJECTS} counted objects at some difficulty for "
                f"{', '.join(few)}: there the AP moves in steps of 1/n"
                + (" and the devkit's rule caps it at (n - 1)/40" if self.small_sets == "devkit"
                   else "")
            )  # fmt: skip
        return out

    def table(self, sampling: str = "R40") -> dict[str, dict[str, dict[str, float | None]]]:
        """``{class_key: {metric: {difficulty: AP % or None}}}`` at R40 or R11."""
        fn = {"R40": ap_r40, "R11": ap_r11}[sampling]
        return {
            c: {m: {d: fn(p) for d, p in per_d.items()} for m, per_d in per_m.items()}
            for c, per_m in self.curves.items()
        }

    def as_dict(self) -> dict:
        """The JSON report: R40 table as ``ap``, R11 as ``ap_r11``, and how it was scored."""
        variants = self.variants
        rules = "devkit rules" if not variants else "devkit rules with project variants"
        return {
            "metric": f"KITTI AP_R40 (%), {rules}: rectified camera frame, difficulty "
            "filters on ground truth and detections, get_thresholds",
            "variants": variants,
            "region": self.region,
            "small_sets": self.small_sets,
            "ap": self.table("R40"),
            "ap_r11": self.table("R11"),
            "ground_truth": self.num_gt,
            "frames_scored": self.frames,
            "warnings": self.warnings(),
        }


def evaluate_objects(
    truth: Sequence[FrameTruth | Sequence],
    dets: Sequence[Sequence],
    classes: Sequence[str] = CLASSES,
    metrics: Sequence[str] = METRICS,
    region: str = "all",
    small_sets: str = SMALL_SETS[0],
    min_overlap: dict[str, float] | None = None,
) -> Evaluation:
    """Score KITTI result objects ``dets[i]`` against the labels ``truth[i]`` of frame i."""
    if len(truth) != len(dets):
        raise ValueError(f"{len(truth)} ground-truth frames but {len(dets)} detection frames")
    if region not in REGIONS:
        raise ValueError(f"region must be one of {REGIONS}, got {region!r}")
    if small_sets not in SMALL_SETS:
        raise ValueError(f"small_sets must be one of {SMALL_SETS}, got {small_sets!r}")
    frames = [t if isinstance(t, FrameTruth) else FrameTruth(list(t)) for t in truth]
    if region == "bev-grid" and any(f.in_grid is None for f in frames):
        raise ValueError("region 'bev-grid' needs the ground truth's in_grid flags")
    thresholds = {**MIN_OVERLAP, **(min_overlap or {})}
    dets = [list(ds) for ds in dets]  # the devkit's order: as in the result file
    overlaps = {
        m: [_overlaps(m, ds, f.objects) for f, ds in zip(frames, dets, strict=True)]
        for m in metrics
    }
    dontcare = [
        image_iou(image_boxes(ds), image_boxes([o for o in f.objects if o.cls == "DontCare"]),
                  criterion="a")
        for f, ds in zip(frames, dets, strict=True)
    ]  # fmt: skip
    scores = [np.array([d.score for d in ds], dtype=np.float64) for ds in dets]
    outside = [None if region == "all" else ~np.asarray(f.in_grid, dtype=bool) for f in frames]
    curves: dict = {}
    num_gt: dict = {}
    for cls in classes:
        key = class_key(cls)
        curves[key] = {m: {} for m in metrics}
        num_gt[key] = {}
        for level, name in enumerate(DIFFICULTIES):
            gt_flags = [
                _gt_flags(f.objects, cls, level, o) for f, o in zip(frames, outside, strict=True)
            ]
            det_flags = [_det_flags(ds, cls, level) for ds in dets]
            num_gt[key][name] = int(sum(int(np.sum(g == 0)) for g in gt_flags))
            for metric in metrics:
                # DontCare regions have no 3D extent: they act on the image-box metric only
                dc = dontcare if metric == "2d" else [None] * len(dets)
                data = list(zip(overlaps[metric], gt_flags, det_flags, scores, dc, strict=True))
                curves[key][metric][name] = precision_curve(
                    data, thresholds.get(cls, 0.5), small_sets
                )
    return Evaluation(curves, num_gt, region, small_sets, len(frames))


def evaluate(
    truth: Sequence[FrameTruth | Sequence],
    dets: Sequence[Sequence],
    classes: Sequence[str] = CLASSES,
    **options,
) -> dict[str, dict[str, dict[str, float | None]]]:
    """The R40 table ``{class_key: {metric: {difficulty: AP %}}}`` of ``evaluate_objects``."""
    return evaluate_objects(truth, dets, classes, **options).table("R40")


def ground_truth_from_frame(frame, bev_range: tuple[tuple[float, float], ...] | None = None):
    """A data ``Frame``'s labels as ``FrameTruth``; ``bev_range`` ``((x0, x1), (y0, y1))``
    records which objects' LiDAR centres lie inside the model's grid (used only by the
    ``bev-grid`` region)."""
    in_grid = None
    if bev_range is not None:
        (x0, x1), (y0, y1) = bev_range
        in_grid = np.zeros(len(frame.objects), dtype=bool)
        for i, obj in enumerate(frame.objects):
            if obj.cls != "DontCare":
                x, y = obj.to_lidar_box(frame.calib)[:2]
                in_grid[i] = x0 <= x < x1 and y0 <= y < y1
    return FrameTruth(list(frame.objects), frame.calib, in_grid)


def detections_to_objects(detections: Sequence, calib) -> list:
    """LiDAR-frame ``Detection``s as the KITTI result objects ``snn-deploy run`` writes."""
    return [
        Object3D.from_lidar_box(d.box, calib, score=d.score, cls_name=d.cls) for d in detections
    ]
