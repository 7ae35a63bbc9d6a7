"""``open_deployment``: one way to open a DEPLOY for run, energy, eval and verify."""

from __future__ import annotations

import pytest

from snn_deploy.errors import UserError


def test_open_deployment_gives_what_the_work_needs(tiny_deploy, sim_data):
    from snn_deploy.runtime.session import open_deployment

    session = open_deployment(tiny_deploy, sim_data, split="all", score_threshold=0.25)
    dep = session.deployment
    assert session.encoding == dep.recipe.encoding  # the deployment's own recipe
    assert session.decode.classes == tuple(dep.recipe.model.classes)
    assert session.decode.top_k == dep.recipe.model.head.top_k
    assert session.decode.score_threshold == 0.25  # the override
    assert session.frame_ids(1) == [session.dataset.frame_ids[0]]
    dt, source = session.scanline_period
    assert source == "sensor.json scan_period_s"
    assert dt * dep.schedule.num_scanlines == pytest.approx(session.dataset.sensor["scan_period_s"])
    cloud = session.encode(session.dataset.load(session.frame_ids(1)[0]))
    assert dep.graded_input(cloud).shape == (*dep.input_shape, dep.schedule.num_steps)
    assert session.host.inputs and session.host is session.host  # opened once
    with pytest.raises(UserError, match="split file not found"):
        open_deployment(tiny_deploy, sim_data, split="nosuch").frame_ids(None)


def test_the_recipe_is_read_once_the_models_take_only_a_typed_one(tiny_deploy, tiny_recipe,
                                                                  tmp_path):  # fmt: skip
    """The decoder, the models and the dense reference take the ``Recipe`` the manifest's reading
    gave (or ``load_recipe``'s): a path or a dict, which each would validate again, is refused."""
    from snn_deploy.deploy import load_deployment
    from snn_deploy.models.checkpoint import build_model
    from snn_deploy.models.decode import DecodeConfig
    from snn_deploy.runtime.full_scan import FullScanReference

    recipe = load_deployment(tiny_deploy).recipe
    takers = {
        "DecodeConfig.from_recipe": DecodeConfig.from_recipe,
        "build_model": build_model,
        "FullScanReference": FullScanReference,
    }
    for name, take in takers.items():
        for untyped in (tiny_recipe, str(tiny_deploy / "recipe.yaml")):
            if name == "build_model" and isinstance(untyped, str):
                continue  # a recipe file: the user's entry point, read once by build_model
            with pytest.raises(TypeError, match=f"{name} takes a snn_deploy.recipe.Recipe"):
                take(untyped)
    assert DecodeConfig.from_recipe(recipe).classes == tuple(recipe.model.classes)
    import yaml

    from snn_deploy.recipe import load_recipe

    path = tmp_path / "r.yaml"  # a user's recipe file: build_model reads it once itself
    path.write_text(yaml.safe_dump(tiny_recipe))
    shapes = [{k: v.shape for k, v in build_model(r).state_dict().items()}
              for r in (str(path), path, load_recipe(path))]  # fmt: skip
    assert shapes[0] == shapes[1] == shapes[2] and shapes[0]
    dense = FullScanReference(recipe).model
    assert dense.architecture == "dense-reference"
    assert dense.config == recipe.with_architecture("dense-reference").model
    assert recipe.model.architecture == "spikecloudnet"  # the deployment's own is unchanged
