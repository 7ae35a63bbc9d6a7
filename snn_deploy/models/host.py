"""The host half of SpikeCloudNet: SNN-ANN bridge, neck and center head (run once per scan).

Input: the two tap SPIKE SUMS (spikes summed over the scan's T scanlines), ``fine`` at the finer
tap stride (4 for N = 5) and ``coarse`` at twice that stride. Output: the six head tensors of
``snn_deploy.models.decode.HEAD_OUTPUTS`` at the fine stride, as a tuple in that order (so that
``torch.onnx.export`` gives them those names and onnxruntime returns them in that order).

- bridge: a ``conv 3x3 -> BN -> ReLU`` on each spike-sum map (Sec. III-D).
- neck (PillarNet-style):
  ``none``  head on the fine bridge features alone;
  ``f1``    one feature scale: two conv blocks on the coarse features, then a stride-2
            transposed conv up to the fine grid;
  ``f2``    two feature scales: the ``f1`` path, concatenated with a conv block on the fine
            features, fused by one more conv block.
- head (CenterPoint): a shared conv block, then one ``conv block -> conv 1x1`` branch per output.
"""

from __future__ import annotations

import torch
from torch import nn

from snn_deploy.models.decode import HEAD_OUTPUTS, REGRESSION_CHANNELS
from snn_deploy.recipe import ModelConfig

HEATMAP_PRIOR_BIAS = -2.19
"""Initial heatmap logit, sigmoid(-2.19) ~ 0.1 (CenterNet), so focal loss starts stable."""


def conv_bn_relu(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    """``conv 3x3 (padding 1, no bias) -> BatchNorm2d -> ReLU``."""
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class Bridge(nn.Module):
    """SNN-ANN bridge: a conv block on each tap's spike sums."""

    def __init__(self, tap_channels: tuple[int, int], out_channels: int, neck: str) -> None:
        super().__init__()
        self.fine = conv_bn_relu(tap_channels[0], out_channels)
        # without a neck that reads it, a coarse bridge would be dead weight
        self.coarse = conv_bn_relu(tap_channels[1], out_channels) if neck != "none" else None

    def forward(
        self, fine: torch.Tensor, coarse: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        return self.fine(fine), (self.coarse(coarse) if self.coarse is not None else None)


class Neck(nn.Module):
    """Multi-scale neck ``none`` / ``f1`` / ``f2`` (see the module docstring)."""

    def __init__(self, kind: str, channels: int) -> None:
        super().__init__()
        if kind not in ("none", "f1", "f2"):
            raise ValueError(f"neck must be none, f1 or f2, got {kind!r}")
        self.kind = kind
        self.out_channels = channels
        if kind == "none":
            return
        self.coarse = nn.Sequential(
            conv_bn_relu(channels, channels), conv_bn_relu(channels, channels)
        )
        self.up = nn.Sequential(
            nn.ConvTranspose2d(channels, channels, 2, stride=2, bias=False),
            nn.BatchNorm2d(channels),
            nn.ReLU(inplace=True),
        )
        if kind == "f2":
            self.fine = conv_bn_relu(channels, channels)
            self.fuse = conv_bn_relu(2 * channels, channels)

    def forward(self, fine: torch.Tensor, coarse: torch.Tensor | None) -> torch.Tensor:
        if self.kind == "none":
            return fine
        h, w = fine.shape[-2:]
        # ceil-strided grids: the upsampled coarse map is at least as large as the fine one
        up = self.up(self.coarse(coarse))[..., :h, :w]
        if self.kind == "f1":
            return up
        return self.fuse(torch.cat([self.fine(fine), up], dim=1))


class CenterHead(nn.Module):
    """CenterPoint-style head: shared conv block, one branch per output of ``HEAD_OUTPUTS``."""

    def __init__(self, in_channels: int, channels: int, num_classes: int) -> None:
        super().__init__()
        self.shared = conv_bn_relu(in_channels, channels)
        out_channels = {"heatmap": num_classes, **REGRESSION_CHANNELS}
        self.branches = nn.ModuleDict()
        for name in HEAD_OUTPUTS:
            final = nn.Conv2d(channels, out_channels[name], 1, bias=True)
            if name == "heatmap":
                nn.init.constant_(final.bias, HEATMAP_PRIOR_BIAS)
            else:
                nn.init.zeros_(final.bias)
            self.branches[name] = nn.Sequential(conv_bn_relu(channels, channels), final)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        x = self.shared(x)
        return tuple(self.branches[name](x) for name in HEAD_OUTPUTS)


class HostNet(nn.Module):
    """Bridge + neck + head: ``(fine_sums, coarse_sums) -> HEAD_OUTPUTS`` tuple."""

    def __init__(self, tap_channels: tuple[int, int], config: ModelConfig) -> None:
        super().__init__()
        self.bridge = Bridge(tap_channels, config.neck_channels, config.neck)
        self.neck = Neck(config.neck, config.neck_channels)
        self.head = CenterHead(config.neck_channels, config.head.channels, len(config.classes))

    def forward(self, fine: torch.Tensor, coarse: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """``fine`` [B, C_a, X_a, Y_a], ``coarse`` [B, C_b, X_b, Y_b] spike sums."""
        f, c = self.bridge(fine, coarse)
        return self.head(self.neck(f, c))
