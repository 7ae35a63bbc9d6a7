"""What one tile of a layer puts on a Loihi 2 core: the registers of Intel's compiler log.

Intel's compiler reports, per core, ``AxonIn``, ``NeuronGr``, ``Neurons``, ``Synapses`` (SynMem
words), ``AxonMap`` and ``AxonMem``; its limits are in the target's ``core`` section. A tile is
``tx x ty x tf`` output neurons of one layer (netx (x, y, f) order) and one core holds one tile
(one neuron group)::

    AxonIn    input layer: 1 (its bias drives it); conv: 1 per source layer (a conv core
              decodes each arriving spike's (x, y, c) itself: compressed connectivity);
              dense: one entry per input neuron
    Neurons   tx * ty * tf
    Synapses  conv:  rows x ceil(tf' * bits.weight / synmem_word_bits), one row per kernel tap
                     and input channel of the groups the tile touches, tf' = its output channels
                     per group: the kernel slice of the tile's channels, stored once
              dense: inputs x ceil(tf * dense_synapse_bits / synmem_word_bits): a row of
                     (weight, neuron index) per input
              input: 0
    AxonMap   one entry per output (x, y) position when the next layer is a conv (its channels
              share the entry), one per neuron when it is dense or the output
    AxonMem   conv destination: the extra destination cores of each position (a position whose
              spikes reach k cores costs k - 1 words); otherwise 0

The AxonMap and AxonMem columns depend on the next layer's tiling, so they are computed after
every layer has its tile (``axon_registers``) and checked then.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# (attribute, column in Intel's log, limit field of CoreSpec)
REGISTERS = (
    ("axon_in", "AxonIn", "max_axon_in"),
    ("neuron_groups", "NeuronGr", None),
    ("neurons", "Neurons", "max_neurons"),
    ("synapses", "Synapses", "synmem_words"),
    ("axon_map", "AxonMap", "max_axon_map"),
    ("axon_mem", "AxonMem", "max_axon_mem"),
)


@dataclass(frozen=True)
class CoreRegisters:
    """One core's register use (the largest over a layer's tiles)."""

    axon_in: int
    neuron_groups: int
    neurons: int
    synapses: int
    axon_map: int = 0
    axon_mem: int = 0

    def as_dict(self) -> dict[str, int]:
        return {col: int(getattr(self, attr)) for attr, col, _ in REGISTERS}


def over_limits(regs: CoreRegisters, core) -> dict[str, tuple[int, int]]:
    """The registers over their limit: column -> (use, limit)."""
    out = {}
    for attr, col, limit in REGISTERS:
        if limit is not None and getattr(regs, attr) > getattr(core, limit):
            out[col] = (int(getattr(regs, attr)), int(getattr(core, limit)))
    return out


def describe(excess: dict[str, tuple[int, int]]) -> str:
    return "; ".join(f"{col} {use} > {lim}" for col, (use, lim) in excess.items())


def tile_registers(layer, tile: tuple[int, int, int], core) -> CoreRegisters:
    """AxonIn, NeuronGr, Neurons and Synapses of one ``(tx, ty, tf)`` tile of ``layer``."""
    tx, ty, tf = tile
    neurons = tx * ty * tf
    word = core.synmem_word_bits
    if layer.kind == "conv":
        per_group_out = layer.shape[2] // layer.groups
        groups_hit = min(layer.groups, math.ceil(tf / per_group_out))
        rows = layer.kernel[0] * layer.kernel[1] * (layer.in_shape[2] // layer.groups) * groups_hit
        synapses = rows * math.ceil(min(tf, per_group_out) * layer.weight_bits / word)
        axon_in = 1
    elif layer.kind == "dense":
        synapses = layer.input_neurons * math.ceil(tf * core.dense_synapse_bits / word)
        axon_in = layer.input_neurons
    else:
        synapses, axon_in = 0, 1
    return CoreRegisters(axon_in=axon_in, neuron_groups=1, neurons=neurons, synapses=synapses)


def _ranges(n: int, t: int) -> list[tuple[int, int]]:
    return [(i, min(n, i + t)) for i in range(0, n, t)]


def _reach(n_src: int, dst_ranges, stride: int, pad: int, kernel: int, dil: int) -> np.ndarray:
    """Per source coordinate: how many destination tiles (along one axis) read it."""
    reach = np.zeros(n_src, np.int64)
    for lo, hi in dst_ranges:
        a = max(0, lo * stride - pad)
        b = min(n_src - 1, (hi - 1) * stride - pad + (kernel - 1) * dil)
        if a <= b:
            reach[a : b + 1] += 1
    return reach


def axon_registers(src, src_tile, dst, dst_tile) -> tuple[int, int]:
    """(AxonMap, AxonMem) of the busiest core of ``src`` given the next layer ``dst`` (None:
    the network's output); see the module docstring."""
    tx, ty, tf = src_tile
    if dst is None or dst.kind != "conv":
        return tx * ty * tf, 0
    rx = _reach(src.shape[0], _ranges(dst.shape[0], dst_tile[0]), dst.stride[0],
                dst.padding[0], dst.kernel[0], dst.dilation[0])  # fmt: skip
    ry = _reach(src.shape[1], _ranges(dst.shape[1], dst_tile[1]), dst.stride[1],
                dst.padding[1], dst.kernel[1], dst.dilation[1])  # fmt: skip
    f_tiles = math.ceil(dst.shape[2] / dst_tile[2])
    reached = rx[:, None] * ry[None, :] * f_tiles  # destination cores per source position
    extra = np.maximum(reached - 1, 0)
    worst = 0
    for x0, x1 in _ranges(src.shape[0], tx):
        for y0, y1 in _ranges(src.shape[1], ty):
            worst = max(worst, int(extra[x0:x1, y0:y1].sum()))
    return tx * ty, worst
