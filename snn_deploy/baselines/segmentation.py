"""Segmentation of the non-ground points into object candidates.

Both methods work on the centroids of a ``voxel_size`` grid (a person 2 m from the sensor carries
thousands of points within ``eps`` of each other; the voxels bound that neighbourhood size, and
the time and memory, without changing which objects touch):

- ``euclidean`` (default): Euclidean clustering, the connected components of the graph that links
  voxels closer than ``eps`` (scipy ``cKDTree.query_pairs`` + ``csgraph.connected_components``).
- ``dbscan``: scikit-learn's DBSCAN on the same centroids, each weighted by its number of points
  (``sample_weight``, so ``min_samples`` still counts points); sparse points that are not within
  ``eps`` of a core become noise. Same segments on the simulated crowd, about twice the time
  (docs/baseline.md).

Clusters with fewer than ``min_points`` points (and DBSCAN's noise) get label -1: they are too
small to describe and are never classified (a person seen only by such points counts as missed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snn_deploy.baselines.voxels import voxelize

METHODS = ("euclidean", "dbscan")


@dataclass(frozen=True)
class SegmentationConfig:
    """Linking distance ``eps`` (m), DBSCAN's ``min_samples``, the smallest kept segment."""

    method: str = "euclidean"
    eps: float = 0.25
    min_samples: int = 5
    min_points: int = 10
    voxel_size: float = 0.05

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"SegmentationConfig.method must be one of {METHODS}")
        if self.eps <= 0 or self.voxel_size <= 0:
            raise ValueError("SegmentationConfig.eps and voxel_size must be positive")
        if self.min_samples < 1 or self.min_points < 1:
            raise ValueError("SegmentationConfig.min_samples and min_points must be >= 1")


def _euclidean_clusters(centres: np.ndarray, eps: float) -> np.ndarray:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(centres).query_pairs(eps, output_type="ndarray")
    m = len(centres)
    graph = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    return connected_components(graph, directed=False)[1]


def segment(xyz: np.ndarray, config: SegmentationConfig = SegmentationConfig()) -> np.ndarray:
    """Segment label per point, 0..K-1 numbered by first appearance, -1 for noise/small clusters."""
    n = len(xyz)
    if n < config.min_samples or n == 0:
        return np.full(n, -1, dtype=np.int64)
    xyz = np.asarray(xyz, dtype=np.float64)[:, :3]
    grid = voxelize(xyz, config.voxel_size)
    centres = grid.mean(xyz)
    if config.method == "euclidean":
        raw = _euclidean_clusters(centres, config.eps)
    else:
        from sklearn.cluster import DBSCAN

        dbscan = DBSCAN(eps=config.eps, min_samples=config.min_samples, algorithm="kd_tree")
        raw = dbscan.fit_predict(centres, sample_weight=grid.counts)
    raw = raw[grid.inverse]
    labels = np.full(n, -1, dtype=np.int64)
    kept = raw >= 0
    if not kept.any():
        return labels
    ids, first, counts = np.unique(raw[kept], return_index=True, return_counts=True)
    big = counts >= config.min_points
    # Renumber the big clusters in order of their first point, so labels depend on neither the
    # clustering's internal numbering nor the voxel order.
    order = np.argsort(first[big])
    remap = np.full(ids.max() + 1, -1, dtype=np.int64)
    remap[ids[big][order]] = np.arange(int(big.sum()))
    labels[kept] = remap[raw[kept]]
    return labels
