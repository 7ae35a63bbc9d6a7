"""Ray-primitive intersections for rays from the sensor origin (vectorised over rays).

Every function takes unit ray directions ``d`` (..., 3) from the origin and returns the distance
``t`` (...) to the first hit in front of the sensor, ``inf`` where the ray misses. Primitives are
given in the LiDAR frame with a yaw around z; elliptic cylinders and ellipsoids reduce to unit
circles / spheres by an affine map, under which the ray parameter ``t`` is unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_T_MIN = 0.05  # ignore hits closer than this (inside the sensor housing)


def _to_local(d: np.ndarray, center: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Ray origin and directions in the primitive's frame (rotated by -yaw about z)."""
    c, s = math.cos(yaw), math.sin(yaw)
    o = -np.asarray(center, dtype=np.float64)
    ox, oy = c * o[0] + s * o[1], -s * o[0] + c * o[1]
    dx = c * d[..., 0] + s * d[..., 1]
    dy = -s * d[..., 0] + c * d[..., 1]
    return np.array([ox, oy, o[2]]), np.stack([dx, dy, d[..., 2]], axis=-1)


def ray_box(d: np.ndarray, center: np.ndarray, size: np.ndarray, yaw: float) -> np.ndarray:
    """Oriented box of ``size`` (l, w, h) centred at ``center``, yaw about z (slab test)."""
    o, ld = _to_local(d, center, yaw)
    half = np.asarray(size, dtype=np.float64) / 2.0
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / ld
        t1 = (-half - o) * inv
        t2 = (half - o) * inv
    # A zero direction component gives nan at slab corners; nanmin/max semantics via fmin/fmax.
    tnear = np.fmax.reduce(np.fmin(t1, t2), axis=-1)
    tfar = np.fmin.reduce(np.fmax(t1, t2), axis=-1)
    hit = (tnear <= tfar) & (tfar > _T_MIN)
    t = np.where(tnear > _T_MIN, tnear, tfar)
    return np.where(hit, t, np.inf)


def ray_cylinder(
    d: np.ndarray,
    center_xy: np.ndarray,
    z_range: tuple[float, float],
    radii: tuple[float, float],
    yaw: float,
) -> np.ndarray:
    """Vertical elliptic cylinder, semi-axes ``radii`` along its local x, y, capped at both ends."""
    z0, z1 = z_range
    o, ld = _to_local(d, np.array([center_xy[0], center_xy[1], 0.0]), yaw)
    a, b = radii
    ox, oy = o[0] / a, o[1] / b
    dx, dy, dz = ld[..., 0] / a, ld[..., 1] / b, ld[..., 2]
    qa = dx * dx + dy * dy
    qb = 2.0 * (ox * dx + oy * dy)
    qc = ox * ox + oy * oy - 1.0
    disc = qb * qb - 4.0 * qa * qc
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        t_in = (-qb - sq) / (2.0 * qa)
        t_out = (-qb + sq) / (2.0 * qa)
    best = np.full(d.shape[:-1], np.inf)
    for t_side in (t_in, t_out):
        z = t_side * dz
        ok = (disc >= 0) & (t_side > _T_MIN) & (z >= z0) & (z <= z1)
        best = np.where(ok & (t_side < best), t_side, best)
    with np.errstate(divide="ignore", invalid="ignore"):
        for zc in (z0, z1):
            t_cap = zc / dz
            px, py = ox + t_cap * dx, oy + t_cap * dy
            ok = (t_cap > _T_MIN) & (px * px + py * py <= 1.0)
            best = np.where(ok & (t_cap < best), t_cap, best)
    return best


def ray_ellipsoid(d: np.ndarray, center: np.ndarray, radii: np.ndarray, yaw: float) -> np.ndarray:
    """Ellipsoid with semi-axes ``radii`` (local x, y, z) centred at ``center``."""
    o, ld = _to_local(d, center, yaw)
    r = np.asarray(radii, dtype=np.float64)
    o = o / r
    ld = ld / r
    qa = np.einsum("...i,...i->...", ld, ld)
    qb = 2.0 * (ld @ o)
    qc = float(o @ o) - 1.0
    disc = qb * qb - 4.0 * qa * qc
    sq = np.sqrt(np.maximum(disc, 0.0))
    t_in = (-qb - sq) / (2.0 * qa)
    t_out = (-qb + sq) / (2.0 * qa)
    t = np.where(t_in > _T_MIN, t_in, t_out)
    return np.where((disc >= 0) & (t > _T_MIN), t, np.inf)


def ray_plane(d: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """Plane ``normal . p = offset``; hits only in front of the sensor."""
    denom = d @ np.asarray(normal, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = offset / denom
    return np.where((denom != 0) & (t > _T_MIN), t, np.inf)


@dataclass(frozen=True)
class Primitive:
    """One solid of a scene.

    ``kind`` is ``box`` (params: size l, w, h), ``cylinder`` (params: z0, z1, radius_x, radius_y;
    ``center`` z unused) or ``ellipsoid`` (params: radii). ``owner`` is the index of the scene
    object it belongs to (-1 for clutter), ``reflectivity`` its mean return intensity in [0, 1],
    ``dropout`` an extra probability of no return (glass, dark fabric).
    """

    kind: str
    center: tuple[float, float, float]
    params: tuple[float, ...]
    yaw: float
    owner: int
    reflectivity: float
    dropout: float = 0.0

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Centre and radius of a sphere enclosing the solid (for angular culling)."""
        c = np.asarray(self.center, dtype=np.float64)
        if self.kind == "box":
            return c, 0.5 * float(np.linalg.norm(self.params))
        if self.kind == "cylinder":
            z0, z1, rx, ry = self.params
            mid = np.array([c[0], c[1], 0.5 * (z0 + z1)])
            return mid, math.hypot(max(rx, ry), 0.5 * (z1 - z0))
        if self.kind == "ellipsoid":
            return c, float(max(self.params))
        raise ValueError(f"unknown primitive kind {self.kind!r}")

    def intersect(self, d: np.ndarray) -> np.ndarray:
        if self.kind == "box":
            return ray_box(d, np.asarray(self.center), np.asarray(self.params), self.yaw)
        if self.kind == "cylinder":
            z0, z1, rx, ry = self.params
            return ray_cylinder(d, np.asarray(self.center[:2]), (z0, z1), (rx, ry), self.yaw)
        if self.kind == "ellipsoid":
            return ray_ellipsoid(d, np.asarray(self.center), np.asarray(self.params), self.yaw)
        raise ValueError(f"unknown primitive kind {self.kind!r}")
