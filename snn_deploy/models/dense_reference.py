"""Dense full-scan reference detector (PillarNet-like BEV CNN), beside SpikeCloudNet.

It sees the whole scan at once: the SpikeCloud summed over its T scanlines (the full-scan BEV
grid), then N ``conv 3x3 -> BN -> ReLU`` blocks with the same channels and strides as SCNet
(stride 2 on blocks 0, 2, 4, ...), the same two taps, and the same host network (bridge, neck,
center head) and decoding. Same input tensor, same head outputs: the two detectors train, evaluate
and time on identical data.
"""

from __future__ import annotations

import torch
from torch import nn

from snn_deploy.models.backbone import block_strides, cumulative_strides
from snn_deploy.models.decode import HEAD_OUTPUTS, DecodeConfig, Detection, decode_head_outputs
from snn_deploy.models.host import HostNet, conv_bn_relu
from snn_deploy.recipe import ModelConfig


class DenseBEVBackbone(nn.Module):
    """Non-spiking BEV CNN with SCNet's block layout; ``forward`` returns the two tap maps."""

    def __init__(self, in_channels: int, channels: list[int]) -> None:
        super().__init__()
        self.in_channels = int(in_channels)
        self.channels = [int(c) for c in channels]
        c_in, blocks = in_channels, []
        for c_out, stride in zip(self.channels, block_strides(len(self.channels)), strict=True):
            blocks.append(conv_bn_relu(c_in, c_out, stride))
            c_in = c_out
        self.blocks = nn.ModuleList(blocks)
        n = len(self.channels)
        self.tap_indices: tuple[int, int] = (n - 2, n - 1)
        cum = cumulative_strides(n)
        self.tap_strides: tuple[int, int] = (cum[n - 2], cum[n - 1])

    @property
    def tap_channels(self) -> tuple[int, int]:
        return self.channels[self.tap_indices[0]], self.channels[self.tap_indices[1]]

    def forward(self, bev: torch.Tensor) -> list[torch.Tensor]:
        """``bev`` [B, C, X, Y] -> the two tap feature maps."""
        feats = []
        for block in self.blocks:
            bev = block(bev)
            feats.append(bev)
        return [feats[i] for i in self.tap_indices]


class DenseReference(nn.Module):
    """Full-scan detector: ``x`` [B, T, C, X, Y] -> sum over T -> BEV CNN -> host -> heads."""

    architecture = "dense-reference"

    def __init__(self, config: ModelConfig, in_channels: int, decode_config: DecodeConfig) -> None:
        super().__init__()
        self.config = config
        self.decode_config = decode_config
        self.backbone = DenseBEVBackbone(in_channels, config.block_channels)
        self.host = HostNet(self.backbone.tap_channels, config)

    @property
    def in_channels(self) -> int:
        return self.backbone.in_channels

    def forward(
        self, x: torch.Tensor, return_spikes: bool = False
    ) -> dict[str, torch.Tensor] | tuple[dict[str, torch.Tensor], list[torch.Tensor]]:
        """Same signature as ``SpikeCloudNet.forward``; there are no spikes (empty list)."""
        taps = self.backbone(x.sum(1))
        outputs = dict(zip(HEAD_OUTPUTS, self.host(*taps), strict=True))
        return (outputs, []) if return_spikes else outputs

    def decode(
        self, head_outputs: dict[str, torch.Tensor], score_threshold: float | None = None
    ) -> list[list[Detection]]:
        return decode_head_outputs(head_outputs, self.decode_config, score_threshold)
