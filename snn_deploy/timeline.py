"""The scan's time line: scanline slots, backbone updates and the final update (paper IV-C, IV-E).

Scanline ``k`` (0-based) is complete at ``(k + 1) * dt`` (``dt`` = scanline period, the sensor's
horizontal scan period); its backbone update may start then, or when update ``k - 1`` finishes if
that is later, and it should finish inside its slot, before scanline ``k + 1`` is complete at
``(k + 2) * dt`` -- an update finishing later *misses its slot* and delays the ones after it.
After the last scanline's update come the final steps (netx's per-layer delay needs a few flush
steps before the last input reaches the taps); when they finish the neck and head can start:

    T_scan   = K * dt                                   (accumulation: the whole scan)
    T_Bb     = sum of all update times (+ final)        (isolated backbone latency)
    T_BbTot  = finish time of the final update          (effective end-to-end backbone latency)
    T_Tot    = T_BbTot + neck and head

For a full-scan (dense) backbone there is one update after the scan: ``T_BbTot = T_scan + T_Bb``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

# The paper's KITTI / JRDB data come from a 10 Hz Velodyne: 100 ms of accumulation (Sec. IV-C).
KITTI_SCAN_PERIOD_S = 0.1


@dataclass(frozen=True)
class ScanTiming:
    """How long a scan takes on the backbone: the step counts of a deployment's
    :class:`snn_deploy.deploy.Schedule` (or of a plain netx run) with the sensor's period.

    ``num_scanlines`` K updates of ``steps_per_scanline`` steps each, then ``flush_steps`` final
    steps; ``scanline_period_s`` dt between scanlines (0: inputs back to back, no sensor).
    """

    num_scanlines: int
    steps_per_scanline: int
    flush_steps: int
    scanline_period_s: float

    def __post_init__(self) -> None:
        if self.num_scanlines < 1 or self.steps_per_scanline < 1 or self.flush_steps < 0:
            raise ValueError(f"invalid schedule {self}")
        if not self.scanline_period_s >= 0:
            raise ValueError(f"scanline period must be >= 0, got {self.scanline_period_s}")

    @property
    def num_steps(self) -> int:
        return self.num_scanlines * self.steps_per_scanline + self.flush_steps

    @property
    def scan_time_s(self) -> float:
        return self.num_scanlines * self.scanline_period_s

    def update_times(self, step_times: Sequence[float]) -> tuple[list[float], float]:
        """Per-step times -> (per-scanline update times, final flush time)."""
        if len(step_times) != self.num_steps:
            raise ValueError(f"{len(step_times)} step times for a {self.num_steps}-step schedule")
        n = self.steps_per_scanline
        updates = [float(sum(step_times[k * n : (k + 1) * n])) for k in range(self.num_scanlines)]
        return updates, float(sum(step_times[self.num_scanlines * n :]))


@dataclass(frozen=True)
class Pipeline:
    """When each backbone update ran (seconds from the start of the scan)."""

    scanline_period_s: float
    num_scanlines: int
    start_s: tuple[float, ...]
    finish_s: tuple[float, ...]
    final_start_s: float
    final_finish_s: float

    @property
    def scan_time_s(self) -> float:
        return self.num_scanlines * self.scanline_period_s

    @property
    def t_bb_s(self) -> float:
        """Isolated backbone latency: all update times plus the final one."""
        busy = sum(f - s for s, f in zip(self.start_s, self.finish_s, strict=True))
        return busy + (self.final_finish_s - self.final_start_s)

    @property
    def t_bbtot_s(self) -> float:
        """Effective end-to-end backbone latency: the final update's finish."""
        return self.final_finish_s

    @property
    def missed_slots(self) -> tuple[int, ...]:
        """Scanlines whose update finished after the next scanline was complete (none without a
        sensor, ``scanline_period_s == 0``)."""
        dt = self.scanline_period_s
        if dt == 0:
            return ()
        return tuple(k for k, f in enumerate(self.finish_s) if f > (k + 2) * dt + 1e-12)


def streaming_pipeline(
    update_s: Sequence[float], final_s: float, scanline_period_s: float
) -> Pipeline:
    """Updates back to back as the scanlines arrive (see the module docstring)."""
    if not update_s:
        raise ValueError("no scanline updates")
    starts, finishes, free = [], [], 0.0
    for k, u in enumerate(update_s):
        if u < 0:
            raise ValueError(f"update {k}: negative time {u}")
        start = max((k + 1) * scanline_period_s, free)
        free = start + float(u)
        starts.append(start)
        finishes.append(free)
    return Pipeline(
        scanline_period_s, len(starts), tuple(starts), tuple(finishes), free, free + float(final_s)
    )


def full_scan_pipeline(num_scanlines: int, update_s: float, scanline_period_s: float) -> Pipeline:
    """A full-scan backbone: nothing until the scan is complete, then one update."""
    t_scan = num_scanlines * scanline_period_s
    return Pipeline(scanline_period_s, num_scanlines, (), (), t_scan, t_scan + float(update_s))
