"""SpikeCloudNet: streaming spiking backbone + once-per-scan host network (paper Sec. III-D).

``x`` [B, T, C, X, Y] (a dense SpikeCloud, T scanlines) -> SCNet spikes at the two taps ->
spike sums over T -> ``host`` (bridge + neck + center head) -> the ``HEAD_OUTPUTS`` dict. The
backbone also runs one scanline at a time (``stream_step``) with the same result as the
multi-step forward, which is what a deployment does: update the backbone per scanline, add the
tap spikes to running sums, run the host once at the end of the scan.
"""

from __future__ import annotations

import torch
from torch import nn

from snn_deploy.models.backbone import SCNet
from snn_deploy.models.decode import HEAD_OUTPUTS, DecodeConfig, Detection, decode_head_outputs
from snn_deploy.models.host import HostNet
from snn_deploy.recipe import ModelConfig


class SpikeCloudNet(nn.Module):
    """Hybrid SNN-CNN detector.

    Args:
        config: the recipe's model section.
        in_channels: SpikeCloud encoding channels (``EncodingConfig.num_channels``).
        decode_config: where the head grid lies (from the recipe's encoding grid).

    Attributes:
        backbone: ``SCNet`` (PLIF conv blocks), the part that goes to Loihi 2.
        host: ``HostNet`` taking the two tap spike sums, returning the head tuple.
    """

    architecture = "spikecloudnet"

    def __init__(self, config: ModelConfig, in_channels: int, decode_config: DecodeConfig) -> None:
        super().__init__()
        if tuple(decode_config.classes) != tuple(config.classes):
            raise ValueError(
                f"decode classes {decode_config.classes} differ from model classes {config.classes}"
            )
        self.config = config
        self.decode_config = decode_config
        self.backbone = SCNet(
            in_channels,
            config.block_channels,
            init_decay=config.plif.init_decay,
            threshold=config.plif.threshold,
            surrogate_alpha=config.plif.surrogate_alpha,
        )
        self.host = HostNet(self.backbone.tap_channels, config)

    @property
    def in_channels(self) -> int:
        return self.backbone.in_channels

    def forward(
        self, x: torch.Tensor, return_spikes: bool = False
    ) -> dict[str, torch.Tensor] | tuple[dict[str, torch.Tensor], list[torch.Tensor]]:
        """``x`` [B, T, C, X, Y] -> dict of ``HEAD_OUTPUTS`` (and every block's spikes)."""
        taps, spikes = self.backbone(x, return_all=True)
        outputs = dict(zip(HEAD_OUTPUTS, self.host(taps[0].sum(1), taps[1].sum(1)), strict=True))
        return (outputs, spikes) if return_spikes else outputs

    def forward_streaming(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """Same as ``forward`` but the backbone runs one scanline at a time (``SCNet.step``)."""
        state = self.backbone.initial_state()
        sums: list[torch.Tensor] | None = None
        for t in range(x.shape[1]):
            taps, state = self.backbone.step(x[:, t], state)
            sums = (
                list(taps) if sums is None else [s + tap for s, tap in zip(sums, taps, strict=True)]
            )
        return dict(zip(HEAD_OUTPUTS, self.host(*sums), strict=True))

    def decode(
        self, head_outputs: dict[str, torch.Tensor], score_threshold: float | None = None
    ) -> list[list[Detection]]:
        """Head outputs -> one list of ``Detection`` per batch element."""
        return decode_head_outputs(head_outputs, self.decode_config, score_threshold)
