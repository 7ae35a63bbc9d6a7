"""SCNet_C^N: the spiking convolutional backbone of SpikeCloudNet (paper Sec. III-D).

N blocks of ``conv 3x3 (no bias) -> BatchNorm -> PLIF``; blocks 0, 2, 4, ... have stride 2 ("every
second conv"), so block i has the cumulative stride ``2 ** (i // 2 + 1)``: for N = 5 that is
2, 2, 4, 4, 8 and for N = 7 it is 2, 2, 4, 4, 8, 8, 16. The backbone outputs the spikes of its last
two blocks, the two taps at strides {4, 8} (N = 5) or {8, 16} (N = 7).

Shapes: BEV tensors are ``[B, T, C, X, Y]`` (X along the LiDAR x axis, the first grid axis of the
SpikeCloud); a stride-2 block maps a size n to ``ceil(n / 2)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from snn_deploy.models.plif import PLIF


def block_strides(num_blocks: int) -> list[int]:
    """Per-block conv stride: 2 on blocks 0, 2, 4, ..., else 1."""
    return [2 if i % 2 == 0 else 1 for i in range(num_blocks)]


def cumulative_strides(num_blocks: int) -> list[int]:
    """Stride of each block's output relative to the input grid."""
    out, s = [], 1
    for stride in block_strides(num_blocks):
        s *= stride
        out.append(s)
    return out


def strided_size(n: int, stride: int) -> int:
    """Output size of a 3x3 conv with padding 1 and the given stride: ``ceil(n / stride)``."""
    return (n - 1) // stride + 1


class SpikingConvBlock(nn.Module):
    """``conv 3x3 (padding 1, no bias) -> BatchNorm2d -> PLIF``.

    Multi-step, conv and BN run on all time steps at once (``[B*T, C, X, Y]``, so BN statistics
    pool over time as in SpikingJelly's multi-step containers) and PLIF then runs over T.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        stride: int,
        init_decay: float = 0.5,
        threshold: float = 1.0,
        surrogate_alpha: float = 2.0,
    ) -> None:
        super().__init__()
        self.conv = nn.Conv2d(in_channels, out_channels, 3, stride=stride, padding=1, bias=False)
        self.bn = nn.BatchNorm2d(out_channels)
        self.plif = PLIF(init_decay, threshold, surrogate_alpha)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` [B, T, C_in, X, Y] -> spikes [B, T, C_out, X', Y']."""
        b, t = x.shape[:2]
        y = self.bn(self.conv(x.flatten(0, 1)))
        return self.plif(y.unflatten(0, (b, t)))

    def step(
        self, x: torch.Tensor, state: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One time step: ``x`` [B, C_in, X, Y] -> (spikes [B, C_out, X', Y'], new potential)."""
        return self.plif.step(self.bn(self.conv(x)), state)


class SCNet(nn.Module):
    """Spiking backbone SCNet_C^N.

    Args:
        in_channels: channels of the SpikeCloud encoding (1 for density).
        channels: output channels of each block (length N, N = 5 or 7 in the paper; any N >= 2).
        init_decay, threshold, surrogate_alpha: PLIF settings shared by all blocks.

    Attributes:
        blocks: the N ``SpikingConvBlock``s.
        tap_indices: the two blocks whose spikes leave the backbone (the last two).
        tap_strides: their cumulative strides, e.g. (4, 8) for N = 5.
    """

    def __init__(
        self,
        in_channels: int,
        channels: Sequence[int],
        init_decay: float = 0.5,
        threshold: float = 1.0,
        surrogate_alpha: float = 2.0,
    ) -> None:
        super().__init__()
        channels = [int(c) for c in channels]
        if len(channels) < 2:
            raise ValueError(f"SCNet needs at least 2 blocks, got channels={channels}")
        if in_channels < 1 or min(channels) < 1:
            raise ValueError(f"SCNet channels must be positive: in={in_channels}, {channels}")
        self.in_channels = int(in_channels)
        self.channels = channels
        strides = block_strides(len(channels))
        c_in = in_channels
        blocks = []
        for c_out, stride in zip(channels, strides, strict=True):
            blocks.append(
                SpikingConvBlock(c_in, c_out, stride, init_decay, threshold, surrogate_alpha)
            )
            c_in = c_out
        self.blocks = nn.ModuleList(blocks)
        n = len(channels)
        self.tap_indices: tuple[int, int] = (n - 2, n - 1)
        cum = cumulative_strides(n)
        self.tap_strides: tuple[int, int] = (cum[n - 2], cum[n - 1])

    @property
    def tap_channels(self) -> tuple[int, int]:
        """Channels of the two taps."""
        return self.channels[self.tap_indices[0]], self.channels[self.tap_indices[1]]

    def output_shapes(self, x_size: int, y_size: int) -> list[tuple[int, int, int]]:
        """``(C, X, Y)`` of every block's output for an input grid of ``x_size`` x ``y_size``."""
        shapes = []
        for c, stride in zip(self.channels, block_strides(len(self.channels)), strict=True):
            x_size, y_size = strided_size(x_size, stride), strided_size(y_size, stride)
            shapes.append((c, x_size, y_size))
        return shapes

    def forward(
        self, x: torch.Tensor, return_all: bool = False
    ) -> list[torch.Tensor] | tuple[list[torch.Tensor], list[torch.Tensor]]:
        """Multi-step: ``x`` [B, T, C, X, Y] -> the two tap spike tensors [B, T, C_i, X_i, Y_i].

        With ``return_all`` it returns ``(taps, all_block_spikes)`` (for the activity
        regulariser).
        """
        if x.dim() != 5:
            raise ValueError(f"SCNet expects [B, T, C, X, Y], got shape {tuple(x.shape)}")
        spikes = []
        for block in self.blocks:
            x = block(x)
            spikes.append(x)
        taps = [spikes[i] for i in self.tap_indices]
        return (taps, spikes) if return_all else taps

    def initial_state(self) -> list[torch.Tensor | None]:
        """The state of a fresh scan: no potential yet in any block (zeros)."""
        return [None] * len(self.blocks)

    def step(
        self, x_t: torch.Tensor, state: list[torch.Tensor | None] | None = None
    ) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """Single step (one scanline): ``x_t`` [B, C, X, Y] -> (tap spikes, new state).

        ``state`` is one membrane potential per block (None entries = zeros, as from
        ``initial_state``).
        """
        if x_t.dim() != 4:
            raise ValueError(f"SCNet.step expects [B, C, X, Y], got shape {tuple(x_t.shape)}")
        state = self.initial_state() if state is None else state
        new_state, spikes = [], []
        for block, v in zip(self.blocks, state, strict=True):
            x_t, v = block.step(x_t, v)
            spikes.append(x_t)
            new_state.append(v)
        return [spikes[i] for i in self.tap_indices], new_state
