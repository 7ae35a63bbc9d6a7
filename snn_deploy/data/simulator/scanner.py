"""A MEMS scanline LiDAR: fast horizontal sweeps, slow vertical steps, ray cast into a scene.

The horizontal mirror sweeps one scanline per period (``h_rate_hz``, 0.5-2 kHz), alternating
direction; the vertical mirror moves once per scan (``v_rate_hz``, 10-30 Hz), so a scan emits at
most ``h_rate_hz / v_rate_hz`` lines. ``non_resonant``: the vertical mirror steps bottom to top;
``resonant``: it starts at medium height and swings outwards with growing amplitude (line order
``m, m+1, m-1, ...``, the order of ``snn_deploy.encoding.scanlines.resonant_order``).

Ray casting is exact against the primitives (``geometry``); each primitive is tested only
against the block of rays inside its bounding sphere's angular window, which keeps a 45k-ray
scan of ~100 primitives at tens of milliseconds.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from snn_deploy.data.simulator.geometry import Primitive, ray_plane
from snn_deploy.encoding.scanlines import resonant_order


@dataclass(frozen=True)
class ScannerConfig:
    """Scanner geometry, timing and noise.

    Angles in degrees; azimuth 0 = LiDAR x (forward), positive to the left (LiDAR y).
    ``v_fov_deg`` = (lowest, highest) elevation; lines are spaced evenly inside it.
    ``range_noise_m``: Gaussian range noise sigma; ``dropout``: base probability of a lost return,
    growing with range for dark surfaces.
    """

    h_fov_deg: float = 90.0
    h_res_deg: float = 0.2
    v_fov_deg: tuple[float, float] = (-24.0, 4.0)
    num_scanlines: int = 100
    h_rate_hz: float = 1000.0
    v_rate_hz: float = 10.0
    mount_height_m: float = 1.7
    vertical_mode: str = "non_resonant"
    max_range_m: float = 120.0
    range_noise_m: float = 0.02
    dropout: float = 0.01

    def __post_init__(self) -> None:
        if not 0 < self.h_fov_deg < 180:
            raise ValueError("h_fov_deg must be in (0, 180)")
        if not 0 < self.h_res_deg <= self.h_fov_deg:
            raise ValueError("h_res_deg must be in (0, h_fov_deg]")
        lo, hi = self.v_fov_deg
        if not -90 < lo < hi < 90:
            raise ValueError("v_fov_deg must be (low, high) inside (-90, 90)")
        if not 500 <= self.h_rate_hz <= 2000:
            raise ValueError("h_rate_hz (horizontal scan rate) must be 500-2000 Hz")
        if not 10 <= self.v_rate_hz <= 30:
            raise ValueError("v_rate_hz (vertical scan rate) must be 10-30 Hz")
        if not 2 <= self.num_scanlines <= self.h_rate_hz / self.v_rate_hz + 1e-9:
            raise ValueError(
                f"num_scanlines must be 2..h_rate_hz / v_rate_hz = "
                f"{self.h_rate_hz / self.v_rate_hz:g} (lines that fit in one scan)"
            )
        if self.vertical_mode not in ("non_resonant", "resonant"):
            raise ValueError("vertical_mode must be 'non_resonant' or 'resonant'")
        if self.mount_height_m <= 0 or self.max_range_m <= 0:
            raise ValueError("mount_height_m and max_range_m must be > 0")
        if self.range_noise_m < 0 or not 0 <= self.dropout < 1:
            raise ValueError("range_noise_m must be >= 0 and dropout in [0, 1)")

    @property
    def num_columns(self) -> int:
        return int(round(self.h_fov_deg / self.h_res_deg)) + 1

    @property
    def scanline_period_s(self) -> float:
        return 1.0 / self.h_rate_hz

    @property
    def scan_period_s(self) -> float:
        return 1.0 / self.v_rate_hz

    def elevations(self) -> np.ndarray:
        """(L,) line elevations in radians, ascending."""
        lo, hi = self.v_fov_deg
        return np.deg2rad(np.linspace(lo, hi, self.num_scanlines))

    def azimuths(self) -> np.ndarray:
        """(C,) column azimuths in radians, ascending (right to left)."""
        half = self.h_fov_deg / 2
        return np.deg2rad(np.linspace(-half, half, self.num_columns))

    def emission_order(self) -> np.ndarray:
        """(L,) elevation row emitted at each step of the scan."""
        if self.vertical_mode == "resonant":
            return resonant_order(self.num_scanlines)
        return np.arange(self.num_scanlines)

    def sensor_meta(self) -> dict:
        """The ``sensor.json`` description (pacing and latency for the runtime)."""
        meta = asdict(self)
        meta["v_fov_deg"] = list(self.v_fov_deg)
        meta.update(
            sensor="simulated MEMS scanline LiDAR (snn-deploy simulate)",
            num_columns=self.num_columns,
            scanline_period_s=self.scanline_period_s,
            scan_period_s=self.scan_period_s,
            emission_order=self.emission_order().tolist(),
        )
        return meta


#: Peak bytes ``cast_scan`` allocates per ray (tracemalloc peak over the urban and crowd scenes at
#: h_res 0.2 / 0.02 / 0.01 degrees: 274-286 bytes), rounded up.
SCAN_BYTES_PER_RAY = 300


def estimate_scan_bytes(scanner: ScannerConfig) -> int:
    """About how much memory one scan of ``scanner`` needs (see ``SCAN_BYTES_PER_RAY``)."""
    return scanner.num_columns * scanner.num_scanlines * SCAN_BYTES_PER_RAY


@dataclass
class Ground:
    """Ground ``z = -h + sx * x + sy * y + undulation``; optional flat ceiling at ``ceiling_z``."""

    height: float
    slope: tuple[float, float] = (0.0, 0.0)
    undulation: float = 0.0  # amplitude (m) of a smooth bump pattern
    phase: tuple[float, float] = (0.0, 0.0)
    reflectivity: tuple[float, float] = (0.08, 0.05)  # mean, spread
    ceiling_z: float | None = None
    ceiling_reflectivity: float = 0.6

    def z_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        sx, sy = self.slope
        bumps = np.sin(0.31 * x + self.phase[0]) * np.sin(0.23 * y + self.phase[1])
        return -self.height + sx * x + sy * y + self.undulation * bumps


@dataclass
class Scan:
    """One scan: points (N, 4) float32 in emission order, their scanline step and time, the scene
    object each hit (-1 clutter / ground), and per object the rays that would hit it if nothing
    stood in front (``unoccluded_hits``) and the rays whose nearest hit it is (``visible_hits``),
    both before dropouts."""

    points: np.ndarray
    scanline: np.ndarray
    timestamp: np.ndarray
    owner: np.ndarray
    unoccluded_hits: np.ndarray
    visible_hits: np.ndarray


def _window(values: np.ndarray, center: float, half: float) -> tuple[int, int]:
    return int(np.searchsorted(values, center - half)), int(
        np.searchsorted(values, center + half, side="right")
    )


def cast_scan(
    scanner: ScannerConfig,
    ground: Ground,
    primitives: list[Primitive],
    num_objects: int,
    rng: np.random.Generator,
) -> Scan:
    """Ray cast one scan of ``scanner`` into a scene; noise and dropouts drawn from ``rng``."""
    el, az = scanner.elevations(), scanner.azimuths()
    ce, se = np.cos(el)[:, None], np.sin(el)[:, None]
    dirs = np.stack(
        [
            ce * np.cos(az)[None, :],
            ce * np.sin(az)[None, :],
            np.broadcast_to(se, (el.size, az.size)),
        ],
        axis=-1,
    )  # (L, C, 3)
    sx, sy = ground.slope
    t_best = ray_plane(dirs, np.array([-sx, -sy, 1.0]), -ground.height)
    hit_id = np.full(t_best.shape, -1, dtype=np.int64)  # -1 ground, -2 ceiling, else primitive
    if ground.ceiling_z is not None:
        t_ceil = ray_plane(dirs, np.array([0.0, 0.0, 1.0]), ground.ceiling_z)
        closer = t_ceil < t_best
        t_best = np.where(closer, t_ceil, t_best)
        hit_id[closer] = -2

    # Rays that reach each object when alone (a union over its primitives).
    reach = {}
    for pid, prim in enumerate(primitives):
        centre, radius = prim.bounding_sphere()
        dist = float(np.linalg.norm(centre))
        dist_xy = math.hypot(centre[0], centre[1])
        if dist > radius + 1e-6 and dist_xy > radius:
            e_half = math.asin(radius / dist)
            a_half = math.asin(radius / dist_xy)
            r0, r1 = _window(el, math.atan2(centre[2], dist_xy), e_half)
            c0, c1 = _window(az, math.atan2(centre[1], centre[0]), a_half)
        else:
            r0, r1, c0, c1 = 0, el.size, 0, az.size
        if r0 >= r1 or c0 >= c1:
            continue
        t = prim.intersect(dirs[r0:r1, c0:c1])
        if prim.owner >= 0:
            mask = reach.setdefault(prim.owner, np.zeros(t_best.shape, dtype=bool))
            mask[r0:r1, c0:c1] |= t <= scanner.max_range_m
        block_t = t_best[r0:r1, c0:c1]
        closer = t < block_t
        block_t[closer] = t[closer]
        hit_id[r0:r1, c0:c1][closer] = pid

    # Emission order: rows by the vertical mirror's order, columns alternating sweep direction.
    order = scanner.emission_order()
    cols = np.arange(az.size)
    col_seq = np.where((np.arange(el.size) % 2 == 0)[:, None], cols[None, :], cols[::-1][None, :])
    rows_emit = np.repeat(order, az.size)
    cols_emit = col_seq.reshape(-1)  # column sequence of step k is col_seq[k]
    steps = np.repeat(np.arange(el.size), az.size)
    frac = np.tile(np.arange(az.size) / az.size, el.size)
    t_emit = t_best[rows_emit, cols_emit]
    id_emit = hit_id[rows_emit, cols_emit]
    d_emit = dirs[rows_emit, cols_emit]

    unoccluded = np.zeros(num_objects, dtype=np.int64)
    for obj, mask in reach.items():
        unoccluded[obj] = int(mask.sum())
    # Index -1 (ground) and -2 (ceiling) land on the two trailing entries.
    owner_of = np.array([p.owner for p in primitives] + [-1, -1], dtype=np.int64)
    owner_grid = owner_of[hit_id]
    in_range = (owner_grid >= 0) & (t_best <= scanner.max_range_m)
    visible = np.bincount(owner_grid[in_range], minlength=num_objects)[:num_objects]

    refl_base = np.array([p.reflectivity for p in primitives] + [ground.ceiling_reflectivity])
    extra_drop = np.array([p.dropout for p in primitives] + [0.0, 0.0])
    valid = t_emit <= scanner.max_range_m
    n = t_emit.size
    # Draw every random number for every ray (hit or not) so the stream is layout-independent.
    noise = rng.normal(0.0, 1.0, n)
    u_drop = rng.random(n)
    u_refl = rng.normal(0.0, 1.0, n)

    rng_t = np.where(valid, t_emit, 0.0) + scanner.range_noise_m * noise
    pts = d_emit * rng_t[:, None]
    is_ground = id_emit == -1
    g_mean, g_spread = ground.reflectivity
    refl = np.where(
        is_ground,
        g_mean + g_spread * u_refl,
        refl_base[np.where(id_emit >= 0, id_emit, len(primitives))] * (1.0 + 0.1 * u_refl),
    )
    refl = np.clip(refl, 0.0, 1.0)
    # Ground z follows the (slightly bumpy) terrain under the hit instead of the plane.
    gz = ground.z_at(pts[:, 0], pts[:, 1])
    pts[:, 2] = np.where(is_ground, gz + 0.5 * scanner.range_noise_m * noise, pts[:, 2])
    far = np.clip(t_emit / scanner.max_range_m, 0.0, 1.0)
    p_drop = scanner.dropout + 0.6 * far**2 * (1.0 - refl) + extra_drop[id_emit]
    keep = valid & (u_drop >= p_drop) & (rng_t > 0.1)

    points = np.empty((int(keep.sum()), 4), dtype=np.float32)
    points[:, :3] = pts[keep]
    points[:, 3] = np.round(refl[keep], 2)
    owner = owner_of[id_emit[keep]]
    timestamp = (steps[keep] + frac[keep]) * scanner.scanline_period_s
    return Scan(
        points=points,
        scanline=steps[keep].astype(np.int32),
        timestamp=timestamp,
        owner=owner,
        unoccluded_hits=unoccluded,
        visible_hits=visible,
    )
