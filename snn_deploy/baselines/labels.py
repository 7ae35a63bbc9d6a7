"""Ground truth for segments: which points lie in which 3-D box, and each segment's class.

A box is ``[x, y, z, l, w, h, yaw]`` in the LiDAR frame, z at the box centre, ``l`` along the
heading ``yaw`` (KITTI's ``to_lidar_box`` convention). A point p is inside when, in the box frame,
``|dx| <= l/2``, ``|dy| <= w/2`` and ``|dz| <= h/2`` (each grown by ``margin``).

A segment is a person when more than ``majority`` of its points lie in one person box; that box is
the segment's ground-truth instance.
"""

from __future__ import annotations

import numpy as np


def points_in_boxes(xyz: np.ndarray, boxes: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """(N, M) bool: point n inside box m."""
    xyz = np.asarray(xyz, dtype=np.float64)[:, :3]
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    if len(boxes) == 0 or len(xyz) == 0:
        return np.zeros((len(xyz), len(boxes)), dtype=bool)
    d = xyz[:, None, :] - boxes[None, :, :3]
    c, s = np.cos(boxes[:, 6]), np.sin(boxes[:, 6])
    local_x = d[..., 0] * c + d[..., 1] * s
    local_y = -d[..., 0] * s + d[..., 1] * c
    half = boxes[:, 3:6] / 2 + margin
    return (
        (np.abs(local_x) <= half[:, 0])
        & (np.abs(local_y) <= half[:, 1])
        & (np.abs(d[..., 2]) <= half[:, 2])
    )


def instance_of_points(xyz: np.ndarray, boxes: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Index of the (first) box containing each point, -1 for none."""
    inside = points_in_boxes(xyz, boxes, margin)
    if inside.shape[1] == 0:
        return np.full(len(inside), -1, dtype=np.int64)
    first = inside.argmax(axis=1)
    return np.where(inside.any(axis=1), first, -1)


def segment_instances(
    point_instance: np.ndarray, segments: np.ndarray, num_segments: int, majority: float = 0.5
) -> np.ndarray:
    """Ground-truth person instance of each segment (-1: not a person).

    ``point_instance`` is the person box of each point (-1 none), ``segments`` its segment label.
    """
    out = np.full(num_segments, -1, dtype=np.int64)
    for k in range(num_segments):
        inst = point_instance[segments == k]
        if inst.size == 0:
            continue
        vals, counts = np.unique(inst, return_counts=True)
        best = counts.argmax()
        if vals[best] >= 0 and counts[best] > majority * inst.size:
            out[k] = vals[best]
    return out
