"""Checkpoint format: round trip, determinism, weights_only, and every kind of bad file."""

import argparse
import math

import pytest
import torch

from snn_deploy.errors import UserError
from snn_deploy.models.checkpoint import (
    FORMAT,
    build_model,
    load_checkpoint,
    resolve_checkpoint_path,
    save_checkpoint,
)
from snn_deploy.recipe import load_recipe

RECIPE = {
    "encoding": {"grid": {"x_range": [0, 16], "y_range": [-8, 8], "dx": 0.5, "dy": 0.5}, "dz": 1.0},
    "model": {"channels": 4, "neck_channels": 8, "head": {"channels": 8}},
}


@pytest.fixture()
def saved(tmp_path):
    torch.manual_seed(0)
    model = build_model(load_recipe(RECIPE))
    path = save_checkpoint(tmp_path / "m.pt", model, RECIPE, {"note": "test", "ap": 12.5})
    return path, model


def test_round_trip_restores_outputs(saved):
    path, model = saved
    ckpt = load_checkpoint(path)
    x = (torch.rand(1, 4, 1, 32, 32) < 0.2).float()
    model.eval()
    with torch.no_grad():
        a, b = model(x), ckpt.model(x)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert ckpt.metrics == {"note": "test", "ap": 12.5}
    assert ckpt.recipe == load_recipe(RECIPE)
    assert not ckpt.model.training


def test_plain_weights_only_dict(saved):
    path, _ = saved
    raw = torch.load(path, map_location="cpu", weights_only=True)
    assert raw["format"] == FORMAT and raw["format_version"] == 1
    assert set(raw) >= {"recipe", "state_dict", "metrics", "versions"}
    assert raw["recipe"]["model"]["channels"] == 4
    assert "torch" in raw["versions"]


def test_save_is_deterministic_and_independent_of_name(tmp_path, saved):
    path, model = saved
    other = save_checkpoint(tmp_path / "other-name.pt", model, RECIPE, {"note": "test", "ap": 12.5})
    assert path.read_bytes() == other.read_bytes()
    assert not list(tmp_path.glob(".*tmp"))


def test_default_name_resolves_to_package_asset():
    path = resolve_checkpoint_path("default")
    assert path.name == "default.pt" and path.parent.name == "assets"


def test_edge_is_the_edge_recipe_trained_and_shipped_without_its_optimiser_state():
    from snn_deploy.models.checkpoint import read_raw_checkpoint
    from snn_deploy.recipe import load_recipe, packaged_recipe

    path = resolve_checkpoint_path("edge")
    assert path.name == "edge.pt" and path.stat().st_size < 20e6
    ckpt = load_checkpoint("edge")
    recipe = load_recipe(packaged_recipe("edge"))
    assert ckpt.recipe.encoding == recipe.encoding and ckpt.recipe.model == recipe.model
    assert ckpt.recipe.train.lambda_reg == 0.5 and ckpt.metrics["epochs"] >= 1
    assert "train_state" not in read_raw_checkpoint("edge")[1]


def _bad(tmp_path, payload):
    path = tmp_path / "bad.pt"
    torch.save(payload, path)
    return path


def test_not_a_checkpoint(tmp_path):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"this is not a torch file")
    with pytest.raises(UserError, match="not a checkpoint"):
        load_checkpoint(junk)
    with pytest.raises(UserError, match="not found"):
        load_checkpoint(tmp_path / "missing.pt")


def test_bare_state_dict_and_other_format(tmp_path, saved):
    _, model = saved
    with pytest.raises(UserError, match="bare state_dict"):
        load_checkpoint(_bad(tmp_path, model.state_dict()))
    with pytest.raises(UserError, match="format 'resnet'"):
        load_checkpoint(_bad(tmp_path, {"format": "resnet", "state_dict": {}}))


def test_pickled_objects_refused(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"format": FORMAT, "obj": argparse.Namespace(x=1)}, path)
    with pytest.raises(UserError, match="pickled objects"):
        load_checkpoint(path)


def test_nan_weights_named(tmp_path, saved):
    path, _ = saved
    raw = torch.load(path, weights_only=True)
    raw["state_dict"]["backbone.blocks.1.conv.weight"][0, 0, 0, 0] = math.nan
    with pytest.raises(UserError, match="backbone.blocks.1.conv.weight"):
        load_checkpoint(_bad(tmp_path, raw))


def test_missing_and_misshapen_weights(tmp_path, saved):
    path, _ = saved
    raw = torch.load(path, weights_only=True)
    del raw["state_dict"]["host.head.branches.iou.1.bias"]
    with pytest.raises(UserError, match="missing host.head.branches.iou.1.bias"):
        load_checkpoint(_bad(tmp_path, raw))
    raw = torch.load(path, weights_only=True)
    raw["recipe"]["model"]["channels"] = 6  # another architecture than the weights
    with pytest.raises(UserError, match="shape"):
        load_checkpoint(_bad(tmp_path, raw))


def test_architecture_and_recipe_checked(tmp_path, saved):
    dense = build_model(load_recipe(RECIPE).with_architecture("dense-reference"))
    path = save_checkpoint(
        tmp_path / "dense.pt",
        dense,
        {**RECIPE, "model": {**RECIPE["model"], "architecture": "dense-reference"}},
    )
    with pytest.raises(UserError, match="dense-reference"):
        load_checkpoint(path)
    assert load_checkpoint(path, architecture=None).model.architecture == "dense-reference"
    path, _ = saved
    raw = torch.load(path, weights_only=True)
    raw["recipe"]["model"]["neckk"] = "f2"
    with pytest.raises(UserError, match="unknown key 'model.neckk'"):
        load_checkpoint(_bad(tmp_path, raw))
