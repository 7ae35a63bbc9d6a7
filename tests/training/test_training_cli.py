"""`snn-deploy train` / `snn-deploy eval` end to end, and their errors (exit 1, message)."""

import json

import pytest
import torch
import yaml
from training_fixtures import TINY_RECIPE

from snn_deploy.cli.main import main


def _run(argv, capsys):
    try:
        main(argv)
        code = 0
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture()
def recipe_file(tmp_path):
    p = tmp_path / "tiny.yaml"
    p.write_text(yaml.safe_dump(TINY_RECIPE))
    return p


def test_train_then_eval_json(tiny_kitti, tmp_path, recipe_file, capsys):
    torch.set_num_threads(1)
    ckpt = tmp_path / "m.pt"
    argv = ["train", "--recipe", str(recipe_file), "--data", str(tiny_kitti), "-o", str(ckpt)]
    code, _, err = _run(argv + ["--epochs", "1", "--threads", "1"], capsys)
    assert code == 0, err
    assert ckpt.exists() and "epoch 1/1" in err
    code, out, err = _run(["eval", str(ckpt), "--data", str(tiny_kitti), "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert "AP_R40" in doc["metric"]
    ap = doc["ap"]
    assert set(ap) == {"car", "pedestrian", "cyclist"}
    assert set(ap["car"]) == {"bev", "3d", "2d"}
    assert set(ap["car"]["bev"]) == {"easy", "moderate", "hard"}
    assert isinstance(ap["car"]["bev"]["moderate"], float)
    code, out, _ = _run(["eval", str(ckpt), "--data", str(tiny_kitti), "--split", "train"], capsys)
    assert code == 0 and "car" in out and "bev" in out


def test_eval_default_checkpoint(tiny_kitti, capsys):
    code, out, err = _run(["eval", "default", "--data", str(tiny_kitti), "--json"], capsys)
    assert code == 0, err
    assert "car" in json.loads(out)["ap"]


def test_bad_inputs_exit_1_with_message(tiny_kitti, tmp_path, recipe_file, capsys):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x00" * 64)
    code, _, err = _run(["eval", str(junk), "--data", str(tiny_kitti)], capsys)
    assert code == 1 and "error:" in err and "not a checkpoint" in err
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**TINY_RECIPE, "modle": {}}))
    argv = ["train", "--recipe", str(bad), "--data", str(tiny_kitti), "-o", str(tmp_path / "x")]
    code, _, err = _run(argv, capsys)
    assert code == 1 and "unknown key 'modle'" in err
    assert not (tmp_path / "x").exists()
    argv = ["train", "--recipe", str(recipe_file), "--data", str(tmp_path), "-o", "y.pt"]
    code, _, err = _run(argv, capsys)
    assert code == 1 and "not a KITTI object tree" in err
