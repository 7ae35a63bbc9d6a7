"""Scanline streaming: which time step of the scan each point arrives in (paper Sec. III-B).

A scan is a sequence of scanlines ``P = {S_t}, t = 0..T-1``. Without the sensor's own timing the
paper simulates it by elevation: slice ``k = floor((z - z0) / dz)``. A non-resonant vertical
mirror sweeps bottom to top, so step ``t`` carries slice ``k = t``. A resonant mirror starts at
medium height and swings outwards with growing amplitude, alternating above and below the
middle: slices ``m, m+1, m-1, m+2, m-2, ...`` (``m = Z // 2``); the return swing is the next
scan. ``sensor`` mode takes the scanline index the scanner recorded (the side file).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snn_deploy.encoding.config import EncodingConfig
from snn_deploy.errors import UserError


def resonant_order(num_slices: int) -> np.ndarray:
    """(Z,) slice index emitted at each step by a resonant mirror: m, m+1, m-1, m+2, ...

    A permutation of 0..Z-1 starting at the middle slice ``m = Z // 2``.
    """
    if num_slices < 1:
        raise ValueError("num_slices must be >= 1")
    m = num_slices // 2
    # offsets 0, +1, -1, +2, -2, ...; walk far enough that both ends are covered.
    k = np.arange(2 * num_slices + 1)
    offsets = (k + 1) // 2 * np.where(k % 2 == 1, 1, -1)
    cand = m + offsets
    return cand[(cand >= 0) & (cand < num_slices)].astype(np.int64)


def slice_order(cfg: EncodingConfig) -> np.ndarray:
    """(T,) which slice (or sensor line) is emitted at step t."""
    if cfg.mode == "resonant":
        return resonant_order(cfg.num_elevation_slices)
    return np.arange(cfg.num_scanlines, dtype=np.int64)


@dataclass(frozen=True)
class ScanlineAssignment:
    """Per point, its time step in the scan; -1 where the point falls outside the z range (or,
    in sensor mode, on a line beyond ``num_scanlines``). ``order[t]`` is the slice at step t."""

    step: np.ndarray
    order: np.ndarray
    num_scanlines: int


def assign_scanlines(
    z: np.ndarray, cfg: EncodingConfig, scanline: np.ndarray | None = None
) -> ScanlineAssignment:
    """Time step of every point from its height ``z`` (N,) or the sensor's ``scanline`` (N,)."""
    z = np.asarray(z, dtype=np.float64)
    z0, z1 = cfg.grid.z_range
    in_z = (z >= z0) & (z < z1)
    order = slice_order(cfg)
    num_steps = cfg.num_scanlines
    if cfg.mode == "sensor":
        if scanline is None:
            raise UserError(
                "encoding mode 'sensor' needs the scanline side file (training/scanline/*.npz); "
                "this frame has none"
            )
        scanline = np.asarray(scanline)
        if scanline.shape != z.shape:
            raise ValueError(f"scanline shape {scanline.shape} != points {z.shape}")
        step = scanline.astype(np.int64, copy=True)
        valid = in_z & (step >= 0) & (step < num_steps)
    else:
        k = np.floor((z - z0) / cfg.dz).astype(np.int64)
        np.clip(k, 0, num_steps - 1, out=k)  # float rounding at z just below z1
        if cfg.mode == "resonant":
            step_of_slice = np.empty(num_steps, dtype=np.int64)
            step_of_slice[order] = np.arange(num_steps)
            step = step_of_slice[k]
        else:
            step = k
        valid = in_z
    step[~valid] = -1
    return ScanlineAssignment(step=step, order=order, num_scanlines=num_steps)
