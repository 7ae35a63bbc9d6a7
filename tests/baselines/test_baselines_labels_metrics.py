import numpy as np

from snn_deploy.baselines.labels import instance_of_points, points_in_boxes, segment_instances
from snn_deploy.baselines.metrics import Counts, instance_counts, segment_counts


def test_points_in_rotated_box():
    box = np.array([[2.0, 1.0, 0.0, 2.0, 0.4, 1.0, np.pi / 4]])  # long axis along x = y
    along = np.array([[2.0 + 0.6, 1.0 + 0.6, 0.0]])  # 0.85 m along the heading: inside
    across = np.array([[2.0 + 0.3, 1.0 - 0.3, 0.0]])  # 0.42 m across (half-width 0.2): outside
    above = np.array([[2.0, 1.0, 0.6]])
    inside = points_in_boxes(np.vstack([along, across, above]), box)[:, 0]
    assert inside.tolist() == [True, False, False]
    assert points_in_boxes(across, box, margin=0.25)[0, 0]
    assert points_in_boxes(np.zeros((3, 3)), np.zeros((0, 7))).shape == (3, 0)


def test_segment_instance_needs_a_majority_in_one_box():
    point_instance = np.array([0, 0, 0, -1, 1, 1, -1, -1, 2, 2])
    segments = np.array([0, 0, 0, 0, 1, 1, 1, 1, 2, 2])
    # segment 0: 3/4 in box 0; segment 1: 2/4 in box 1 (not more than half); segment 2: all in 2
    assert segment_instances(point_instance, segments, 4).tolist() == [0, -1, 2, -1]
    assert instance_of_points(np.zeros((2, 3)), np.zeros((0, 7))).tolist() == [-1, -1]


def test_instance_counts_duplicates_background_and_uncounted_people():
    instance = np.array([0, 0, 1, -1, 2, -1])
    counted = np.array([True, True, False, True])  # person 2 too sparse; person 3 never segmented
    pred = np.array([True, True, True, True, True, False])
    c = instance_counts(pred, instance, counted)
    # hits: 0 (its second segment is a false positive), 1; background segment 3 is a false
    # positive; segment 4 hits uncounted person 2 and is ignored; person 3 is missed.
    assert (c.tp, c.fp, c.fn) == (2, 2, 1)
    s = c.scores()
    assert s["precision"] == 0.5 and s["recall"] == 2 / 3 and s["support"] == 3
    assert abs(s["f1"] - 2 * 0.5 * (2 / 3) / (0.5 + 2 / 3)) < 1e-12


def test_segment_counts_and_empty_scores():
    c = segment_counts(np.array([1, 1, 0, 0], bool), np.array([1, 0, 1, 0], bool))
    assert (c.tp, c.fp, c.fn) == (1, 1, 1)
    assert (Counts() + c).scores()["f1"] == 0.5
    assert Counts().scores() == {"precision": 0.0, "recall": 0.0, "f1": 0.0, "support": 0}
