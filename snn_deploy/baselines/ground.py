"""Ground removal by region growing (paper 001, "Framework Architecture", step 2).

Height. The sensor is mounted about 1.7 m above the floor and the ground is not always flat (ramps,
road camber), so "height" is measured above a *local ground reference*, not from the sensor's z:

    z_ref(cell) = min( q-quantile of z in the cell,  min_c' z_q(c') + max_slope * |cell - c'| )
    h_i         = z_i - z_ref(cell of point i)

on a ``cell_size`` grid in x, y. The quantile stands for the lowest points of each cell; the
slope-limited lower envelope keeps a cell that holds only a table top, a stage or a car roof from
becoming "ground". It is relaxed over the 8-neighbourhood (a chamfer approximation of the
distance) out to ``envelope_reach``, empty cells relaying values. On a flat floor this is the
floor's z everywhere, so ``h`` is simply the height above the floor (about z + 1.7 m for the
simulated sensor); the paper's "z < 0.2 m" reads as ``h < 0.2 m``.

Region growing. Seeds are the points with ``h < seed_height``. A point joins the ground when it is
within ``radius`` (3-D) of a ground point and its z differs from that point's by at most
``elevation_tolerance``. Grown points must stay below ``max_ground_height`` above the reference:
with dense vertical sampling (ring spacing below the tolerance, i.e. a target within ~3 m) a chain
of 2 cm steps would otherwise climb a leg or a wall. The growing is computed without a Python
frontier loop: the set reachable from the seeds through accepted neighbour pairs is the union of
the connected components (scipy.sparse.csgraph) of the accepted-pair graph that contain a seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_NEIGHBOURS_8 = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


@dataclass(frozen=True)
class GroundConfig:
    """Parameters of the ground removal; the first three are the paper's (metres)."""

    seed_height: float = 0.2
    radius: float = 0.1
    elevation_tolerance: float = 0.02
    max_ground_height: float = 0.4
    cell_size: float = 1.0
    cell_quantile: float = 0.02
    max_slope: float = 0.3
    envelope_reach: float = 10.0

    def __post_init__(self) -> None:
        for name in ("seed_height", "radius", "cell_size", "envelope_reach"):
            if getattr(self, name) <= 0:
                raise ValueError(f"GroundConfig.{name} must be positive, got {getattr(self, name)}")
        if self.elevation_tolerance < 0 or self.max_slope < 0:
            raise ValueError("GroundConfig.elevation_tolerance and max_slope must be >= 0")
        if self.max_ground_height < self.seed_height:
            raise ValueError("GroundConfig.max_ground_height must be >= seed_height")
        if not 0.0 <= self.cell_quantile <= 1.0:
            raise ValueError(
                f"GroundConfig.cell_quantile must be in [0, 1], got {self.cell_quantile}"
            )


def local_ground_height(xyz: np.ndarray, config: GroundConfig = GroundConfig()) -> np.ndarray:
    """Height of every point above the slope-limited local ground reference (see module doc)."""
    n = len(xyz)
    if n == 0:
        return np.zeros(0, dtype=np.float64)
    cell = np.floor(xyz[:, :2] / config.cell_size).astype(np.int64)
    cell -= cell.min(axis=0)
    nx, ny = (cell.max(axis=0) + 1).tolist()
    flat = cell[:, 0] * ny + cell[:, 1]
    z = xyz[:, 2].astype(np.float64)

    # q-quantile of z per occupied cell: sort by (cell, z), pick the rank floor(q * (count - 1)).
    order = np.lexsort((z, flat))
    flat_sorted = flat[order]
    starts = np.flatnonzero(np.r_[True, flat_sorted[1:] != flat_sorted[:-1]])
    counts = np.diff(np.r_[starts, n])
    ranks = starts + np.floor(config.cell_quantile * (counts - 1)).astype(np.int64)
    grid = np.full(nx * ny, np.inf)
    grid[flat_sorted[starts]] = z[order][ranks]
    grid = grid.reshape(nx, ny)

    # Slope-limited lower envelope: relax against the 8 neighbours (a chamfer approximation of the
    # Euclidean cone) until nothing changes; empty cells relay values, up to ``envelope_reach``.
    for _ in range(int(np.ceil(config.envelope_reach / config.cell_size))):
        padded = np.pad(grid, 1, constant_values=np.inf)
        best = grid.copy()
        for dx, dy in _NEIGHBOURS_8:
            step = config.max_slope * config.cell_size * float(np.hypot(dx, dy))
            shifted = padded[1 + dx : 1 + dx + nx, 1 + dy : 1 + dy + ny] + step
            np.minimum(best, shifted, out=best)
        if np.array_equal(best, grid):
            break
        grid = best
    return z - grid.reshape(-1)[flat]


def grow_ground(
    xyz: np.ndarray, height: np.ndarray, config: GroundConfig = GroundConfig()
) -> np.ndarray:
    """Boolean mask of ground points: seeds ``height < seed_height`` grown by the tolerance rule."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    ground = height < config.seed_height
    low = np.flatnonzero(height < config.max_ground_height)
    is_seed = ground[low]
    cand = np.flatnonzero(~is_seed)  # positions in ``low`` of points that may still be grown
    if cand.size == 0 or not is_seed.any():
        return ground
    low_xyz = xyz[low]
    pairs = cKDTree(low_xyz[cand]).sparse_distance_matrix(
        cKDTree(low_xyz), config.radius, output_type="ndarray"
    )
    src = cand[pairs["i"]]
    dst = pairs["j"].astype(np.int64)
    ok = np.abs(low_xyz[src, 2] - low_xyz[dst, 2]) <= config.elevation_tolerance
    m = len(low)
    graph = coo_matrix(
        (np.ones(int(ok.sum()), dtype=np.int8), (src[ok], dst[ok])), shape=(m, m)
    ).tocsr()
    _, comp = connected_components(graph, directed=False)
    comp_has_seed = np.zeros(comp.max() + 1, dtype=bool)
    comp_has_seed[comp[is_seed]] = True
    ground[low[comp_has_seed[comp]]] = True
    return ground


def remove_ground(
    xyz: np.ndarray, config: GroundConfig = GroundConfig()
) -> tuple[np.ndarray, np.ndarray]:
    """(ground mask, height above the local reference) of an (N, 3+) cloud."""
    xyz = np.asarray(xyz)[:, :3]
    height = local_ground_height(xyz, config)
    return grow_ground(xyz, height, config), height
