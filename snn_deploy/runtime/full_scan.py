"""Timing on this machine: the dense full-scan reference detector, and the dense single-step
update of a netx backbone (what a GPU/CPU runs per scanline, paper III-F1).

Dense compute does not depend on the weights, so an untrained reference (built from the
deployment's recipe with the model helper's classes) times the same as a trained one; its boxes
mean something only when a trained dense-reference checkpoint is given.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from snn_deploy.errors import UserError
from snn_deploy.models.checkpoint import build_model, load_checkpoint
from snn_deploy.models.decode import HEAD_OUTPUTS
from snn_deploy.recipe import load_recipe


def conv_macs(module, example) -> list[tuple[str, int]]:
    """MACs of every Conv2d / Linear of ``module`` for one forward of ``example``."""
    import torch
    from torch import nn

    found: list[tuple[str, int]] = []
    hooks = []
    for name, sub in module.named_modules():
        if isinstance(sub, nn.Conv2d):

            def hook(m, inp, out, name=name):
                k = m.kernel_size[0] * m.kernel_size[1] * m.in_channels // m.groups
                found.append((name, int(out.numel() // out.shape[0] * k)))

            hooks.append(sub.register_forward_hook(hook))
        elif isinstance(sub, nn.Linear):

            def hook_fc(m, inp, out, name=name):
                found.append((name, int(out.numel() // out.shape[0] * m.in_features)))

            hooks.append(sub.register_forward_hook(hook_fc))
    try:
        with torch.no_grad():
            module(*example) if isinstance(example, tuple) else module(example)
    finally:
        for h in hooks:
            h.remove()
    return found


def _recipe_for(recipe, architecture: str):
    """``recipe`` (a ``Recipe`` or its dict) with the model's architecture replaced."""
    typed = load_recipe(recipe)
    return typed.model_copy(
        update={"model": typed.model.model_copy(update={"architecture": architecture})}
    )


def timed_runs(fn, repeats: int, sync) -> list[float]:
    """Wall times (s) of ``repeats`` calls of ``fn`` after an untimed warm-up (allocator,
    kernels)."""
    fn()
    sync()
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        sync()
        runs.append(time.perf_counter() - t0)
    return runs


def _sync(device: str):
    import torch

    return torch.cuda.synchronize if device == "cuda" else (lambda: None)


@dataclass(frozen=True)
class DenseTiming:
    """Wall times (s) on this machine (fastest of the repeats, each repeat in ``*_runs_s``) and
    the MACs per layer."""

    backbone_s: float
    head_s: float
    backbone_macs: list[tuple[str, int]]
    device: str
    threads: int
    backbone_runs_s: tuple[float, ...] = ()
    head_runs_s: tuple[float, ...] = ()


def time_dense_netx_update(geometry, device: str = "cpu", repeats: int = 10) -> list[float]:
    """Wall times (s) of ``repeats`` dense, single-step updates of a netx network's layers on
    ``device`` after a warm-up: every conv / dense layer computed in full, then a leaky
    integrate-and-fire step (what a GPU or CPU runs per scanline; the weights do not change the
    time, so they are random)."""
    import torch
    from torch import nn

    gen = torch.Generator().manual_seed(0)
    layers = []
    for g in geometry:
        if g.kind == "conv":
            m = nn.Conv2d(g.in_shape[2], g.out_shape[2], g.kernel, g.stride, g.padding,
                          g.dilation, g.groups, bias=False)  # fmt: skip
        elif g.kind == "dense":
            m = nn.Linear(g.inputs, g.neurons, bias=False)
        else:
            m = nn.Identity()
        for p in m.parameters():
            p.data = torch.randn(p.shape, generator=gen) * 0.1
        layers.append((g, m.to(device).eval()))
    g0 = geometry[0]
    x0 = (torch.rand((1, *g0.in_shape), generator=gen) < 0.05).float().to(device)
    state = [None] * len(layers)

    def update():
        with torch.no_grad():
            x = x0
            for i, (g, m) in enumerate(layers):
                if g.kind == "conv":
                    cur = m(x.reshape(1, *g.in_shape).permute(0, 3, 1, 2))
                elif g.kind == "dense":
                    cur = m(x.reshape(1, -1))
                else:
                    cur = x.reshape(1, *g.in_shape).permute(0, 3, 1, 2)
                v = cur if state[i] is None else 0.5 * state[i] + cur
                s = (v > 1.0).float()
                state[i] = v * (1 - s)
                x = s.permute(0, 2, 3, 1) if s.dim() == 4 else s

    return timed_runs(update, repeats, _sync(device))


class FullScanReference:
    """The dense full-scan reference detector (``snn_deploy.models.dense_reference``): sum the
    scan's SpikeCloud over time, one dense backbone forward, then the host network."""

    def __init__(self, recipe, device: str = "cpu", checkpoint: str | None = None) -> None:
        import torch

        self.torch = torch
        self.device = device
        self.trained = checkpoint is not None
        if checkpoint is not None:
            model = load_checkpoint(checkpoint).model
            if getattr(model, "architecture", "") != "dense-reference":
                raise UserError(f"{checkpoint}: not a dense-reference checkpoint")
        else:
            with torch.random.fork_rng():  # seeded untrained weights: same counts every run
                torch.manual_seed(0)
                model = build_model(_recipe_for(recipe, "dense-reference"))
        self.model = model.to(device).eval()

    def run(self, cloud, repeats: int = 3) -> tuple[DenseTiming, dict, int]:
        """Times on one frame; returns (timing, head outputs as numpy, nonzero tap elements)."""
        torch = self.torch
        dense = torch.as_tensor(cloud.to_dense()[None], device=self.device)  # [1, T, C, X, Y]
        bev = dense.sum(1)
        sync = _sync(self.device)
        taps_holder = {}

        def backbone():
            with torch.no_grad():
                taps_holder["taps"] = self.model.backbone(bev)

        def head():
            with torch.no_grad():
                taps_holder["head"] = self.model.host(*taps_holder["taps"])

        bb_runs = timed_runs(backbone, repeats, sync)
        head_runs = timed_runs(head, repeats, sync)
        macs = conv_macs(self.model.backbone, bev)
        outputs = {
            k: v.cpu().numpy() for k, v in zip(HEAD_OUTPUTS, taps_holder["head"], strict=True)
        }
        nonzero = int(sum((t != 0).sum().item() for t in taps_holder["taps"]))
        timing = DenseTiming(min(bb_runs), min(head_runs), macs, self.device,
                             torch.get_num_threads(), tuple(bb_runs), tuple(head_runs))  # fmt: skip
        return timing, outputs, nonzero
