"""KITTI tree reading: velodyne errors, splits, side files, sensor meta."""

from __future__ import annotations

import json

import numpy as np
import pytest

from snn_deploy.data.calib import Calib, write_calib
from snn_deploy.data.kitti import (
    KittiDataset,
    read_scanline_file,
    read_sensor_meta,
    read_velodyne,
    write_image_sets,
    write_scanline_file,
    write_velodyne,
)
from snn_deploy.data.labels import Object3D, write_label_file
from snn_deploy.errors import UserError


def _tree(root, n=3, side=True):
    rng = np.random.default_rng(1)
    ids = [f"{i:06d}" for i in range(n)]
    for fid in ids:
        pts = rng.uniform(-20, 20, (100 + int(fid), 4)).astype(np.float32)
        write_velodyne(root / "training" / "velodyne" / f"{fid}.bin", pts)
        box = np.array([10.0, 1.0, -0.9, 4.0, 1.7, 1.5, 0.3])
        write_label_file(
            root / "training" / "label_2" / f"{fid}.txt",
            [Object3D.from_lidar_box(box, Calib.kitti_default(), cls_name="Car")],
        )
        write_calib(root / "training" / "calib" / f"{fid}.txt", Calib.kitti_default())
        if side:
            write_scanline_file(
                root / "training" / "scanline" / f"{fid}.npz",
                np.arange(len(pts)) % 7,
                np.linspace(0, 0.1, len(pts)),
            )
    write_image_sets(root, {"train": ids[:-1], "val": ids[-1:]})
    return ids


def test_velodyne_round_trip_and_dtype(tmp_path):
    pts = np.random.default_rng(0).normal(size=(37, 4)).astype(np.float32)
    write_velodyne(tmp_path / "a.bin", pts)
    back = read_velodyne(tmp_path / "a.bin")
    assert back.dtype == np.float32 and back.shape == (37, 4) and np.array_equal(back, pts)
    assert (tmp_path / "a.bin").stat().st_size == 37 * 16


def test_truncated_velodyne_names_the_file(tmp_path):
    pts = np.zeros((10, 4), np.float32)
    path = tmp_path / "000123.bin"
    path.write_bytes(pts.tobytes()[:150])
    with pytest.raises(UserError, match=r"000123\.bin.*150 bytes is not a multiple of 16"):
        read_velodyne(path)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_velodyne_names_the_file(tmp_path, bad):
    pts = np.zeros((10, 4), np.float32)
    pts[4, 2] = bad
    path = tmp_path / "000007.bin"
    path.write_bytes(pts.tobytes())
    with pytest.raises(UserError, match=r"000007\.bin: 1 point with NaN or infinite.*point 4"):
        read_velodyne(path)


def test_dataset_splits_and_frames(tmp_path):
    ids = _tree(tmp_path)
    train = KittiDataset(tmp_path, "train")
    assert train.frame_ids == ids[:-1] and len(train) == 2
    assert KittiDataset(tmp_path, "val").frame_ids == ids[-1:]
    assert KittiDataset(tmp_path, "all").frame_ids == ids
    frame = train.load("000001")
    assert frame.points.shape == (101, 4) and frame.points.dtype == np.float32
    assert [o.cls for o in frame.objects] == ["Car"]
    assert frame.scanline.dtype.kind == "i" and frame.scanline.shape == (101,)
    assert frame.timestamp.dtype == np.float64
    assert np.allclose(frame.objects[0].to_lidar_box(frame.calib)[:3], [10.0, 1.0, -0.9], atol=0.01)
    assert train.sensor is None  # a real KITTI tree has no sensor.json
    with pytest.raises(UserError, match="split file not found"):
        KittiDataset(tmp_path, "test_missing")


def test_real_kitti_tree_without_side_files(tmp_path):
    _tree(tmp_path, side=False)
    frame = KittiDataset(tmp_path, "train").load("000000")
    assert frame.scanline is None and frame.timestamp is None


def test_side_file_must_match_points(tmp_path):
    _tree(tmp_path)
    side = tmp_path / "training" / "scanline" / "000000.npz"
    write_scanline_file(side, np.zeros(5), np.zeros(5))
    with pytest.raises(UserError, match=r"000000\.npz.*100 points"):
        KittiDataset(tmp_path, "all").load("000000")


def test_scanline_file_is_byte_deterministic(tmp_path):
    s, t = np.arange(1000) % 13, np.linspace(0, 0.1, 1000)
    write_scanline_file(tmp_path / "a.npz", s, t)
    write_scanline_file(tmp_path / "b.npz", s, t)
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    back_s, back_t = read_scanline_file(tmp_path / "a.npz", 1000)
    assert np.array_equal(back_s, s) and np.array_equal(back_t, t)


def test_missing_frame_and_bad_sensor_meta(tmp_path):
    _tree(tmp_path)
    ds = KittiDataset(tmp_path, "all")
    with pytest.raises(UserError, match=r"000099\.bin"):
        ds.load("000099")
    (tmp_path / "sensor.json").write_text("{not json")
    with pytest.raises(UserError, match="sensor.json"):
        read_sensor_meta(tmp_path)
    (tmp_path / "sensor.json").write_text(json.dumps({"num_scanlines": 100}))
    assert read_sensor_meta(tmp_path)["num_scanlines"] == 100
