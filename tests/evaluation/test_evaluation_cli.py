"""``snn-deploy eval`` and ``compile --data`` say what they scored: the split, frames and objects,
warnings on small sets, the devkit's rule unless a variant is named, and ``--score-threshold``
applied to a deployment too."""

from __future__ import annotations

import json

import pytest
from cli_runner import cli, perfect_results


@pytest.fixture(scope="module")
def sim10(tmp_path_factory):
    from snn_deploy.data.simulator import simulate_dataset

    root = tmp_path_factory.mktemp("ev") / "sim"
    simulate_dataset(root, 10, seed=7)  # val split: 2 of the 10 frames
    return root


@pytest.fixture
def deploy(default_deploy):  # the shared compiled default network (tests/conftest.py)
    return default_deploy


def _values(ap: dict) -> list[float]:
    return [v for c in ap.values() for m in c.values() for v in m.values() if v is not None]


def test_eval_deploy_applies_the_score_threshold(sim10, deploy, capsys):
    argv = ["eval", deploy, "--data", sim10, "--split", "all", "--frames", "2", "--json"]
    code, out, err = cli(argv, capsys)
    assert code == 0, err
    assert max(_values(json.loads(out)["ap"])) > 0  # it finds something: the check means something
    code, out, err = cli(argv + ["--score-threshold", "1.0"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["score_threshold"] == 1.0
    assert _values(doc["ap"]) and max(_values(doc["ap"])) == 0


def test_eval_deploy_says_it_scores_the_val_split(sim10, deploy, capsys):
    code, out, err = cli(["eval", deploy, "--data", sim10], capsys)
    assert code == 0, err
    assert (
        f"warning: no --split given: scoring the val split (2 of the 10 frames of {sim10})" in err
    )
    assert "warning: only 2 frames scored (fewer than 20)" in err
    assert "warning: fewer than 40 counted objects" in err
    assert "scored split val: 2 frames; objects counted (easy/moderate/hard): car " in out
    code, out, err = cli(["eval", deploy, "--data", sim10, "--split", "val", "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert "no --split" not in err and doc["split"] == "val" and doc["frames_scored"] == 2
    assert (
        set(doc["ground_truth"]) == {"car", "pedestrian", "cyclist"} and len(doc["warnings"]) == 2
    )


def test_eval_results_devkit_by_default_and_the_variant_named(sim10, tmp_path, capsys):
    res = perfect_results(sim10, tmp_path / "perfect")
    code, out, err = cli(["eval", "--results", res, "--data", sim10, "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["small_sets"] == "devkit" and doc["variants"] == [] and doc["frames_scored"] == 10
    assert "only 10 frames scored" in err
    # the devkit caps perfect detections of n <= 40 objects at (n - 1) / 40
    n = doc["ground_truth"]["car"]["easy"]
    assert n < 40 and doc["ap"]["car"]["bev"]["easy"] == pytest.approx(100 * (n - 1) / 40)
    code, out, err = cli(["eval", "--results", res, "--data", sim10, "--small-sets",
                          "recall-positions"], capsys)  # fmt: skip
    assert code == 0, err
    assert "KITTI AP (devkit rules with project variants, %)" in out
    assert "variant small_sets recall-positions" in out and "not the KITTI benchmark's AP" in out
    code, _, err = cli(["eval", "--results", res, "--data", sim10, "--score-threshold", "0.5"],
                       capsys)  # fmt: skip
    assert code == 1 and "--score-threshold applies to a model" in err


def test_compile_data_names_the_split_of_its_ap(sim10, tmp_path, capsys):
    out_dir = tmp_path / "d"
    code, out, err = cli(["compile", "default", "-o", out_dir, "--data", sim10, "--quiet"], capsys)
    assert code == 0, err
    line = next(ln for ln in out.splitlines() if ln.startswith("AP ("))
    assert "on split val, 2 frames; objects counted (easy/moderate/hard): car " in line
    assert "float " in line and "quantised " in line
    assert "warning: only 2 frames scored" in err
    scored = json.loads((out_dir / "manifest.json").read_text())["metrics"]["ap_scored"]
    assert scored["split"] == "val" and scored["frames"] == 2
    report = (out_dir / "report.md").read_text()
    assert "evaluated: split val, 2 frames; objects counted" in report
    assert "Warning: only 2 frames scored" in report
