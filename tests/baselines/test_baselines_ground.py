from collections import deque

import numpy as np
import pytest
from scipy.spatial import cKDTree

from snn_deploy.baselines.ground import (
    GroundConfig,
    grow_ground,
    local_ground_height,
    remove_ground,
)


def _naive_region_growing(xyz, height, cfg):
    """Breadth-first region growing from the seeds, one point at a time (the reference)."""
    ground = height < cfg.seed_height
    tree = cKDTree(xyz)
    queue = deque(np.flatnonzero(ground).tolist())
    while queue:
        p = queue.popleft()
        for q in tree.query_ball_point(xyz[p], cfg.radius):
            if ground[q] or height[q] >= cfg.max_ground_height:
                continue
            if abs(xyz[q, 2] - xyz[p, 2]) <= cfg.elevation_tolerance:
                ground[q] = True
                queue.append(q)
    return ground


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vectorised_growing_equals_breadth_first_reference(seed):
    rng = np.random.default_rng(seed)
    # A bumpy sheet (grows across steps <= 2 cm) plus scattered points above it.
    xy = rng.uniform(0, 1.5, (600, 2))
    z = 0.15 * np.sin(3 * xy[:, 0]) + rng.normal(0, 0.01, 600)
    extra = np.column_stack([rng.uniform(0, 1.5, (200, 2)), rng.uniform(0, 0.6, 200)])
    xyz = np.vstack([np.column_stack([xy, z]), extra])
    height = xyz[:, 2] - xyz[:, 2].min()
    cfg = GroundConfig(radius=0.08)
    got = grow_ground(xyz, height, cfg)
    want = _naive_region_growing(xyz, height, cfg)
    np.testing.assert_array_equal(got, want)
    assert got.sum() > (height < cfg.seed_height).sum()  # the growing did add points


def test_floor_ramp_removed_and_objects_kept(scene_factory):
    for slope in (0.0, 0.1):
        pts, boxes = scene_factory(seed=3, floor_slope=slope, beams=32, azimuths=512)
        ground, height = remove_ground(pts[:, :3])
        floor = np.abs(pts[:, 2] - (-1.7 + slope * pts[:, 0])) < 0.03
        assert ground[floor].mean() > 0.99
        # Everything 0.5 m or more above the floor stays.
        high = pts[:, 2] - (-1.7 + slope * pts[:, 0]) > 0.5
        assert not ground[high].any()
        assert np.abs(height[floor]).max() < 0.2


def test_table_top_over_hidden_floor_is_not_ground():
    rng = np.random.default_rng(0)
    floor = np.column_stack([rng.uniform(-3, 3, (4000, 2)), np.full(4000, -1.7)])
    floor = floor[~((np.abs(floor[:, 0] - 1.5) < 1.2) & (np.abs(floor[:, 1]) < 1.2))]
    top = np.column_stack([rng.uniform(0.4, 2.6, (800, 1)), rng.uniform(-1.1, 1.1, (800, 1))])
    top = np.column_stack([top, np.full(800, -1.7 + 0.75)])
    xyz = np.vstack([floor, top])
    ground, height = remove_ground(xyz)
    assert ground[: len(floor)].all()
    assert not ground[len(floor) :].any()
    assert height[len(floor) :].min() > 0.3


def test_climbing_a_dense_wall_stops_at_max_ground_height():
    # A wall sampled every 1 cm in z touches the floor: 1 cm steps are within the tolerance.
    zs = np.arange(0.0, 2.0, 0.01)
    wall = np.column_stack([np.full_like(zs, 1.0), np.zeros_like(zs), zs])
    g = np.linspace(-1, 1, 41)
    fx, fy = np.meshgrid(g, g)
    floor = np.column_stack([fx.ravel(), fy.ravel(), np.zeros(fx.size)])
    ground, _ = remove_ground(np.vstack([floor, wall]))
    wall_ground = ground[len(floor) :]
    cfg = GroundConfig()
    assert wall_ground[zs < cfg.seed_height].all()
    assert not wall_ground[zs >= cfg.max_ground_height].any()


def test_empty_and_config_checks():
    ground, height = remove_ground(np.zeros((0, 4), dtype=np.float32))
    assert ground.shape == (0,) and height.shape == (0,)
    assert local_ground_height(np.zeros((1, 3))).tolist() == [0.0]
    with pytest.raises(ValueError, match="max_ground_height"):
        GroundConfig(seed_height=0.5, max_ground_height=0.3)
    with pytest.raises(ValueError, match="radius"):
        GroundConfig(radius=0)
