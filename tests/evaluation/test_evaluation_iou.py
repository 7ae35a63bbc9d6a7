"""Rotated BEV and 3D IoU against hand-computed overlaps."""

import math

import numpy as np
import pytest

from snn_deploy.evaluation.iou import bev_iou, iou_3d, paired_iou_3d


def box(x=0.0, y=0.0, z=0.0, l=4.0, w=2.0, h=2.0, yaw=0.0):
    return np.array([x, y, z, l, w, h, yaw])


def test_identical_and_disjoint():
    a = box()
    assert bev_iou([a], [a])[0, 0] == pytest.approx(1.0)
    assert iou_3d([a], [a])[0, 0] == pytest.approx(1.0)
    assert bev_iou([a], [box(x=10)])[0, 0] == 0.0


def test_shifted_half_length():
    # 4x2 boxes shifted by 2 m along x: intersection 2x2 = 4, union 8 + 8 - 4 = 12
    assert bev_iou([box()], [box(x=2)])[0, 0] == pytest.approx(4 / 12)


def test_rotated_90_degrees_cross():
    # a 4x2 box and the same box turned 90 deg: the overlap is the central 2x2 square
    assert bev_iou([box()], [box(yaw=math.pi / 2)])[0, 0] == pytest.approx(4 / 12)


def test_yaw_pi_is_the_same_footprint():
    assert bev_iou([box(yaw=0.3)], [box(yaw=0.3 + math.pi)])[0, 0] == pytest.approx(1.0)


def test_square_rotated_45_degrees():
    # unit squares, one rotated 45 deg about the shared centre: overlap = regular octagon
    # of area 2 (sqrt 2 - 1) * ... = 0.8284..; union = 2 - 0.8284
    a, b = box(l=1, w=1), box(l=1, w=1, yaw=math.pi / 4)
    octagon = 2 * (math.sqrt(2) - 1)
    assert bev_iou([a], [b])[0, 0] == pytest.approx(octagon / (2 - octagon))


def test_3d_height_overlap():
    # same footprint, half the height overlapping: inter = 8 * 1, union = 16 + 16 - 8
    assert iou_3d([box()], [box(z=1.0)])[0, 0] == pytest.approx(8 / 24)
    assert bev_iou([box()], [box(z=1.0)])[0, 0] == pytest.approx(1.0)
    assert iou_3d([box()], [box(z=3.0)])[0, 0] == 0.0


def test_matrix_shapes_and_pairs():
    a = np.stack([box(), box(x=2), box(x=50)])
    b = np.stack([box(), box(z=1.0)])
    m = iou_3d(a, b)
    assert m.shape == (3, 2)
    np.testing.assert_allclose(paired_iou_3d(a[:2], b), [m[0, 0], m[1, 1]])
    assert bev_iou(np.zeros((0, 7)), b).shape == (0, 2)
    with pytest.raises(ValueError):
        bev_iou(np.zeros((2, 6)), b)
