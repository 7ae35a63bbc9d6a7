"""Recipes: the shipped YAML files validate; unknown keys and wrong types are named."""

from pathlib import Path

import pytest

from snn_deploy.errors import UserError
from snn_deploy.recipe import load_recipe

RECIPES = Path(__file__).resolve().parents[2] / "recipes"


@pytest.mark.parametrize("name", ["kitti", "jrdb", "edge", "synthetic-tiny"])
def test_shipped_recipes_load(name):
    r = load_recipe(RECIPES / f"{name}.yaml")
    assert r.name == name
    assert r.model.num_blocks in (5, 7)
    assert r.to_dict()["encoding"]["grid"]["dx"] == r.encoding.grid.dx


def test_kitti_recipe_is_the_paper_configuration():
    r = load_recipe(RECIPES / "kitti.yaml")
    g = r.encoding.grid
    assert (g.x_range, g.y_range, g.z_range) == ((0.0, 70.4), (-40.0, 40.0), (-3.0, 1.0))
    assert (g.dx, g.dy, r.encoding.dz) == (0.075, 0.075, 0.2)
    assert (r.encoding.encoding, r.encoding.mode) == ("density", "non_resonant")
    assert (r.model.num_blocks, r.model.channels, r.model.neck) == (5, 128, "f2")


def test_tiny_recipe_fits_lava_and_the_size_budget():
    r = load_recipe(RECIPES / "synthetic-tiny.yaml")
    assert max(r.encoding.grid.shape) <= 160
    assert max(r.model.block_channels) <= 32


def test_unknown_key_is_named(tmp_path):
    p = tmp_path / "r.yaml"
    p.write_text("model:\n  channels: 8\ntrain:\n  loss_weights:\n    clss: 1.0\n")
    with pytest.raises(UserError, match=r"unknown key 'train.loss_weights.clss'") as e:
        load_recipe(p)
    assert str(p) in str(e.value)


def test_wrong_type_is_named():
    with pytest.raises(UserError, match=r"'train.epochs'"):
        load_recipe({"train": {"epochs": "many"}})
    with pytest.raises(UserError, match=r"'model.neck'"):
        load_recipe({"model": {"neck": "f3"}})
    with pytest.raises(UserError, match=r"'encoding.grid.dx'"):
        load_recipe({"encoding": {"grid": {"dx": -1}}})


def test_bad_files(tmp_path):
    with pytest.raises(UserError, match="cannot read"):
        load_recipe(tmp_path / "none.yaml")
    p = tmp_path / "list.yaml"
    p.write_text("- 1\n- 2\n")
    with pytest.raises(UserError, match="mapping"):
        load_recipe(p)
    p.write_text("model: [unclosed\n")
    with pytest.raises(UserError, match="not valid YAML"):
        load_recipe(p)


def test_channels_list_must_match_blocks():
    with pytest.raises(UserError, match="num_blocks"):
        load_recipe({"model": {"num_blocks": 5, "channels": [8, 8]}})
    assert load_recipe({"model": {"num_blocks": 2, "channels": [4, 8]}}).model.block_channels == [
        4,
        8,
    ]
