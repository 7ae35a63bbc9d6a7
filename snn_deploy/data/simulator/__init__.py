"""MEMS scanline LiDAR simulator writing the KITTI object layout.

``scanner`` (ScannerConfig, ray casting), ``geometry`` (ray-primitive intersections), ``scenes``
(urban street, indoor crowd), ``dataset`` (simulate_dataset: labels, calib, side files).
"""

from snn_deploy.data.simulator.dataset import simulate_dataset, simulate_frame
from snn_deploy.data.simulator.scanner import ScannerConfig

__all__ = ["ScannerConfig", "simulate_dataset", "simulate_frame"]
