"""Where each layer's neurons sit: neuro cores, chips and mesh positions.

A core holds a box of one layer's neurons: ``x[0] <= x < x[1]``, ``y[0] <= y < y[1]``,
``f[0] <= c < f[1]`` in the layer's (x, y, c) netx order (a dense layer of n neurons is treated as
(1, 1, n)). The boxes of a layer tile it without gaps or overlaps. The compiler's partitioner
(``snn_deploy.compiler.partition``) cuts every layer into a regular grid of such tiles and writes
the result into ``manifest.json``; ``CoreSlices.from_partition`` unfolds that typed ``CoreMap``.
An input layer may have no cores at all: its encoders run in an input adapter off the chip and
its messages enter the chip over a link (``CoreSlices.adapter``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from snn_deploy.compiler.partition import CoreMap, partition
from snn_deploy.compiler.resources import tile_boxes
from snn_deploy.errors import UserError
from snn_deploy.netx import LayerGeometry
from snn_deploy.netx.geometry import box


@dataclass(frozen=True)
class CoreSlice:
    """One core: the neuron box ``x``, ``y``, ``f`` (half-open ranges) of one layer, on chip
    ``chip`` at mesh ``position`` (row, column)."""

    core: int
    chip: int
    position: tuple[int, int]
    x: tuple[int, int]
    y: tuple[int, int]
    f: tuple[int, int]

    def __post_init__(self) -> None:
        for name in ("x", "y", "f"):
            lo, hi = getattr(self, name)
            if not 0 <= lo < hi:
                raise ValueError(f"core {self.core}: empty or negative range {name}={lo, hi}")
        if self.chip < 0 or min(self.position) < 0:
            raise ValueError(f"core {self.core}: negative chip or mesh position")

    @property
    def neurons(self) -> int:
        return (self.x[1] - self.x[0]) * (self.y[1] - self.y[0]) * (self.f[1] - self.f[0])

    @property
    def xy(self) -> tuple[slice, slice]:
        return slice(*self.x), slice(*self.y)


@dataclass(frozen=True)
class CoreSlices:
    """Per layer (netx layer index), the cores holding its neurons: the partitioner's
    :class:`~snn_deploy.compiler.partition.CoreMap` (the one placement) unfolded into neuron
    boxes, so the cost model can count work per core."""

    layers: tuple[tuple[CoreSlice, ...], ...]
    # per layer, the bits the partitioner stores per weight (its ``stored_bits``); empty or None
    # where not given (the cost model then derives them)
    stored_bits: tuple[int | None, ...] = ()

    def layer_stored_bits(self, layer: int) -> int | None:
        return self.stored_bits[layer] if layer < len(self.stored_bits) else None

    def adapter(self, layer: int) -> bool:
        """Whether layer ``layer`` sits on no core (an input layer fed through an adapter)."""
        return not self.layers[layer]

    def validate(self, geometry: Sequence[LayerGeometry]) -> None:
        """Raise ``UserError`` unless each layer's boxes tile exactly its neurons (an input
        layer may instead have no cores: it runs in an input adapter)."""
        if len(self.layers) != len(geometry):
            raise UserError(f"core map has {len(self.layers)} layers, the network {len(geometry)}")
        for g, cores in zip(geometry, self.layers, strict=True):
            if not cores and g.kind == "input":
                continue
            if not cores:
                raise UserError(f"core map: layer {g.name} has no cores")
            shape = box(g.out_shape)
            for c in cores:
                if c.x[1] > shape[0] or c.y[1] > shape[1] or c.f[1] > shape[2]:
                    raise UserError(f"core map: layer {g.name} core {c.core} lies outside {shape}")
            cover = np.zeros(shape, np.int32)
            for c in cores:
                cover[c.x[0] : c.x[1], c.y[0] : c.y[1], c.f[0] : c.f[1]] += 1
            if cover.max() > 1:
                raise UserError(f"core map: layer {g.name} has neurons on two cores")
            if cover.min() == 0:
                missing = int((cover == 0).sum())
                raise UserError(f"core map: layer {g.name}: {missing} neurons are on no core")

    def allocated(self, layer: int) -> int:
        """Compartments allocated on each core of a layer: its tile, the largest box (a core
        at the layer's edge holds fewer real neurons but the same allocation; Intel's profiler
        counts a neuron update for every allocated compartment, padding included)."""
        return max((c.neurons for c in self.layers[layer]), default=0)

    @property
    def num_cores(self) -> int:
        return sum(len(c) for c in self.layers)

    @property
    def num_chips(self) -> int:
        return len({c.chip for cores in self.layers for c in cores})

    @property
    def first_chip(self) -> int:
        """The chip of the lowest-numbered core (where an adapter's messages enter)."""
        return min(c.chip for cores in self.layers for c in cores)

    def owner(self, layer: int, shape: Sequence[int]) -> np.ndarray:
        """Index into ``layers[layer]`` of the core holding each neuron, shaped (x, y, c)."""
        out = np.empty(box(shape), dtype=np.int32)
        for k, c in enumerate(self.layers[layer]):
            out[c.x[0] : c.x[1], c.y[0] : c.y[1], c.f[0] : c.f[1]] = k
        return out

    @classmethod
    def from_partition(cls, core_map: CoreMap, geometry: Sequence[LayerGeometry]) -> CoreSlices:
        """From the partitioner's :class:`~snn_deploy.compiler.partition.CoreMap` (typed: per
        layer a ``tile`` (tx, ty, tf), one ``(chip, row, col)`` position per tile, tiles in the
        order of :func:`~snn_deploy.compiler.resources.tile_boxes`, and ``stored_bits``)."""
        if len(core_map.layers) != len(geometry):
            n = len(core_map.layers)
            raise UserError(f"core map has {n} layers, the network {len(geometry)}")
        layers, core, bits = [], 0, []
        for g, placement in zip(geometry, core_map.layers, strict=True):
            bits.append(placement.stored_bits)
            positions = placement.positions
            if not positions:
                if g.kind != "input":
                    raise UserError(f"core map: layer {g.name} ({g.kind}) is on no neuro core")
                layers.append(())  # an input adapter off the chip
                continue
            boxes = tile_boxes(box(g.out_shape), placement.tile)
            if len(boxes) != len(positions):
                raise UserError(
                    f"core map: layer {g.name} has {len(boxes)} tiles but "
                    f"{len(positions)} positions"
                )
            cores = []
            for (rx, ry, rf), (chip, row, col) in zip(boxes, positions, strict=True):
                cores.append(CoreSlice(core, chip, (row, col), rx, ry, rf))
                core += 1
            layers.append(tuple(cores))
        cmap = cls(tuple(layers), tuple(bits))
        cmap.validate(geometry)
        return cmap

    @classmethod
    def place(cls, geometry: Sequence[LayerGeometry], target) -> CoreSlices:
        """Place layers with the compiler's partitioner (``snn_deploy.compiler.partition``:
        this module has no placement of its own)."""
        from dataclasses import replace

        layers = [replace(g, weight_bits=target.bits.weight) for g in geometry]
        return cls.from_partition(partition(layers, target), geometry)
