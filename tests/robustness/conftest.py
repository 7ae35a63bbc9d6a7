"""Inputs shared by the robustness table: a 2-layer deployment, its checkpoint and recipe, a
resumable training checkpoint and two simulated frames (built once per session)."""

from __future__ import annotations

import pytest
import torch
import yaml

RECIPE = {
    "name": "robustness-2-layer",
    "encoding": {
        "grid": {"x_range": [0.0, 8.0], "y_range": [-4.0, 4.0], "z_range": [-3.0, 1.0],
                 "dx": 0.25, "dy": 0.25},
        "encoding": "density",
        "dz": 0.5,
    },
    "model": {"num_blocks": 2, "channels": 4, "neck": "f2", "neck_channels": 4,
              "head": {"channels": 4}, "classes": ["Car", "Pedestrian"]},
    "train": {"epochs": 1, "batch_size": 1, "num_frames": 1, "train_split": "train",
              "val_split": "val"},
}  # fmt: skip


@pytest.fixture(scope="session")
def inputs(tmp_path_factory):
    """Paths of the session's good inputs (never modified: each case damages a copy)."""
    from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint
    from snn_deploy.data.simulator import simulate_dataset
    from snn_deploy.models.checkpoint import build_model, save_checkpoint
    from snn_deploy.recipe import load_recipe
    from snn_deploy.training.trainer import train

    base = tmp_path_factory.mktemp("robust-inputs")
    data = base / "sim"
    simulate_dataset(data, 2, seed=3)
    recipe = base / "recipe.yaml"
    recipe.write_text(yaml.safe_dump(RECIPE))
    torch.manual_seed(0)
    model = build_model(load_recipe(RECIPE))
    with torch.no_grad():  # make the blocks spike on simulated scans
        for block in model.backbone.blocks:
            block.conv.weight.mul_(3.0)
            block.bn.bias.fill_(0.8)
    ckpt = save_checkpoint(base / "model.pt", model.eval(), RECIPE)
    deploy = base / "deploy"
    compile_checkpoint(str(ckpt), deploy, CompileOptions(target="loihi2", progress=False))
    trained = base / "trained.pt"
    train(str(recipe), data, trained, progress=False, evaluate_at_end=False, max_steps=1,
          log=lambda _m: None)  # fmt: skip
    return {"data": data, "recipe": recipe, "ckpt": ckpt, "deploy": deploy, "trained": trained}
