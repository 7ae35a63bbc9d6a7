"""Box overlaps: rotated BEV and 3D (shapely's vectorised polygon geometry) and 2D image boxes.

Rotated boxes are ``[x, y, z, l, w, h, yaw]`` with ``z`` up and at the centre, ``l`` along the
heading ``yaw`` about z: the LiDAR frame, or the camera frame laid out by
``kitti_ap.camera_boxes`` (x, z as the ground plane). The BEV footprint is the rotated
``l x w`` rectangle; the 3D IoU is

    inter_3d = area(footprint_a & footprint_b) * max(0, min(top_a, top_b) - max(bottom_a, bottom_b))
    IoU_3d   = inter_3d / (l_a w_a h_a + l_b w_b h_b - inter_3d)

which is exact for boxes that rotate only about z (all KITTI boxes).
"""

from __future__ import annotations

import numpy as np
import shapely


def _as_boxes(boxes: np.ndarray) -> np.ndarray:
    b = np.asarray(boxes, dtype=np.float64)
    if b.size == 0:
        return b.reshape(0, 7)
    if b.ndim != 2 or b.shape[1] != 7:
        raise ValueError(f"boxes must be (N, 7) [x,y,z,l,w,h,yaw], got shape {b.shape}")
    return b


def bev_corners(boxes: np.ndarray) -> np.ndarray:
    """(N, 4, 2) footprint corners, counter-clockwise from (+l/2, +w/2)."""
    b = _as_boxes(boxes)
    hl, hw = b[:, 3:4] / 2, b[:, 4:5] / 2
    local_x = np.concatenate([hl, -hl, -hl, hl], axis=1)
    local_y = np.concatenate([hw, hw, -hw, -hw], axis=1)
    c, s = np.cos(b[:, 6:7]), np.sin(b[:, 6:7])
    x = b[:, 0:1] + c * local_x - s * local_y
    y = b[:, 1:2] + s * local_x + c * local_y
    return np.stack([x, y], axis=-1)


def bev_polygons(boxes: np.ndarray) -> np.ndarray:
    """Shapely polygons (object array, (N,)) of the BEV footprints."""
    corners = bev_corners(boxes)
    if len(corners) == 0:
        return np.empty(0, dtype=object)
    return shapely.polygons(corners)


def bev_intersection(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(Na, Nb) footprint intersection areas."""
    pa, pb = bev_polygons(a), bev_polygons(b)
    if len(pa) == 0 or len(pb) == 0:
        return np.zeros((len(pa), len(pb)))
    return shapely.area(shapely.intersection(pa[:, None], pb[None, :]))


def bev_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(Na, Nb) rotated BEV IoU."""
    a, b = _as_boxes(a), _as_boxes(b)
    inter = bev_intersection(a, b)
    area_a = a[:, 3] * a[:, 4]
    area_b = b[:, 3] * b[:, 4]
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def iou_3d(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(Na, Nb) rotated 3D IoU (boxes rotated about z only)."""
    a, b = _as_boxes(a), _as_boxes(b)
    inter = bev_intersection(a, b)
    top = np.minimum((a[:, 2] + a[:, 5] / 2)[:, None], (b[:, 2] + b[:, 5] / 2)[None, :])
    bottom = np.maximum((a[:, 2] - a[:, 5] / 2)[:, None], (b[:, 2] - b[:, 5] / 2)[None, :])
    inter3 = inter * np.clip(top - bottom, 0.0, None)
    vol_a = a[:, 3] * a[:, 4] * a[:, 5]
    vol_b = b[:, 3] * b[:, 4] * b[:, 5]
    union = vol_a[:, None] + vol_b[None, :] - inter3
    return np.where(union > 0, inter3 / np.maximum(union, 1e-12), 0.0)


def paired_iou_3d(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) 3D IoU of ``a[i]`` with ``b[i]`` (the IoU-branch target in training)."""
    a, b = _as_boxes(a), _as_boxes(b)
    if len(a) != len(b):
        raise ValueError(f"paired IoU needs equal counts, got {len(a)} and {len(b)}")
    if len(a) == 0:
        return np.zeros(0)
    inter = shapely.area(shapely.intersection(bev_polygons(a), bev_polygons(b)))
    top = np.minimum(a[:, 2] + a[:, 5] / 2, b[:, 2] + b[:, 5] / 2)
    bottom = np.maximum(a[:, 2] - a[:, 5] / 2, b[:, 2] - b[:, 5] / 2)
    inter3 = inter * np.clip(top - bottom, 0.0, None)
    union = a[:, 3] * a[:, 4] * a[:, 5] + b[:, 3] * b[:, 4] * b[:, 5] - inter3
    return np.where(union > 0, inter3 / np.maximum(union, 1e-12), 0.0)


def image_iou(a: np.ndarray, b: np.ndarray, criterion: str = "union") -> np.ndarray:
    """(Na, Nb) overlap of 2D boxes ``[x1, y1, x2, y2]``: intersection over union, or over the
    area of ``a`` (``criterion="a"``, the devkit's DontCare test)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    w = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    h = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    inter = np.where((w > 0) & (h > 0), w * h, 0.0)
    area_a = ((a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]))[:, None]
    area_b = ((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]))[None, :]
    denom = area_a if criterion == "a" else area_a + area_b - inter
    return np.where(inter > 0, inter / np.where(denom > 0, denom, 1.0), 0.0)
