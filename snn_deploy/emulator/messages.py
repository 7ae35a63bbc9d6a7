"""What passes between the layers of an emulated network, and the run's shared buffers.

A layer's process model (:mod:`.lif`, :mod:`.integer`) keeps its messages in the form its
kernels want: the LIF model spikes in the internal (B, f, x, y) channels-last layout (bool, or
float32 0/1 from the C kernel, with the spiking channels' bit masks for a following C
convolution), the integer model int32 / int64 values in Lava order. A :class:`Message` (one
step) or a :class:`Sequence` (a chunk of steps) carries either, with the largest ``|value|``
where known, and converts on demand, so any model can follow any other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from snn_deploy.emulator import native
from snn_deploy.emulator.synapse import FLOAT32_EXACT


def lava_view(t: torch.Tensor) -> torch.Tensor:
    """Internal (B, f, x, y) -> Lava (B, x, y, f); 1-D unchanged."""
    return t.permute(0, 2, 3, 1) if t.dim() == 4 else t


def internal_from_lava(t: torch.Tensor) -> torch.Tensor:
    """Lava (B, x, y, f) -> internal (B, f, x, y) in channels-last memory; (B, n) unchanged."""
    if t.dim() == 4:
        return t.permute(0, 3, 1, 2).contiguous(memory_format=torch.channels_last)
    return t


def abs_max(x: torch.Tensor) -> float:
    """max |x| of an integer or exact-float tensor (exact for int32's minimum too)."""
    if not x.numel():
        return 0.0
    lo, hi = torch.aminmax(x)
    return float(max(-int(lo), int(hi)))


def exact_float(x: torch.Tensor, x_max: float) -> torch.Tensor:
    """Integer values as the exact floats the LIF model's synapses take (float32 below 2**24)."""
    return x.to(torch.float32 if x_max < FLOAT32_EXACT else torch.float64)


@dataclass
class Message:
    """One step's output of a layer, (B, ...): ``value`` in Lava order (``lava_order``) or the
    internal layout; ``x_max`` >= max |value| (None: not known); ``masks``: the LIF C kernel's
    bit masks of the spiking channels, where it made them."""

    value: torch.Tensor
    lava_order: bool
    x_max: float | None
    masks: torch.Tensor | None = None

    def lava(self) -> torch.Tensor:
        return self.value if self.lava_order else lava_view(self.value)

    def internal(self) -> torch.Tensor:
        return internal_from_lava(self.value) if self.lava_order else self.value

    def bound(self) -> float:
        if self.x_max is None:
            self.x_max = abs_max(self.value)
        return self.x_max


def _bits(device: torch.device) -> torch.Tensor:
    return torch.arange(64, dtype=torch.int64, device=device)


def pack_masks(spikes: torch.Tensor) -> torch.Tensor:
    """(..., channels) nonzero -> (..., words) int64 bit masks, bit c % 64 of word c // 64."""
    channels = spikes.shape[-1]
    words = (channels + 63) // 64
    bits = torch.zeros((*spikes.shape[:-1], words * 64), dtype=torch.int64, device=spikes.device)
    bits[..., :channels] = spikes != 0
    # distinct powers of two: the sum is the bitwise or (bit 63 wraps to the sign, as wanted)
    return (bits.reshape(*spikes.shape[:-1], words, 64) << _bits(spikes.device)).sum(-1)


def unpack_masks(masks: torch.Tensor, channels: int) -> torch.Tensor:
    """Inverse of :func:`pack_masks`: (..., words) -> (..., channels) bool."""
    if masks.device.type == "cpu" and native.available():
        return native.masks_unpack(masks.contiguous(), channels)
    c = torch.arange(channels, device=masks.device)
    return ((masks.index_select(-1, c // 64) >> (c % 64)) & 1).bool()


@dataclass
class Sequence:
    """One layer's input over a chunk of ``steps`` steps for ``batch`` frames, held as spike
    masks (batch, steps, pixels, words), graded ``values`` (batch, steps, pixels, channels)
    int32, per-step internal-layout ``tensors``, the integer model's ``time_first`` outputs or
    the run's input (``time_last``), whichever the producer had; the other forms are made
    from it on demand (:meth:`spike_masks`, :meth:`frames`, :meth:`time_major`)."""

    lava_shape: tuple[int, ...]
    batch: int
    steps: int
    x_max: float
    masks: torch.Tensor | None = None
    values: torch.Tensor | None = None
    tensors: list[torch.Tensor] | None = None
    time_last: torch.Tensor | None = None  # (batch, *lava_shape, S) input spikes, bool ...
    columns: torch.Tensor | None = None  # ... of which these columns are the steps
    time_first: torch.Tensor | None = None  # (steps, batch, *lava_shape) integer values

    @property
    def pixels(self) -> int:
        return int(np.prod(self.lava_shape[:-1], dtype=np.int64))

    @property
    def channels(self) -> int:
        return self.lava_shape[-1]

    def _values(self) -> torch.Tensor | None:
        """``values`` (batch, steps, pixels, channels) int32, made from ``time_first`` once."""
        if self.values is None and self.time_first is not None:
            v = self.time_first.transpose(0, 1).reshape(self.batch, self.steps, self.pixels, -1)
            self.values = v.to(torch.int32).contiguous()
        return self.values

    def spike_masks(self) -> torch.Tensor:
        self._values()
        if self.masks is None:
            if self.values is not None:
                flat = self.values
            elif self.tensors is not None:
                flat = torch.stack([lava_view(t) for t in self.tensors], 1)
            else:
                picked = self.time_last.index_select(-1, self.columns)
                flat = torch.movedim(picked, -1, 1)
            flat = flat.reshape(self.batch, self.steps, self.pixels, self.channels)
            if flat.device.type == "cpu" and native.available():
                self.masks = native.masks_i32(flat.to(torch.int32).contiguous())
            else:
                self.masks = pack_masks(flat)
        return self.masks

    def binary(self) -> Sequence:
        """The chunk as binary spikes (every nonzero value a 1, as a binary synapse reads
        graded messages): its spike masks alone."""
        if self.values is None and self.time_first is None:
            return self  # spikes already
        return Sequence(self.lava_shape, self.batch, self.steps, 1.0, masks=self.spike_masks())

    def frames(self, k0: int, k1: int) -> torch.Tensor:
        """Steps [k0, k1) as one internal-layout batch of (k1 - k0) * batch frames, time-major
        (bool spikes, or exact floats for graded values)."""
        self._values()
        n = (k1 - k0) * self.batch
        if self.tensors is not None:
            return torch.cat(self.tensors[k0:k1], 0)
        if self.time_last is not None:
            picked = self.time_last.index_select(-1, self.columns[k0:k1])
            return internal_from_lava(torch.movedim(picked, -1, 0).reshape(n, *self.lava_shape))
        if self.values is not None:
            x = self.values[:, k0:k1].transpose(0, 1).reshape(n, *self.lava_shape)
            x = exact_float(x, self.x_max)
        else:
            m = self.masks[:, k0:k1].transpose(0, 1)
            x = unpack_masks(m, self.channels).reshape(n, *self.lava_shape)
        return internal_from_lava(x)

    @classmethod
    def from_time_major(cls, values: torch.Tensor, x_max: float | None) -> Sequence:
        """A chunk of an integer model's outputs (steps, B, *lava_shape) as graded values
        (``x_max``: max |value| if known), held as they are until a LIF layer reads them."""
        steps, batch, *shape = values.shape
        x_max = abs_max(values) if x_max is None else x_max
        return cls(tuple(shape), batch, steps, x_max, time_first=values)

    def time_major(self) -> torch.Tensor:
        """The chunk as (steps, B, *lava_shape) integer values (what the integer model reads)."""
        if self.time_first is not None:
            return self.time_first
        if self.values is not None:
            v = self.values.reshape(self.batch, self.steps, *self.lava_shape)
        elif self.tensors is not None:
            return torch.stack([lava_view(t) for t in self.tensors])
        elif self.time_last is not None:
            return torch.movedim(self.time_last.index_select(-1, self.columns), -1, 0)
        else:
            v = unpack_masks(self.masks, self.channels)
            v = v.reshape(self.batch, self.steps, *self.lava_shape)
        return v.transpose(0, 1)


class Workspaces:
    """Scratch tensors kept between chunks and runs, by name (a fresh allocation of several MB
    costs a page fault per 4 KiB, a large share of a short batched run); the engine's one
    buffer policy, shared by every layer's model. A name keeps the largest buffer it was asked
    for, so chunks of different lengths and layers of different shapes reuse one."""

    def __init__(self, device: torch.device):
        self.device = device
        self.tensors: dict[str, torch.Tensor] = {}

    def get(self, name: str, shape: tuple[int, ...], dtype: torch.dtype) -> torch.Tensor:
        """An uninitialised contiguous tensor of this shape and dtype: a view of the buffer
        ``name`` where that holds enough elements of the dtype, else a new, larger one."""
        return self._buffer(name, math.prod(shape), dtype, torch.empty).view(shape)

    def zeroed(self, name: str, need: int, dtype: torch.dtype) -> torch.Tensor:
        """A flat buffer of ``need`` elements that starts zero and that its user leaves zero."""
        return self._buffer(name, need, dtype, torch.zeros)

    def _buffer(self, name: str, need: int, dtype: torch.dtype, new) -> torch.Tensor:
        t = self.tensors.get(name)
        if t is None or t.numel() < need or t.dtype != dtype:
            t = self.tensors[name] = new(need, dtype=dtype, device=self.device)
        return t[:need]


@dataclass
class RunConfig:
    """How an emulator runs its layers (Lava's run configuration): the ``device``, the C
    kernels (``native``, CPU only), sigma-delta neurons in numpy int32 (``numpy_neurons``,
    without the C kernels), the process model of every layer (``model``: "auto" or
    "integer", :func:`snn_deploy.emulator.network.select_model`) and the shared
    :class:`Workspaces`."""

    device: torch.device
    native: bool
    numpy_neurons: bool
    model: str = "auto"
    workspaces: Workspaces = field(init=False)

    def __post_init__(self) -> None:
        self.workspaces = Workspaces(self.device)
