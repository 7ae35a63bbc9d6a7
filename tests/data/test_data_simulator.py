"""The MEMS LiDAR simulator: geometry, scanner timing, determinism, KITTI output, CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from snn_deploy.cli.main import main
from snn_deploy.data.calib import Calib
from snn_deploy.data.kitti import KittiDataset, read_sensor_meta
from snn_deploy.data.simulator import ScannerConfig, simulate_dataset
from snn_deploy.data.simulator.geometry import ray_box, ray_cylinder, ray_ellipsoid, ray_plane
from snn_deploy.data.simulator.scanner import Ground, cast_scan
from snn_deploy.data.simulator.scenes import NEAR_REACH_M, SCENES
from snn_deploy.encoding.scanlines import resonant_order
from snn_deploy.errors import UserError


def _dirs(*vecs):
    d = np.array(vecs, dtype=np.float64)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_ray_primitives_hit_at_the_right_distance():
    d = _dirs([1, 0, 0], [0, 1, 0], [1, 0.02, 0])
    t = ray_box(d, np.array([10.0, 0, 0]), np.array([2.0, 2.0, 2.0]), 0.0)
    assert t[0] == pytest.approx(9.0) and math.isinf(t[1])
    t_rot = ray_box(d[:1], np.array([10.0, 0, 0]), np.array([2.0, 2.0, 2.0]), math.pi / 4)
    assert t_rot[0] == pytest.approx(10.0 - math.sqrt(2))
    t = ray_cylinder(d, np.array([10.0, 0.0]), (-1.0, 1.0), (0.5, 0.25), math.pi / 2)
    assert t[0] == pytest.approx(9.75)  # yaw 90 deg: the 0.25 semi-axis faces the sensor
    t = ray_ellipsoid(d, np.array([5.0, 0, 0]), np.array([1.0, 1.0, 1.0]), 0.0)
    assert t[0] == pytest.approx(4.0) and math.isinf(t[1])
    down = _dirs([1, 0, -1])
    assert ray_plane(down, np.array([0, 0, 1.0]), -1.7)[0] == pytest.approx(1.7 * math.sqrt(2))
    assert math.isinf(ray_plane(d[:1], np.array([0, 0, 1.0]), -1.7)[0])


def test_scanner_validates_rates():
    with pytest.raises(ValueError, match="h_rate_hz"):
        ScannerConfig(h_rate_hz=3000)
    with pytest.raises(ValueError, match="v_rate_hz"):
        ScannerConfig(v_rate_hz=5)
    with pytest.raises(ValueError, match="num_scanlines"):
        ScannerConfig(h_rate_hz=500, v_rate_hz=10, num_scanlines=60)


@pytest.mark.parametrize("mode", ["non_resonant", "resonant"])
def test_scan_timing_follows_the_mirror(mode):
    sc = ScannerConfig(vertical_mode=mode, num_scanlines=40, h_rate_hz=800, v_rate_hz=20)
    scan = cast_scan(sc, Ground(1.7), [], 0, np.random.default_rng(0))
    # Points come in emission order; times lie in the scan and grow with the scanline index.
    assert np.all(np.diff(scan.scanline) >= 0) and np.all(np.diff(scan.timestamp) > 0)
    assert scan.timestamp.max() < sc.num_scanlines * sc.scanline_period_s
    assert np.array_equal(np.floor(scan.timestamp / sc.scanline_period_s + 1e-6), scan.scanline)
    # The elevation of each line follows the mirror order: line k is at row order[k].
    order = sc.emission_order()
    if mode == "resonant":
        assert np.array_equal(order, resonant_order(40))
    el = np.arctan2(scan.points[:, 2], np.hypot(scan.points[:, 0], scan.points[:, 1]))
    rows = sc.elevations()
    for k in np.unique(scan.scanline)[:5]:
        mean_el = el[scan.scanline == k].mean()
        assert abs(mean_el - rows[order[k]]) < 0.01


def test_labels_enclose_their_points_and_occlusion_is_counted():
    sc = ScannerConfig()
    rng = np.random.default_rng([5, 0])
    world = SCENES["urban"](rng, sc.mount_height_m)
    scan = cast_scan(sc, world.ground, world.primitives, len(world.objects), rng)
    assert 20_000 < len(scan.points) < 60_000
    assert np.all(scan.visible_hits <= scan.unoccluded_hits)
    inside, total = 0, 0
    for i, obj in enumerate(world.objects):
        pts = scan.points[scan.owner == i, :3].astype(np.float64)
        x, y, z, l, w, h, yaw = obj.box
        d = pts - [x, y, z]
        lx = math.cos(yaw) * d[:, 0] + math.sin(yaw) * d[:, 1]
        ly = -math.sin(yaw) * d[:, 0] + math.cos(yaw) * d[:, 1]
        m = 0.1  # range noise
        inside += int(
            np.sum((abs(lx) <= l / 2 + m) & (abs(ly) <= w / 2 + m) & (abs(d[:, 2]) <= h / 2 + m))
        )
        total += len(pts)
    assert total > 500 and inside / total > 0.99


def _tree_bytes(root):
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def test_same_seed_same_bytes_other_seed_differs(tmp_path):
    simulate_dataset(tmp_path / "a", 2, seed=11)
    simulate_dataset(tmp_path / "b", 2, seed=11)
    simulate_dataset(tmp_path / "c", 2, seed=12)
    a, b, c = (_tree_bytes(tmp_path / n) for n in "abc")
    assert a == b
    bins = [k for k in a if k.endswith(".bin")]
    assert len(bins) == 2 and all(a[k] != c[k] for k in bins)
    assert a["training/velodyne/000000.bin"] != a["training/velodyne/000001.bin"]


def test_simulated_tree_reads_as_kitti(tmp_path):
    root = tmp_path / "sim"
    simulate_dataset(root, 3, seed=3)
    assert KittiDataset(root, "train").frame_ids == ["000000", "000001"]
    assert KittiDataset(root, "val").frame_ids == ["000002"]
    meta = read_sensor_meta(root)
    assert meta["num_scanlines"] == 100 and meta["scanline_period_s"] == pytest.approx(1e-3)
    for line in (root / "training/label_2/000000.txt").read_text().splitlines():
        assert len(line.split()) == 15
    frame = KittiDataset(root, "all").load("000001")
    assert frame.scanline.max() < meta["num_scanlines"]
    cars = [o for o in frame.objects if o.cls == "Car"]
    assert cars and any(o.difficulty == 0 for o in cars)
    calib = Calib.kitti_default()
    assert all(np.allclose(frame.calib.P2, calib.P2) for _ in [0])
    # Most cars inside the small training range.
    xs = [o.to_lidar_box(frame.calib)[:2] for o in cars]
    assert any(0 < x < 40 and abs(y) < 20 for x, y in xs)


def _beyond_reach(world) -> list:
    """Road users further along the road than ``NEAR_REACH_M`` (or nearer than 1.5 m): the road
    heading is within +-0.3 rad, so a distance u along it gives x cos(0.3) <= u + sin(0.3) |y|."""
    c, s = math.cos(0.3), math.sin(0.3)
    return [
        o.box[:2]
        for o in world.objects
        if not (
            1.5 - s * abs(o.box[1]) <= o.box[0] * c
            and o.box[0] * c <= NEAR_REACH_M + s * abs(o.box[1])
        )
    ]


def test_urban_near_keeps_every_road_user_within_reach():
    near = [SCENES["urban-near"](np.random.default_rng([s, 0]), 1.7) for s in range(12)]
    far = [SCENES["urban"](np.random.default_rng([s, 0]), 1.7) for s in range(12)]
    assert all(not _beyond_reach(w) for w in near)
    assert sum(len(_beyond_reach(w)) for w in far) > 12 * 5  # the default street reaches 72 m
    cls = {o.cls for w in near for o in w.objects}
    assert cls == {"Car", "Pedestrian", "Cyclist"}
    in_grid = [
        sum(0 <= o.box[0] <= 10 and abs(o.box[1]) <= 5 for w in scenes for o in w.objects)
        for scenes in (near, far)
    ]
    assert in_grid[0] > 2 * in_grid[1]  # what the edge grid sees, per frame


def test_crowd_scene_labels_people_only():
    rng = np.random.default_rng([3, 0])
    world = SCENES["crowd"](rng, 1.7)
    assert {o.cls for o in world.objects} == {"Pedestrian"}
    assert len(world.objects) >= 8


def test_refuses_non_empty_output_without_force(tmp_path):
    root = tmp_path / "sim"
    simulate_dataset(root, 1, seed=0)
    before = _tree_bytes(root)
    with pytest.raises(UserError, match="not empty.*--force"):
        simulate_dataset(root, 1, seed=1)
    assert _tree_bytes(root) == before
    simulate_dataset(root, 1, seed=1, force=True)
    assert _tree_bytes(root) != before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp dirs left


def test_cli_simulate_and_encode(tmp_path, capsys):
    root = tmp_path / "sim"
    main(["simulate", "-o", str(root), "--frames", "1", "--seed", "4", "--scene", "crowd"])
    assert "wrote 1 crowd frame to" in capsys.readouterr().out
    main(["encode", str(root), "--frame", "000000", "--json", "--plot", str(tmp_path / "p.png")])
    out = json.loads(capsys.readouterr().out)
    for key in ("num_points", "num_scanlines", "events_per_scanline", "m_sensor_full_bytes",
                "m_sensor_scanline_bytes", "encode_ms", "num_dropped"):  # fmt: skip
        assert key in out
    assert out["num_scanlines"] == 20 and len(out["events_per_scanline"]) == 20
    assert out["m_sensor_full_bytes"] == 196 * out["num_points"] / 8
    assert (tmp_path / "p.png").stat().st_size > 1000
    main(["encode", str(root), "--frame", "000000", "--json", "--mode", "sensor"])
    assert json.loads(capsys.readouterr().out)["num_scanlines"] == 100

    bin_path = root / "training/velodyne/000000.bin"
    bin_path.write_bytes(bin_path.read_bytes()[:1000])
    with pytest.raises(SystemExit) as exc:
        main(["encode", str(root), "--frame", "000000", "--json"])
    assert exc.value.code == 1
    captured = capsys.readouterr()
    assert "000000.bin" in captured.err and captured.out == ""
