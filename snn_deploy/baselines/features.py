"""The 75-d feature vector of a segment: 15 descriptors of paper 001 ("Framework Architecture").

Voxels. The paper speaks of voxel-based descriptors; here every segment is first reduced to the
centroids of a ``voxel_size`` (3 cm) grid, the edge doubled until at most ``max_voxels`` remain
(that only coarsens walls and other large structures), and the neighbourhood descriptors are
computed on those centroids. Statistics are then area-uniform instead of dominated by the
close-range side of an object, and the cost per segment is bounded.

Layout (``FEATURE_LAYOUT``; dims add up to 75). "Voxel" below means a centroid; ``h`` the height
above the local ground (``ground``):

====  =======================  ====  =====================================================
 #    descriptor               dims  content
====  =======================  ====  =====================================================
 1    curvature_hist           10    histogram of per-voxel curvature l3/(l1+l2+l3) of the
                                     local covariance, edges (1/3)(i/10)^2, fractions
 2    local_density            4     mean, std of points per voxel per m^2 (count / edge^2);
                                     points per m^3 of the bounding box; log(points)
 3    height_variance          8     var, mean, min, max, range, p10, p50, p90 of h
 4    reflectivity_gradient    8     mean, std of reflectivity; mean, std, median, p90, max of
                                     |grad r|; mean |d r / d z|
 5    linearity                1     (l1 - l2) / l1
 6    planarity                1     (l2 - l3) / l1
 7    scattering               1     l3 / l1
 8    omnivariance             1     (e1 e2 e3)^(1/3)
 9    anisotropy               1     (l1 - l3) / l1
 10   eigentropy               1     -sum e_i ln e_i
 11   eigen_sum                1     l1 + l2 + l3 (m^2)
 12   change_of_curvature      1     l3 / (l1 + l2 + l3)
 13   verticality              1     1 - |n_z|, n the eigenvector of l3
 14   footprint                3     length, width (x-y principal axes), range to the sensor
 15   fpfh                     33    mean FPFH of the voxels, each 11-bin block normalised
                                     to sum 1
====  =======================  ====  =====================================================

In 5-13, ``l1 >= l2 >= l3`` are the eigenvalues of the segment's 3x3 covariance (of its voxels),
``e_i = l_i / sum``. Curvature lies in [0, 1/3]; smooth surfaces sit below 0.01 even with sensor
noise, so the 10 bins widen quadratically (0.0033, 0.013, 0.03, ...) rather than uniformly,
which would put nearly every voxel of a person in the first bin.

Libraries and hand-written parts. Local covariances (hence curvature), normals and FPFH come from
Open3D (``estimate_covariances``, ``estimate_normals``, ``compute_fpfh_feature``); neighbours
from scipy's cKDTree. Written here, because no installed library provides them: the
segment-level eigenvalue descriptors (one ``eigh`` and the formulas above), the reflectivity
gradient (per voxel the least-squares slope of r over its k nearest neighbours, a batched 3x3
solve), the voxel reduction (``voxels``) and the statistics that turn per-voxel values into
fixed-length vectors.

Radii. The paper's FPFH radius (0.05 m) and the 0.1 m neighbourhood for normals/curvature fit an
OS1-128 at conference-hall range. Where a segment is sampled more coarsely (a farther target, a
sparser sensor, the voxel grid) such a ball holds one or two neighbours and the descriptor is
empty, so each radius is ``max(paper radius, spacing_factor * median nearest-neighbour spacing
of the segment's voxels)`` (``adapt_radii``; off gives the fixed paper radii). docs/baseline.md
gives the spacing measured on the simulated data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snn_deploy.baselines.voxels import VoxelGrid, voxelize

FEATURE_LAYOUT: tuple[tuple[str, int], ...] = (
    ("curvature_hist", 10),
    ("local_density", 4),
    ("height_variance", 8),
    ("reflectivity_gradient", 8),
    ("linearity", 1),
    ("planarity", 1),
    ("scattering", 1),
    ("omnivariance", 1),
    ("anisotropy", 1),
    ("eigentropy", 1),
    ("eigen_sum", 1),
    ("change_of_curvature", 1),
    ("verticality", 1),
    ("footprint", 3),
    ("fpfh", 33),
)
NUM_FEATURES = sum(d for _, d in FEATURE_LAYOUT)
CURVATURE_EDGES = (np.arange(11) / 10.0) ** 2 / 3.0
assert NUM_FEATURES == 75 and len(FEATURE_LAYOUT) == 15


def feature_slices() -> dict[str, slice]:
    """Column range of each descriptor in the 75-d vector."""
    out, start = {}, 0
    for name, dims in FEATURE_LAYOUT:
        out[name] = slice(start, start + dims)
        start += dims
    return out


@dataclass(frozen=True)
class FeatureConfig:
    """Neighbourhood radii (m) and neighbour caps of the per-point descriptors."""

    voxel_size: float = 0.03
    max_voxels: int = 1024
    local_radius: float = 0.1
    local_max_nn: int = 30
    fpfh_radius: float = 0.05
    fpfh_max_nn: int = 30
    gradient_neighbours: int = 8
    adapt_radii: bool = True
    spacing_factor: float = 3.0

    def __post_init__(self) -> None:
        if self.max_voxels < 3:
            raise ValueError("FeatureConfig.max_voxels must be >= 3")
        for name in ("voxel_size", "local_radius", "fpfh_radius", "spacing_factor"):
            if getattr(self, name) <= 0:
                raise ValueError(f"FeatureConfig.{name} must be positive")
        if min(self.local_max_nn, self.fpfh_max_nn, self.gradient_neighbours) < 3:
            raise ValueError("FeatureConfig neighbour counts must be >= 3")


def eigen_descriptors(xyz: np.ndarray) -> np.ndarray:
    """Descriptors 5-13 of one segment (9 values, layout order) from its covariance."""
    cov = np.cov(np.asarray(xyz, dtype=np.float64).T) if len(xyz) > 1 else np.zeros((3, 3))
    lam, vec = np.linalg.eigh(cov)  # ascending
    l3, l2, l1 = np.clip(lam, 0.0, None)
    total = l1 + l2 + l3
    if l1 <= 0 or total <= 0:
        return np.zeros(9)
    e = np.array([l1, l2, l3]) / total
    e_pos = e[e > 0]
    return np.array(
        [
            (l1 - l2) / l1,
            (l2 - l3) / l1,
            l3 / l1,
            float(np.prod(e)) ** (1.0 / 3.0),
            (l1 - l3) / l1,
            float(-(e_pos * np.log(e_pos)).sum()),
            total,
            l3 / total,
            1.0 - abs(vec[2, 0]),
        ]
    )


def _reflectivity_gradient(xyz, refl, dist, idx, radius: float) -> np.ndarray:
    """Per point least-squares gradient of reflectivity over its k nearest neighbours within
    ``radius`` (``dist``, ``idx`` from a kNN query whose first column is the point itself)."""
    valid = dist[:, 1:] <= radius
    nb = idx[:, 1:]
    d = (xyz[nb] - xyz[:, None, :]) * valid[..., None]
    dr = (refl[nb] - refl[:, None]) * valid
    # A small ridge keeps the solve defined where the neighbours span a plane or a line; there the
    # gradient has no component across them.
    ata = np.einsum("nki,nkj->nij", d, d) + 1e-6 * np.eye(3)
    atb = np.einsum("nki,nk->ni", d, dr)
    return np.linalg.solve(ata, atb[..., None])[..., 0]


def _stats(values: np.ndarray) -> list[float]:
    return [
        float(values.mean()),
        float(values.std()),
        float(np.median(values)),
        float(np.percentile(values, 90)),
        float(values.max()),
    ]


def segment_voxels(xyz: np.ndarray, config: FeatureConfig = FeatureConfig()) -> VoxelGrid:
    """The segment's voxel grid: ``voxel_size``, doubled until at most ``max_voxels`` remain."""
    size = config.voxel_size
    grid = voxelize(xyz, size)
    while grid.num_voxels > config.max_voxels:
        size *= 2.0
        grid = voxelize(xyz, size)
    return grid


def segment_features(
    xyz: np.ndarray,
    reflectivity: np.ndarray,
    height: np.ndarray,
    config: FeatureConfig = FeatureConfig(),
) -> np.ndarray:
    """75-d feature vector of one segment (points in the LiDAR frame, sensor at the origin)."""
    import open3d as o3d
    from scipy.spatial import cKDTree

    xyz = np.asarray(xyz, dtype=np.float64)[:, :3]
    refl = np.asarray(reflectivity, dtype=np.float64)
    height = np.asarray(height, dtype=np.float64)
    n = len(xyz)
    if n < 3:
        raise ValueError(f"a segment needs at least 3 points for its features, got {n}")
    grid = segment_voxels(xyz, config)
    if grid.num_voxels >= 3:
        vxyz, vrefl, vheight = grid.mean(xyz), grid.mean(refl), grid.mean(height)
        areal = grid.counts / grid.size**2
    else:  # a tiny segment: describe its raw points
        vxyz, vrefl, vheight = xyz, refl, height
        areal = np.full(n, n / max(float(np.ptp(xyz, axis=0).max()), grid.size) ** 2)
    m = len(vxyz)

    tree = cKDTree(vxyz)
    dist, idx = tree.query(vxyz, k=min(config.gradient_neighbours + 1, m))
    spacing = float(np.median(dist[:, 1]))
    grow = config.spacing_factor * spacing if config.adapt_radii else 0.0
    r_local = max(config.local_radius, grow)
    r_fpfh = max(config.fpfh_radius, grow)

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(vxyz))
    local = o3d.geometry.KDTreeSearchParamHybrid(radius=r_local, max_nn=config.local_max_nn)
    pcd.estimate_covariances(local)
    pcd.estimate_normals(local)  # reuses the covariances just estimated
    pcd.orient_normals_towards_camera_location(np.zeros(3))
    lam = np.clip(np.linalg.eigvalsh(np.asarray(pcd.covariances)), 0.0, None)
    lam_sum = lam.sum(axis=1)
    curvature = np.divide(lam[:, 0], lam_sum, out=np.zeros(m), where=lam_sum > 0)
    curv_hist = np.histogram(np.clip(curvature, 0, 1 / 3), bins=CURVATURE_EDGES)[0] / m

    fpfh = np.asarray(
        o3d.pipelines.registration.compute_fpfh_feature(
            pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=r_fpfh, max_nn=config.fpfh_max_nn)
        ).data
    ).T.reshape(m, 3, 11)
    block = fpfh.sum(axis=2, keepdims=True)
    fpfh = np.divide(fpfh, block, out=np.zeros_like(fpfh), where=block > 0).reshape(m, 33)

    extent = np.maximum(np.ptp(xyz, axis=0), 0.05)
    density = [
        float(areal.mean()),
        float(areal.std()),
        n / float(np.prod(extent)),
        float(np.log(n)),
    ]

    p10, p50, p90 = np.percentile(vheight, [10, 50, 90])
    lo, hi = float(vheight.min()), float(vheight.max())
    heights = [float(vheight.var()), float(vheight.mean()), lo, hi, hi - lo, p10, p50, p90]

    grad = _reflectivity_gradient(vxyz, vrefl, dist, idx, r_local)
    reflect = [float(vrefl.mean()), float(vrefl.std())]
    reflect += _stats(np.linalg.norm(grad, axis=1)) + [float(np.abs(grad[:, 2]).mean())]

    xy = vxyz[:, :2] - vxyz[:, :2].mean(axis=0)
    axes = np.linalg.eigh(np.cov(xy.T))[1]
    span = np.ptp(xy @ axes, axis=0)
    footprint = [float(span[1]), float(span[0]), float(np.linalg.norm(vxyz[:, :2].mean(axis=0)))]

    out = np.concatenate(
        [
            curv_hist,
            density,
            heights,
            reflect,
            eigen_descriptors(vxyz),
            footprint,
            fpfh.mean(axis=0),
        ]
    )
    assert out.shape == (NUM_FEATURES,)
    return out


def frame_features(
    points: np.ndarray,
    height: np.ndarray,
    segments: np.ndarray,
    num_segments: int,
    config: FeatureConfig = FeatureConfig(),
) -> np.ndarray:
    """(K, 75) features of segments 0..K-1 of one frame; ``points`` is (N, 4) x, y, z, r."""
    out = np.zeros((num_segments, NUM_FEATURES))
    order = np.argsort(segments, kind="stable")
    bounds = np.searchsorted(segments[order], np.arange(num_segments + 1))
    for k in range(num_segments):
        idx = order[bounds[k] : bounds[k + 1]]
        out[k] = segment_features(points[idx, :3], points[idx, 3], height[idx], config)
    return out
