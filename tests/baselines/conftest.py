"""Synthetic LiDAR scenes for the baseline tests: a ray-cast floor, people (vertical cylinders)
and tables/pillars (axis-aligned boxes), seen by a spinning sensor 1.7 m above the floor."""

from __future__ import annotations

import numpy as np
import pytest

SENSOR_HEIGHT = 1.7


def _ray_box(d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance along unit rays ``d`` from the origin to an axis-aligned box (inf: miss)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = lo / d, hi / d
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    return np.where((tmax >= tmin) & (tmin > 0), tmin, np.inf)


def _ray_cylinder(d: np.ndarray, cx: float, cy: float, r: float, z0: float, z1: float):
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = -2 * (d[:, 0] * cx + d[:, 1] * cy)
    c = cx**2 + cy**2 - r**2
    disc = b**2 - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-b - np.sqrt(disc)) / (2 * a)
    z = t * d[:, 2]
    ok = (disc >= 0) & (t > 0) & (z >= z0) & (z <= z1)
    return np.where(ok, t, np.inf)


def make_scene(
    seed: int = 0,
    num_people: int = 6,
    num_tables: int = 4,
    beams: int = 48,
    azimuths: int = 1024,
    floor_slope: float = 0.0,
    front_only: bool = False,
):
    """(points (N, 4) float32, person boxes (M, 7)) of one random scene; ``front_only`` puts
    every object within 30 degrees of +x."""
    rng = np.random.default_rng(seed)
    el = np.deg2rad(np.linspace(-30.0, 10.0, beams))
    az = np.linspace(-np.pi, np.pi, azimuths, endpoint=False)
    e, a = np.meshgrid(el, az, indexing="ij")
    d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], -1).reshape(-1, 3)
    n = len(d)
    hits = [np.full(n, np.inf)]
    refl = [0.1]
    # Floor z = -h + slope * x (a ramp when slope != 0).
    denom = d[:, 2] - floor_slope * d[:, 0]
    with np.errstate(divide="ignore"):
        t_floor = -SENSOR_HEIGHT / denom
    hits.append(np.where((t_floor > 0) & (t_floor < 25), t_floor, np.inf))
    refl.append(0.2)

    def ground_z(x, y):
        return -SENSOR_HEIGHT + floor_slope * x

    boxes = []
    placed: list[tuple[float, float]] = []

    def free_spot(clear: float):
        for _ in range(200):
            half = np.deg2rad(30.0) if front_only else np.pi  # front: inside a camera's view
            r, phi = rng.uniform(2.5, 9.0), rng.uniform(-half, half)
            x, y = r * np.cos(phi), r * np.sin(phi)
            if all(np.hypot(x - px, y - py) > clear for px, py in placed):
                placed.append((x, y))
                return x, y
        raise RuntimeError("scene too crowded")

    for _ in range(num_people):
        x, y = free_spot(1.2)
        rad, tall = rng.uniform(0.18, 0.25), rng.uniform(1.55, 1.9)
        z0 = ground_z(x, y)
        hits.append(_ray_cylinder(d, x, y, rad, z0, z0 + tall))
        refl.append(0.45)
        boxes.append([x, y, z0 + tall / 2, 2 * rad + 0.1, 2 * rad + 0.1, tall + 0.05, 0.0])
    for i in range(num_tables):
        x, y = free_spot(1.8)
        z0 = ground_z(x, y)
        if i % 2 == 0:  # table: a slab 0.75 m high on a thin leg
            hits.append(
                _ray_box(
                    d,
                    np.array([x - 0.6, y - 0.4, z0 + 0.72]),
                    np.array([x + 0.6, y + 0.4, z0 + 0.76]),
                )
            )
            hits.append(
                _ray_box(
                    d, np.array([x - 0.05, y - 0.05, z0]), np.array([x + 0.05, y + 0.05, z0 + 0.72])
                )
            )
            refl += [0.7, 0.7]
        else:  # pillar / cabinet
            hits.append(
                _ray_box(
                    d, np.array([x - 0.3, y - 0.3, z0]), np.array([x + 0.3, y + 0.3, z0 + 2.2])
                )
            )
            refl.append(0.8)
    t = np.stack(hits, axis=1)
    which = t.argmin(axis=1)
    dist = t[np.arange(n), which]
    ok = np.isfinite(dist)
    dist = dist[ok] + rng.normal(0, 0.005, ok.sum())
    xyz = d[ok] * dist[:, None]
    r = np.asarray(refl)[which[ok]] + rng.normal(0, 0.02, ok.sum())
    pts = np.concatenate([xyz, r[:, None]], axis=1).astype(np.float32)
    return pts, np.array(boxes, dtype=np.float64).reshape(-1, 7)


@pytest.fixture
def scene_factory():
    return make_scene
