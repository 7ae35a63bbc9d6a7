"""``snn-deploy eval``: result directories, deployments (the ``run`` path), and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_runner import cli, perfect_results


def test_eval_results_of_perfect_detections_is_100(sim_data, tmp_path, capsys):
    res = perfect_results(sim_data, tmp_path / "perfect")
    code, out, err = cli(["eval", "--results", res, "--data", sim_data, "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert "AP_R40" in doc["metric"] and doc["region"] == "all"
    assert doc["small_sets"] == "devkit"  # the devkit caps n <= 40 objects at (n - 1) / 40
    for cls, per_metric in doc["ap"].items():
        for metric in ("bev", "3d"):
            for d, v in per_metric[metric].items():
                n = doc["ground_truth"][cls][d]
                assert v is None if n == 0 else v == pytest.approx(100 * min(n - 1, 40) / 40)
    assert doc["frames"] == "result files for 2 of 2 frames"
    code, out, err = cli(["eval", "--results", res, "--data", sim_data, "--json", "--small-sets",
                          "recall-positions"], capsys)  # fmt: skip
    assert code == 0, err
    doc = json.loads(out)
    for table in (doc["ap"], doc["ap_r11"]):
        for cls, per_metric in table.items():
            for metric in ("bev", "3d"):
                for d, v in per_metric[metric].items():
                    n = doc["ground_truth"][cls][d]
                    assert (v is None) == (n == 0) and (v is None or v == 100.0), (cls, d)


def test_eval_deploy_equals_scoring_the_files_run_writes(sim_data, tmp_path, capsys):
    # the packaged model (the tiny one detects nothing), compiled; two simulated frames
    dep = tmp_path / "dep"
    code, _, err = cli(["compile", "default", "--target", "loihi2", "-o", dep], capsys)
    assert code == 0, err
    code, _, err = cli(["run", dep, "--data", sim_data, "-o", tmp_path / "run", "--json"], capsys)
    assert code == 0, err
    code, out, err = cli(["eval", "--results", tmp_path / "run" / "data", "--data", sim_data,
                          "--json"], capsys)  # fmt: skip
    assert code == 0, err
    from_files = json.loads(out)
    code, out, err = cli(["eval", dep, "--data", sim_data, "--split", "all", "--json"], capsys)
    assert code == 0, err
    deployed = json.loads(out)
    assert "emulator" in deployed["source"]
    assert deployed["ap"]["car"]["bev"]["easy"] > 0  # it finds cars: the comparison means something
    assert deployed["ap"] == from_files["ap"] and deployed["ap_r11"] == from_files["ap_r11"]


def test_result_lines_keep_full_precision(tmp_path):
    from snn_deploy.data.calib import Calib
    from snn_deploy.data.labels import Object3D, parse_label_file, write_label_file

    calib = Calib.kitti_default()
    obj = Object3D.from_lidar_box(
        np.array([12.3456789, -1.23456789, -0.87654321, 3.912345, 1.61234, 1.51234, 0.3141592]),
        calib, score=0.123456789, cls_name="Car",
    )  # fmt: skip
    write_label_file(tmp_path / "r.txt", [obj])
    (back,) = parse_label_file(tmp_path / "r.txt")
    assert back.score == obj.score
    assert np.array_equal(back.location_cam, obj.location_cam)
    assert np.array_equal(back.bbox2d, obj.bbox2d) and back.rotation_y == obj.rotation_y


def test_eval_bad_input(sim_data, tmp_path, capsys):
    code, _, err = cli(["eval", "--results", tmp_path / "nope", "--data", sim_data], capsys)
    assert code == 1 and "results directory not found" in err
    res = tmp_path / "r"
    res.mkdir()
    (res / "000000.txt").write_text(
        "Car 0.00 0 1.02 868.07 187.39 1169.52 321.82 1.51 1.75 4.33 5.55 1.76 10.66 1.50\n"
    )
    code, _, err = cli(["eval", "--results", res, "--data", sim_data], capsys)
    assert code == 1 and "000000.txt:1" in err and "score" in err
    code, _, err = cli(["eval", "default", "--results", res, "--data", sim_data], capsys)
    assert code == 1 and "not both" in err
    code, _, err = cli(["eval", "--data", sim_data], capsys)
    assert code == 1 and "--results" in err
