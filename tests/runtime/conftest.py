"""A tiny compiled deployment and two simulated frames, shared by the runtime tests.

SCNet_4^4 on a 32 x 32 grid (x 0-8 m, y -4..4 m, 0.25 m cells) with 8 scanlines of 0.5 m: its
BatchNorm is set so that the blocks spike on simulated scans; untrained otherwise (the runtime's
plumbing, not detection quality, is under test).
"""

from __future__ import annotations

import pytest
import torch

RECIPE = {
    "name": "runtime-tiny",
    "encoding": {
        "grid": {"x_range": [0.0, 8.0], "y_range": [-4.0, 4.0], "z_range": [-3.0, 1.0],
                 "dx": 0.25, "dy": 0.25},
        "encoding": "density",
        "dz": 0.5,
    },
    "model": {"num_blocks": 4, "channels": 4, "neck": "f2", "neck_channels": 4,
              "head": {"channels": 4}, "classes": ["Car", "Pedestrian"]},
}  # fmt: skip


def tiny_checkpoint(path):
    from snn_deploy.models.checkpoint import build_model, save_checkpoint
    from snn_deploy.recipe import load_recipe

    torch.manual_seed(0)
    model = build_model(load_recipe(RECIPE))
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for block in model.backbone.blocks:
            c = block.bn.num_features
            block.conv.weight.mul_(3.0)
            block.bn.running_var.copy_(0.5 + torch.rand(c, generator=g))
            block.bn.bias.copy_(0.6 + 0.3 * torch.randn(c, generator=g))
    model.eval()
    return save_checkpoint(path, model, RECIPE)


@pytest.fixture(scope="session")
def tiny_recipe():
    return RECIPE


@pytest.fixture(scope="session")
def sim_data(tmp_path_factory):
    from snn_deploy.data.simulator import simulate_dataset

    root = tmp_path_factory.mktemp("rt") / "sim"
    simulate_dataset(root, 2, seed=3)
    return root


@pytest.fixture(scope="session")
def tiny_deploy(tmp_path_factory):
    from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint

    base = tmp_path_factory.mktemp("rtdeploy")
    ckpt = tiny_checkpoint(base / "tiny.pt")
    out = base / "deploy"
    compile_checkpoint(str(ckpt), out, CompileOptions(target="loihi2", progress=False))
    return out
