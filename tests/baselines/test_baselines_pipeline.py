import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from snn_deploy.baselines.people_rfc import (
    PeopleRfcConfig,
    cpu_cost_from_report,
    format_table,
    load_frames,
    per_frame_cpu_ms,
    process_points,
    run_experiment,
    split_frames,
)
from snn_deploy.baselines.pointnet import PointNetConfig
from snn_deploy.cli.main import main
from snn_deploy.data.calib import Calib, write_calib
from snn_deploy.data.kitti import write_velodyne
from snn_deploy.data.labels import Object3D, write_label_file
from snn_deploy.errors import UserError

SMALL = dict(beams=32, azimuths=512)
FAST = PeopleRfcConfig(pointnet=PointNetConfig(num_points=32, epochs=3))


def _write_tree(root: Path, make_scene, frames: int, sensor: bool = True) -> Path:
    """A KITTI tree of synthetic scenes; without ``sensor.json`` it reads as real KITTI (the
    pipeline then keeps only the camera's view), so the objects are put in front."""
    calib = Calib.kitti_default()
    for i in range(frames):
        pts, boxes = make_scene(seed=i, num_people=5, num_tables=4, front_only=not sensor, **SMALL)
        fid = f"{i:06d}"
        write_velodyne(root / "training" / "velodyne" / f"{fid}.bin", pts)
        write_calib(root / "training" / "calib" / f"{fid}.txt", calib)
        objects = [Object3D.from_lidar_box(b, calib, cls_name="Pedestrian") for b in boxes]
        write_label_file(root / "training" / "label_2" / f"{fid}.txt", objects)
    if sensor:
        (root / "sensor.json").write_text(json.dumps({"num_scanlines": 32}))
    return root


def test_process_points_finds_every_person(scene_factory):
    pts, boxes = scene_factory(seed=5, num_people=6, num_tables=4, **SMALL)
    fs = process_points(pts, boxes, FAST, frame_id="x")
    assert fs.features.shape == (fs.num_segments, 75)
    assert fs.clouds.shape == (fs.num_segments, 32, 4)
    assert fs.counted.sum() == 6
    # Each person is exactly one segment, and tables/pillars are segments too.
    assert sorted(fs.instance[fs.instance >= 0].tolist()) == list(range(6))
    assert (fs.instance < 0).sum() >= 2
    assert set(fs.stage_ms) == {"ground_removal", "segmentation", "features", "pointnet_input"}
    again = process_points(pts, boxes, FAST, frame_id="x")
    assert np.array_equal(fs.features, again.features) and np.array_equal(fs.clouds, again.clouds)


def test_empty_frame_and_floor_only_frame_have_no_segments():
    empty = process_points(np.zeros((0, 4), np.float32), np.zeros((0, 7)), FAST)
    assert empty.num_segments == 0 and empty.features.shape == (0, 75)
    g = np.linspace(-5, 5, 60)
    fx, fy = np.meshgrid(g, g)
    floor = np.column_stack([fx.ravel(), fy.ravel(), np.full(fx.size, -1.7), np.full(fx.size, 0.2)])
    person = np.array([[2.0, 0.0, -0.8, 0.5, 0.5, 1.8, 0.0]])
    fs = process_points(floor, person, FAST)
    assert fs.num_segments == 0 and fs.num_ground == len(floor) and fs.counted.sum() == 0


def test_split_is_by_frame_and_seeded():
    train, test = split_frames(20, 0.2, seed=3)
    assert len(test) == 4 and len(train) == 16 and not set(train) & set(test)
    assert np.array_equal(split_frames(20, 0.2, seed=3)[1], test)
    assert len(split_frames(2, 0.2, seed=0)[1]) == 1


def test_experiment_on_synthetic_tree_and_cpu_cost(tmp_path, scene_factory):
    root = _write_tree(tmp_path / "syn", scene_factory, frames=6)
    frames = load_frames(root, FAST, progress=False)
    assert len(frames) == 6
    report = run_experiment(frames, ("rfc", "mlp", "pointnet"), runs=2, config=FAST, progress=False)
    for m in report["models"].values():
        assert {"precision", "recall", "f1", "support", "ms_per_frame", "train_s"} <= set(m)
        assert len(m["runs"]) == 2 and m["support"] > 0
        assert m["ms_per_frame"] > m["stages_ms"]["classification"] > 0
        assert m["cpu_ms_per_frame"] > 0 and m["train_cpu_s"] > 0
    assert report["models"]["rfc"]["f1"] > 0.9  # separable toy scenes
    assert report["num_frames"] == 6
    assert "Inference (ms)" in format_table(report)
    cost = cpu_cost_from_report(report, "rfc")
    assert abs(sum(cost.stages_ms.values()) - cost.ms_per_frame) < 1e-9 * cost.ms_per_frame
    assert abs(sum(cost.stages_cpu_ms.values()) - cost.cpu_ms_per_frame) < 1e-6
    assert set(cost.stages_ms) == {"ground_removal", "segmentation", "features", "classification"}
    assert cost.energy_mj(15.0) == 15.0 * cost.cpu_ms_per_frame
    assert cost.energy_mj(15.0, basis="wall") == 15.0 * cost.ms_per_frame
    measured = per_frame_cpu_ms(root, "rfc", config=FAST)
    assert measured.model == "rfc" and measured.num_frames == 6 and measured.ms_per_frame > 0
    # Same input, same features: the cached stages are deterministic.
    again = load_frames(root, FAST, progress=False)
    assert all(np.array_equal(a.features, b.features) for a, b in zip(frames, again, strict=True))


def test_single_class_training_split_is_a_user_error(scene_factory):
    pts, _ = scene_factory(seed=1, num_people=3, num_tables=3, **SMALL)
    frames = [process_points(pts, np.zeros((0, 7)), FAST, frame_id=f"f{i}") for i in range(3)]
    with pytest.raises(
        UserError, match=r"run 0: the training split \(frames .*\) has only non-person"
    ):
        run_experiment(frames, ("rfc",), runs=1, config=FAST, progress=False)


def test_cli_json_report_and_bad_inputs(tmp_path, scene_factory, capsys):
    root = _write_tree(tmp_path / "syn", scene_factory, frames=4, sensor=False)
    # A fifth frame with no points at all: warned about by name, its people count as missed.
    calib = Calib.kitti_default()
    write_velodyne(root / "training" / "velodyne" / "000004.bin", np.zeros((0, 4), np.float32))
    write_calib(root / "training" / "calib" / "000004.txt", calib)
    box = np.array([5.0, 0, -0.8, 0.6, 0.6, 1.8, 0])
    person = Object3D.from_lidar_box(box, calib, cls_name="Pedestrian")
    write_label_file(root / "training" / "label_2" / "000004.txt", [person])
    out = tmp_path / "r.json"
    main(["baseline", "people-rfc", "--data", str(root), "--json", "--runs", "1",
          "--models", "rfc", "--out", str(out)])  # fmt: skip
    captured = capsys.readouterr()
    printed = json.loads(captured.out)  # stdout is the JSON and nothing else
    assert "frame 000004" in captured.err and "no points left after ground removal" in captured.err
    assert printed == json.loads(out.read_text())
    assert set(printed["models"]) == {"rfc"} and printed["models"]["rfc"]["ms_per_frame"] > 0
    assert printed["num_frames"] == 5

    label = root / "training" / "label_2" / "000002.txt"
    label.write_text("Pedestrian 0 0 oops\n")
    with pytest.raises(SystemExit) as exc:
        main(["baseline", "people-rfc", "--data", str(root), "--models", "rfc"])
    assert exc.value.code == 1
    assert "000002.txt" in capsys.readouterr().err

    with pytest.raises(SystemExit) as exc:
        main(["baseline", "people-rfc", "--data", str(root), "--models", "svm"])
    assert exc.value.code == 1


def test_config_validation():
    with pytest.raises(ValueError, match="test_fraction"):
        PeopleRfcConfig(test_fraction=1.0)
    with pytest.raises(ValueError):
        replace(FAST, min_person_points=0)
