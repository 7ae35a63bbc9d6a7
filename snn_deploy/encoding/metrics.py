"""Memory / bandwidth metrics of paper Sec. IV-D.

M_Sensor: raw LiDAR data at 196 bits per point (following the paper's ref. [9]); the full scan
(what a full-scan detector must receive before it starts) against the average scanline packet
(what the streaming approach receives per update).

M_Feat: backbone features sent to the host: 16 bits each for x, y and channel index, i.e.
48 bits per feature spike, plus a 32-bit payload for a non-spiking element (80 bits).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BITS_PER_POINT = 196
BITS_PER_FEATURE_SPIKE = 48  # 16-bit x, y, channel
BITS_PER_DENSE_ELEMENT = 80  # address + 32-bit payload
BYTES_PER_MB = 1e6  # the paper's MB


def m_sensor_bits(num_points: int) -> int:
    """Bits to send ``num_points`` raw LiDAR points."""
    return BITS_PER_POINT * int(num_points)


def m_feat_bits(num_spikes: int = 0, num_dense_elements: int = 0) -> int:
    """Bits to send ``num_spikes`` feature spikes and ``num_dense_elements`` non-spiking values."""
    if num_spikes < 0 or num_dense_elements < 0:
        raise ValueError("counts must be >= 0")
    return BITS_PER_FEATURE_SPIKE * int(num_spikes) + BITS_PER_DENSE_ELEMENT * int(
        num_dense_elements
    )


@dataclass(frozen=True)
class SensorFootprint:
    """M_Sensor of one scan in bytes: the full scan, the mean and the largest scanline packet."""

    full_bytes: float
    scanline_mean_bytes: float
    scanline_peak_bytes: float

    @property
    def reduction(self) -> float:
        """1 - mean scanline / full scan: the peak sensor-to-processor bandwidth saved."""
        return 1.0 - self.scanline_mean_bytes / self.full_bytes if self.full_bytes else 0.0


def sensor_footprint(points_per_scanline: np.ndarray) -> SensorFootprint:
    """M_Sensor from the points each scanline carries (the full scan is their sum)."""
    pps = np.asarray(points_per_scanline, dtype=np.int64)
    if pps.ndim != 1 or pps.size == 0:
        raise ValueError("points_per_scanline must be a non-empty 1-D array")
    return SensorFootprint(
        full_bytes=m_sensor_bits(int(pps.sum())) / 8,
        scanline_mean_bytes=m_sensor_bits(1) * float(pps.mean()) / 8,
        scanline_peak_bytes=m_sensor_bits(int(pps.max())) / 8,
    )
