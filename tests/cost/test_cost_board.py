"""``energy DEPLOY`` prices the board the deployment was compiled for, unless told otherwise."""

from __future__ import annotations

import pytest
import torch

RECIPE = {
    "name": "board-tiny",
    "encoding": {
        "grid": {"x_range": [0.0, 4.0], "y_range": [-2.0, 2.0], "z_range": [-3.0, 1.0],
                 "dx": 0.25, "dy": 0.25},
        "encoding": "density",
        "dz": 0.5,
    },
    "model": {"num_blocks": 2, "channels": 4, "neck": "f2", "neck_channels": 4,
              "head": {"channels": 4}, "classes": ["Car", "Pedestrian"]},
}  # fmt: skip


@pytest.fixture(scope="module")
def board_deploy(tmp_path_factory):
    from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint
    from snn_deploy.data.simulator import simulate_dataset
    from snn_deploy.models.checkpoint import build_model, save_checkpoint
    from snn_deploy.recipe import load_recipe

    base = tmp_path_factory.mktemp("board")
    torch.manual_seed(0)
    ckpt = save_checkpoint(base / "tiny.pt", build_model(load_recipe(RECIPE)).eval(), RECIPE)
    out = base / "deploy"
    compile_checkpoint(str(ckpt), out, CompileOptions(target="oheo-gulch", progress=False))
    data = base / "sim"
    simulate_dataset(data, 1, seed=3)
    return out, data


def test_energy_of_a_deployment_prices_its_own_board(board_deploy):
    from snn_deploy.app.energy import deployment_report

    deploy, data = board_deploy
    doc = deployment_report(deploy, data, 1, progress=False)
    assert set(doc["targets"]) == {"oheo-gulch", "agx-orin-15w", "rtx2080", "cpu"}
    assert doc["network"]["board"] == "oheo-gulch"
    assert doc["layers_target"] == "oheo-gulch"
    # --target still decides, and says the core map is another board's
    doc = deployment_report(deploy, data, 1, ("kapoho-point",), progress=False)
    assert set(doc["targets"]) == {"kapoho-point"}
    assert any("compiled for oheo-gulch" in n for n in doc["targets"]["kapoho-point"]["notes"])
