"""Helpers of the compiler tests: a tiny SpikeCloudNet (N = 5, 8 channels, 16 x 12 grid, T = 6)
with trained-looking BatchNorm statistics, saved as a real checkpoint."""

from __future__ import annotations

import torch

TINY_RECIPE = {
    "name": "compiler-tiny",
    "encoding": {
        "grid": {
            "x_range": [0.0, 1.6],
            "y_range": [-0.6, 0.6],
            "z_range": [-1.0, 0.2],
            "dx": 0.1,
            "dy": 0.1,
        },
        "encoding": "density",
        "dz": 0.2,
    },
    "model": {
        "num_blocks": 5,
        "channels": 8,
        "neck": "f2",
        "neck_channels": 8,
        "head": {"channels": 8},
        "classes": ["Car"],
    },
}


def make_tiny_model(seed: int = 0, recipe: dict | None = None):
    """A SpikeCloudNet with random weights and BN statistics that make its blocks spike."""
    from snn_deploy.models.checkpoint import build_model
    from snn_deploy.recipe import load_recipe

    torch.manual_seed(seed)
    model = build_model(load_recipe(recipe or TINY_RECIPE))
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for i, block in enumerate(model.backbone.blocks):
            c = block.bn.num_features
            block.conv.weight.mul_(3.0)
            block.bn.running_mean.copy_(0.2 * torch.randn(c, generator=g))
            block.bn.running_var.copy_(0.5 + torch.rand(c, generator=g))
            block.bn.weight.copy_(1.0 + 0.3 * torch.randn(c, generator=g))
            block.bn.bias.copy_(0.8 + 0.3 * torch.randn(c, generator=g))
            block.plif.decay_logit.fill_(0.3 * (i - 2))
    model.eval()
    return model


def random_density(shape, seed: int = 0, rate: float = 0.25, max_count: int = 6) -> torch.Tensor:
    """Density-like payloads [B, T, C, X, Y]: sparse small point counts."""
    g = torch.Generator().manual_seed(seed)
    active = torch.rand(shape, generator=g) < rate
    counts = torch.randint(1, max_count + 1, shape, generator=g).float()
    return counts * active


def compile_graph(model=None, stage: str = "quantised", target: str = "loihi2"):
    """The IR of the tiny model up to ``stage``."""
    from snn_deploy.compiler.importer import import_model
    from snn_deploy.compiler.passes.fuse_bn import fuse_bn
    from snn_deploy.compiler.passes.map_neurons import map_neurons
    from snn_deploy.compiler.passes.quantise import quantise
    from snn_deploy.recipe import load_recipe
    from snn_deploy.targets import load_target

    g = import_model(model or make_tiny_model(), load_recipe(TINY_RECIPE))
    for done, step in (("imported", fuse_bn), ("fused", map_neurons)):
        if stage == done:
            return g
        g = step(g)
    return g if stage == "mapped" else quantise(g, load_target(target))
