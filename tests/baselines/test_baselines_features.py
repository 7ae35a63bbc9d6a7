import numpy as np
import pytest

from snn_deploy.baselines.features import (
    FEATURE_LAYOUT,
    NUM_FEATURES,
    FeatureConfig,
    eigen_descriptors,
    feature_slices,
    frame_features,
    segment_features,
)

EIGEN = [
    "linearity",
    "planarity",
    "scattering",
    "omnivariance",
    "anisotropy",
    "eigentropy",
    "eigen_sum",
    "change_of_curvature",
    "verticality",
]


def test_layout_is_fifteen_descriptors_in_75_contiguous_dims():
    assert NUM_FEATURES == 75 and len(FEATURE_LAYOUT) == 15
    sl = feature_slices()
    ends = [s.stop for s in sl.values()]
    assert [s.start for s in sl.values()] == [0] + ends[:-1] and ends[-1] == 75
    assert sl["fpfh"] == slice(42, 75) and sl["curvature_hist"] == slice(0, 10)
    # The eigen descriptors are one column each, in the order eigen_descriptors returns them.
    assert [sl[n].start for n in EIGEN] == list(range(30, 39))


def test_eigen_descriptors_of_line_plane_and_blob():
    rng = np.random.default_rng(0)
    t = rng.uniform(-1, 1, 500)
    line = np.column_stack([0.001 * rng.normal(size=500), 0.001 * rng.normal(size=500), t])
    gx, gy = np.meshgrid(np.linspace(-1, 1, 25), np.linspace(-1, 1, 25))
    plane = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    blob = rng.normal(size=(5000, 3))
    d = {
        name: dict(zip(EIGEN, eigen_descriptors(x), strict=True))
        for name, x in [("line", line), ("plane", plane), ("blob", blob)]
    }
    assert d["line"]["linearity"] > 0.99 and d["line"]["eigentropy"] < 0.05
    assert d["plane"]["planarity"] > 0.9 and d["plane"]["verticality"] < 0.01  # horizontal
    assert d["blob"]["scattering"] > 0.85 and d["blob"]["eigentropy"] > 1.0
    assert abs(d["blob"]["omnivariance"] - 1 / 3) < 0.02
    for v in d.values():
        assert abs(v["linearity"] + v["planarity"] + v["scattering"] - 1) < 1e-9


def _wall(spacing, rng, refl_slope=0.0):
    g = np.arange(0, 1.0, spacing)
    y, z = np.meshgrid(g, g)
    xyz = np.column_stack([np.full(y.size, 5.0), y.ravel(), z.ravel() - 1.2])
    xyz += rng.normal(0, 0.001, xyz.shape)
    return xyz, 0.3 + refl_slope * xyz[:, 1], xyz[:, 2] + 1.7


def test_segment_features_values_on_a_wall():
    rng = np.random.default_rng(1)
    xyz, refl, h = _wall(0.02, rng, refl_slope=0.5)
    f = segment_features(xyz, refl, h)
    sl = feature_slices()
    assert f.shape == (75,) and np.isfinite(f).all()
    assert abs(f[sl["curvature_hist"]].sum() - 1) < 1e-9
    assert f[sl["curvature_hist"]][0] > 0.9  # flat: curvature in the first bin
    assert f[sl["verticality"]][0] > 0.99
    grad_mean = f[sl["reflectivity_gradient"]][2]
    assert abs(grad_mean - 0.5) < 0.05  # |grad r| of r = 0.3 + 0.5 y
    blocks = f[sl["fpfh"]].reshape(3, 11).sum(axis=1)
    np.testing.assert_allclose(blocks, 1.0, atol=1e-9)
    length, width, rng_to_sensor = f[sl["footprint"]]
    assert 0.95 < length < 1.01 and width < 0.02 and abs(rng_to_sensor - np.hypot(5, 0.49)) < 0.01
    hv = f[sl["height_variance"]]
    assert abs(hv[4] - 0.98) < 0.02  # height range


def test_adaptive_radii_keep_fpfh_alive_on_sparse_segments():
    rng = np.random.default_rng(2)
    xyz, refl, h = _wall(0.08, rng)  # 8 cm spacing: nothing within the paper's 0.05 m
    sl = feature_slices()
    fixed = segment_features(xyz, refl, h, FeatureConfig(adapt_radii=False))
    adapted = segment_features(xyz, refl, h, FeatureConfig(adapt_radii=True))
    assert fixed[sl["fpfh"]].sum() == 0.0
    np.testing.assert_allclose(adapted[sl["fpfh"]].reshape(3, 11).sum(axis=1), 1.0)


def test_frame_features_deterministic_and_per_segment():
    rng = np.random.default_rng(3)
    a, ra, ha = _wall(0.03, rng)
    b = rng.normal([3, 0, -1], 0.2, (300, 3))
    pts = np.vstack([np.column_stack([a, ra]), np.column_stack([b, np.full(300, 0.5)])])
    height = np.concatenate([ha, b[:, 2] + 1.7])
    labels = np.r_[np.zeros(len(a), int), np.ones(300, int)]
    labels[:5] = -1  # noise points are ignored
    f1 = frame_features(pts, height, labels, 2)
    f2 = frame_features(pts, height, labels, 2)
    assert f1.shape == (2, 75)
    assert np.array_equal(f1, f2)
    alone = segment_features(pts[labels == 1, :3], pts[labels == 1, 3], height[labels == 1])
    assert np.array_equal(f1[1], alone)


def test_too_small_segment_and_config_checks():
    with pytest.raises(ValueError, match="at least 3"):
        segment_features(np.zeros((2, 3)), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError):
        FeatureConfig(fpfh_radius=0)
