"""The KITTI object layout, read and written.

```
ROOT/
  ImageSets/train.txt, val.txt        frame ids, one per line
  training/velodyne/NNNNNN.bin        float32 x, y, z, reflectance (LiDAR frame)
  training/label_2/NNNNNN.txt         KITTI label lines (snn_deploy.data.labels)
  training/calib/NNNNNN.txt           KITTI calib (snn_deploy.data.calib)
  training/scanline/NNNNNN.npz        optional: scanline (int32), timestamp (float64 s) per point
  sensor.json                         optional: the scanner that produced the data (simulator)
```

A real KITTI tree has no ``scanline/`` and no ``sensor.json``; everything else reads the same.
The scanline side file gives each point's scanline index in *emission order* (0 = first line of
the scan) and its time in seconds from the start of the scan, so streaming can follow the
sensor's real order instead of slicing by elevation.
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from snn_deploy.data.calib import Calib, read_calib
from snn_deploy.data.labels import Object3D, parse_label_file
from snn_deploy.errors import UserError
from snn_deploy.fsutil import atomic_write, check_input_file, make_dirs, read_bytes, read_text
from snn_deploy.wording import plural

SPLITS_DIR = "ImageSets"
SENSOR_FILE = "sensor.json"
#: the largest velodyne scan read (16 M points; a KITTI scan holds about 120 000)
MAX_VELODYNE_BYTES = 256 << 20


_FRAME_ID = re.compile(r"[0-9]{1,12}")


def is_frame_id(text: str) -> bool:
    """KITTI frame ids are digits (``000042``): never a path, so never read outside the tree."""
    return bool(_FRAME_ID.fullmatch(text))


def check_frame_id(frame_id: str, where: str = "--frame") -> str:
    if not isinstance(frame_id, str) or not is_frame_id(frame_id):
        raise UserError(
            f"{where} {str(frame_id)[:40]!r}: not a frame id (frame ids are plain names of "
            "digits, e.g. 000042)"
        )
    return frame_id


def read_velodyne(path: str | os.PathLike) -> np.ndarray:
    """A velodyne .bin as (N, 4) float32 [x, y, z, reflectance].

    Raises UserError naming the file when it is not a regular file, is larger than
    :data:`MAX_VELODYNE_BYTES`, its size is not a multiple of 16 bytes (4 float32 per point) or a
    value is NaN or infinite.
    """
    path = Path(path)
    raw = read_bytes(path, "velodyne file", MAX_VELODYNE_BYTES)
    if len(raw) % 16:
        raise UserError(
            f"{path}: size {len(raw)} bytes is not a multiple of 16 (4 float32 per point); "
            "the file is truncated or not a KITTI velodyne scan"
        )
    points = np.frombuffer(raw, dtype="<f4").reshape(-1, 4).astype(np.float32)
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise UserError(
            f"{path}: {plural(int(bad.sum()), 'point')} with NaN or infinite values (first: point "
            f"{first})"
        )
    return points


def write_velodyne(path: str | os.PathLike, points: np.ndarray) -> None:
    """Write (N, 4) points as a little-endian float32 .bin, atomically."""
    pts = np.ascontiguousarray(np.asarray(points, dtype="<f4").reshape(-1, 4))
    _atomic_write_bytes(Path(path), pts.tobytes())


def read_scanline_file(path: str | os.PathLike, num_points: int) -> tuple[np.ndarray, np.ndarray]:
    """``(scanline int64, timestamp float64)`` of a scanline side file with ``num_points`` rows."""
    path = check_input_file(path, "scanline file")
    try:
        with np.load(path, allow_pickle=False) as npz:
            if "scanline" not in npz or "timestamp" not in npz:
                raise UserError(f"{path}: scanline file needs arrays 'scanline' and 'timestamp'")
            scanline = np.asarray(npz["scanline"])
            timestamp = np.asarray(npz["timestamp"], dtype=np.float64)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:  # truncated or not a zip
        raise UserError(f"{path}: cannot read scanline file ({exc})") from exc
    if scanline.shape != (num_points,) or timestamp.shape != (num_points,):
        raise UserError(
            f"{path}: scanline/timestamp have shapes {scanline.shape}/{timestamp.shape}, "
            f"the velodyne scan has {num_points} points"
        )
    if not np.issubdtype(scanline.dtype, np.integer) or (scanline.size and scanline.min() < 0):
        raise UserError(f"{path}: scanline indices must be non-negative integers")
    if not np.all(np.isfinite(timestamp)):
        raise UserError(f"{path}: timestamp has NaN or infinite values")
    return scanline.astype(np.int64), timestamp


def write_scanline_file(
    path: str | os.PathLike, scanline: np.ndarray, timestamp: np.ndarray
) -> None:
    """Write a scanline side file (int32 scanline, float64 timestamp), atomically.

    The .npz is written by hand because ``np.savez`` stamps each zip entry with the current
    time; a fixed entry date keeps equal arrays byte-identical on disk.
    """
    arrays = {
        "scanline": np.asarray(scanline, dtype="<i4"),
        "timestamp": np.asarray(timestamp, dtype="<f8"),
    }
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, arr in arrays.items():
            entry = io.BytesIO()
            np.lib.format.write_array(entry, np.ascontiguousarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            zf.writestr(info, entry.getvalue())
    _atomic_write_bytes(Path(path), buf.getvalue())


def read_sensor_meta(root: str | os.PathLike) -> dict | None:
    """The scanner description ``ROOT/sensor.json`` (None for a dataset without one, e.g. KITTI).

    Keys written by the simulator: ``num_scanlines``, ``h_rate_hz``, ``v_rate_hz``,
    ``scanline_period_s`` (1 / h_rate_hz), ``scan_period_s`` (1 / v_rate_hz), ``vertical_mode``,
    ``h_fov_deg``, ``h_res_deg``, ``v_fov_deg``, ``mount_height_m``, ``max_range_m``.
    """
    path = Path(root) / SENSOR_FILE
    if not path.exists():
        return None
    try:
        meta = json.loads(read_text(path, "sensor description"))
    except json.JSONDecodeError as exc:
        raise UserError(f"{path}: not a readable JSON sensor description ({exc})") from exc
    if not isinstance(meta, dict):
        raise UserError(f"{path}: sensor description must be a JSON object")
    for key, value in meta.items():
        if key in _SENSOR_FIELDS:
            problem = _SENSOR_FIELDS[key](value)
            if problem:
                raise UserError(f"{path}: '{key}' must be {problem}, found {value!r:.80}")
    order = meta.get("emission_order")
    if order is not None and "num_scanlines" in meta:
        if sorted(order) != list(range(meta["num_scanlines"])):
            raise UserError(
                f"{path}: 'emission_order' is not an order of the {meta['num_scanlines']} scanlines"
            )
    return meta


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _count(v):
    return None if isinstance(v, int) and not isinstance(v, bool) and v >= 1 else "an integer >= 1"


def _positive(v):
    return None if _is_number(v) and v > 0 else "a finite number > 0"


def _fraction(v):
    return None if _is_number(v) and 0 <= v <= 1 else "a number in [0, 1]"


def _non_negative(v):
    return None if _is_number(v) and v >= 0 else "a finite number >= 0"


def _fov(v):
    ok = isinstance(v, list) and len(v) == 2 and all(map(_is_number, v)) and v[0] < v[1]
    return None if ok else "[low, high] in degrees with low < high"


def _order(v):
    ok = isinstance(v, list) and all(isinstance(i, int) and not isinstance(i, bool) and i >= 0
                                     for i in v)  # fmt: skip
    return None if ok else "a list of scanline indices"


# The keys ``snn-deploy simulate`` writes (others, a real sensor's, are kept as they are).
_SENSOR_FIELDS = {
    "num_scanlines": _count,
    "num_columns": _count,
    "scanline_period_s": _positive,
    "scan_period_s": _positive,
    "h_rate_hz": _positive,
    "v_rate_hz": _positive,
    "h_fov_deg": _positive,
    "h_res_deg": _positive,
    "max_range_m": _positive,
    "mount_height_m": _positive,
    "range_noise_m": _non_negative,
    "dropout": _fraction,
    "v_fov_deg": _fov,
    "vertical_mode": lambda v: (
        None if v in ("non_resonant", "resonant") else "non_resonant or resonant"
    ),
    "emission_order": _order,
}


@dataclass(eq=False)
class Frame:
    """One scan: ``points`` (N, 4) float32 [x, y, z, r] in the LiDAR frame, its labels and calib.

    ``scanline`` (N,) int is each point's scanline in emission order and ``timestamp`` (N,)
    float64 its time in seconds from the start of the scan; both None without a side file.
    """

    frame_id: str
    points: np.ndarray
    objects: list[Object3D]
    calib: Calib
    scanline: np.ndarray | None = None
    timestamp: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.points.ndim != 2 or self.points.shape[1] != 4 or self.points.dtype != np.float32:
            raise ValueError(f"frame {self.frame_id}: points must be (N, 4) float32")
        n = len(self.points)
        for name in ("scanline", "timestamp"):
            arr = getattr(self, name)
            if arr is not None and arr.shape != (n,):
                raise ValueError(f"frame {self.frame_id}: {name} must have shape ({n},)")


def available_splits(root: str | os.PathLike) -> list[str]:
    """The splits a tree offers: ``all`` (its training/velodyne), each ``ImageSets/<name>.txt``
    and ``test`` where it has testing/velodyne."""
    root = Path(root)
    splits = ["all"] if (root / "training" / "velodyne").is_dir() else []
    if (root / SPLITS_DIR).is_dir():
        splits += sorted(p.stem for p in (root / SPLITS_DIR).glob("*.txt") if p.stem != "test")
    if (root / "testing" / "velodyne").is_dir():
        splits.append("test")
    return splits


class KittiDataset:
    """A KITTI object tree (real or simulated).

    ``split`` names ``ImageSets/<split>.txt``; ``"all"`` takes every .bin under
    ``training/velodyne``; ``"test"`` reads ``testing/`` (no labels).
    """

    def __init__(self, root: str | os.PathLike, split: str = "train") -> None:
        self.root = Path(root)
        self.split = split
        self.part = self.root / ("testing" if split == "test" else "training")
        velodyne = self.part / "velodyne"
        if not velodyne.is_dir():
            splits = available_splits(self.root)
            if split == "test" and splits:  # a tree, without the test part
                raise UserError(f"{self.root}: split 'test' reads {velodyne}, which this tree "
                                f"does not have; its splits: {', '.join(splits)}")  # fmt: skip
            raise UserError(f"{self.root}: not a KITTI object tree (no {velodyne})")
        if split == "all":
            self.frame_ids = sorted(p.stem for p in velodyne.glob("*.bin"))
        else:
            split_file = self.root / SPLITS_DIR / f"{split}.txt"
            if not split_file.exists():
                splits = ", ".join(available_splits(self.root))
                raise UserError(f"{split_file}: split file not found; this tree's splits: "
                                f"{splits}")  # fmt: skip
            text = read_text(split_file, "split file")
            self.frame_ids = [ln.strip() for ln in text.splitlines() if ln.strip()]
            for lineno, fid in enumerate(self.frame_ids, start=1):
                if not is_frame_id(fid):
                    raise UserError(
                        f"{split_file}: entry {lineno} {fid[:40]!r} is not a frame id (frame ids "
                        "are plain names of digits, e.g. 000042)"
                    )
        self.sensor = read_sensor_meta(self.root)

    def __len__(self) -> int:
        return len(self.frame_ids)

    def __iter__(self):
        return (self.load(fid) for fid in self.frame_ids)

    def velodyne_path(self, frame_id: str) -> Path:
        check_frame_id(frame_id, "frame")
        return self.part / "velodyne" / f"{frame_id}.bin"

    def label_path(self, frame_id: str) -> Path:
        check_frame_id(frame_id, "frame")
        return self.part / "label_2" / f"{frame_id}.txt"

    def calib_path(self, frame_id: str) -> Path:
        check_frame_id(frame_id, "frame")
        return self.part / "calib" / f"{frame_id}.txt"

    def scanline_path(self, frame_id: str) -> Path:
        check_frame_id(frame_id, "frame")
        return self.part / "scanline" / f"{frame_id}.npz"

    def load_points(self, frame_id: str) -> np.ndarray:
        path = self.velodyne_path(frame_id)
        if not path.exists():
            raise UserError(f"{path}: frame {frame_id} has no velodyne file")
        return read_velodyne(path)

    def load(self, frame_id: str) -> Frame:
        """Points, labels (empty for ``testing/``), calib and the optional scanline side file."""
        points = self.load_points(frame_id)
        label_path = self.label_path(frame_id)
        if label_path.exists():
            objects = parse_label_file(label_path)
        elif self.split == "test":
            objects = []
        else:
            raise UserError(f"{label_path}: frame {frame_id} has no label file")
        calib_path = self.calib_path(frame_id)
        if not calib_path.exists():
            raise UserError(f"{calib_path}: frame {frame_id} has no calib file")
        calib = read_calib(calib_path)
        scanline = timestamp = None
        side = self.scanline_path(frame_id)
        if side.exists():
            scanline, timestamp = read_scanline_file(side, len(points))
        return Frame(frame_id, points, objects, calib, scanline, timestamp)


def write_image_sets(root: str | os.PathLike, splits: dict[str, list[str]]) -> None:
    """Write ``ImageSets/<name>.txt`` for each split."""
    for name, ids in splits.items():
        _atomic_write_bytes(
            Path(root) / SPLITS_DIR / f"{name}.txt", "".join(f"{i}\n" for i in ids).encode()
        )


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    make_dirs(path.parent)
    atomic_write(path, data)
