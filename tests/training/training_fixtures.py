"""A tiny KITTI tree for the training tests: cars as point-sampled box surfaces over a flat
ground, labels through the data package's writers (independent of the simulator's speed)."""

from __future__ import annotations

import numpy as np

from snn_deploy.data.calib import Calib, write_calib
from snn_deploy.data.kitti import write_image_sets, write_velodyne
from snn_deploy.data.labels import Object3D, write_label_file

TINY_RECIPE = {
    "name": "test-tiny",
    "encoding": {
        "grid": {
            "x_range": [0, 24],
            "y_range": [-12, 12],
            "z_range": [-2, 1],
            "dx": 0.5,
            "dy": 0.5,
        },
        "dz": 0.5,
    },
    "model": {"channels": 4, "neck_channels": 8, "head": {"channels": 8}},
    "train": {"epochs": 2, "batch_size": 2, "lr": 0.003, "seed": 3},
}


def _car_points(box: np.ndarray, rng: np.random.Generator, n: int = 300) -> np.ndarray:
    x, y, z, l, w, h, yaw = box
    u = rng.uniform(-0.5, 0.5, (n, 3)) * (l, w, h)
    face = rng.integers(0, 3, n)  # push each point onto one of the faces
    u[face == 0, 0] = np.sign(u[face == 0, 0]) * l / 2
    u[face == 1, 1] = np.sign(u[face == 1, 1]) * w / 2
    u[face == 2, 2] = h / 2
    c, s = np.cos(yaw), np.sin(yaw)
    px = x + c * u[:, 0] - s * u[:, 1]
    py = y + s * u[:, 0] + c * u[:, 1]
    return np.stack([px, py, z + u[:, 2], np.full(n, 0.5)], axis=1)


def write_tiny_kitti(root, num_frames: int = 6, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    calib = Calib.kitti_default()
    ids = [f"{i:06d}" for i in range(num_frames)]
    for fid in ids:
        boxes = []
        for _ in range(int(rng.integers(1, 4))):
            boxes.append(
                np.array(
                    [
                        rng.uniform(6, 20),
                        rng.uniform(-8, 8),
                        -0.95,
                        4.0,
                        1.7,
                        1.5,
                        rng.uniform(-np.pi, np.pi),
                    ]
                )
            )
        ground = np.stack(
            [
                rng.uniform(0, 24, 400),
                rng.uniform(-12, 12, 400),
                np.full(400, -1.7),
                np.full(400, 0.1),
            ],
            axis=1,
        )
        points = np.concatenate([ground] + [_car_points(b, rng) for b in boxes]).astype(np.float32)
        write_velodyne(root / "training" / "velodyne" / f"{fid}.bin", points)
        write_calib(root / "training" / "calib" / f"{fid}.txt", calib)
        objects = [Object3D.from_lidar_box(b, calib, cls_name="Car") for b in boxes]
        write_label_file(root / "training" / "label_2" / f"{fid}.txt", objects)
    write_image_sets(root, {"train": ids[: num_frames - 2], "val": ids[num_frames - 2 :]})
