"""Detection metrics of the people detector, counted per person (the paper's "support").

A frame has ``support`` ground-truth people (boxes with at least ``min_person_points`` LiDAR
points). A segment predicted "person" is a true positive when its ground-truth instance (the person
box holding most of its points) is one of them and no earlier predicted segment already took that
person; any other predicted segment is a false positive, except one whose majority box is a person
too sparse to count, which is ignored. People left without a segment are false negatives:

    TP = |{instances hit}|,  FP = |pred| - TP - ignored,  FN = support - TP
    precision = TP / (TP + FP),  recall = TP / support,  F1 = 2 P R / (P + R)

so over-segmentation (two person segments on one person) costs precision and a person lost in
ground removal or merged into a table costs recall. ``segment_counts`` gives the classifier-only
view: the same formulas over segments, label = "most points in a person box".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Counts:
    """True positives, false positives, false negatives (and support = TP + FN)."""

    tp: int = 0
    fp: int = 0
    fn: int = 0

    def __add__(self, other: Counts) -> Counts:
        return Counts(self.tp + other.tp, self.fp + other.fp, self.fn + other.fn)

    @property
    def support(self) -> int:
        return self.tp + self.fn

    def scores(self) -> dict[str, float]:
        """precision, recall, f1 (0 where undefined) and support."""
        p = self.tp / (self.tp + self.fp) if self.tp + self.fp else 0.0
        r = self.tp / self.support if self.support else 0.0
        f1 = 2 * p * r / (p + r) if p + r else 0.0
        return {"precision": p, "recall": r, "f1": f1, "support": self.support}


def instance_counts(pred: np.ndarray, segment_instance: np.ndarray, counted: np.ndarray) -> Counts:
    """Per-person counts of one frame.

    ``pred`` (K,) bool: segment predicted person; ``segment_instance`` (K,) the ground-truth person
    box of each segment (-1 none); ``counted`` (M,) bool: person box m is in the support.
    """
    pred = np.asarray(pred, dtype=bool)
    inst = np.asarray(segment_instance)[pred]
    hit = np.zeros(len(counted), dtype=bool)
    fp = 0
    for m in inst:
        if m < 0:
            fp += 1
        elif not counted[m]:
            continue
        elif hit[m]:
            fp += 1
        else:
            hit[m] = True
    tp = int(hit.sum())
    return Counts(tp=tp, fp=fp, fn=int(np.asarray(counted).sum()) - tp)


def segment_counts(pred: np.ndarray, is_person: np.ndarray) -> Counts:
    """Per-segment counts (the classifier alone)."""
    pred, truth = np.asarray(pred, dtype=bool), np.asarray(is_person, dtype=bool)
    return Counts(
        tp=int((pred & truth).sum()), fp=int((pred & ~truth).sum()), fn=int((~pred & truth).sum())
    )
