"""Voxel grids over point sets: which voxel each point falls in, and per-voxel means.

Close to the sensor a surface is sampled every few millimetres, far away every few centimetres;
computing neighbourhood descriptors on voxel centroids instead of raw points bounds the work per
square metre and makes the descriptors less dependent on range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class VoxelGrid:
    """Occupied voxels of a cloud: ``inverse`` (N,) maps points to voxels 0..M-1 (ordered by
    voxel key), ``counts`` (M,) points per voxel, ``size`` the edge length (m)."""

    inverse: np.ndarray
    counts: np.ndarray
    size: float

    @property
    def num_voxels(self) -> int:
        return len(self.counts)

    def mean(self, values: np.ndarray) -> np.ndarray:
        """Per-voxel mean of per-point ``values`` ((N,) or (N, D))."""
        values = np.asarray(values, dtype=np.float64)
        if values.ndim == 1:
            return np.bincount(self.inverse, values, self.num_voxels) / self.counts
        return np.stack([self.mean(values[:, j]) for j in range(values.shape[1])], axis=1)


def voxelize(xyz: np.ndarray, size: float) -> VoxelGrid:
    """Voxel grid of edge ``size`` over (N, 3) points."""
    if size <= 0:
        raise ValueError(f"voxel size must be positive, got {size}")
    cell = np.floor(np.asarray(xyz, dtype=np.float64)[:, :3] / size).astype(np.int64)
    if len(cell) == 0:
        return VoxelGrid(np.zeros(0, np.int64), np.zeros(0, np.int64), size)
    cell -= cell.min(axis=0)
    dims = cell.max(axis=0) + 1
    key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    return VoxelGrid(inverse.astype(np.int64), counts.astype(np.int64), size)
