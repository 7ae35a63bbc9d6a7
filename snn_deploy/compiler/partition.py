"""Pass 5: place every layer's neurons and synapses on neuro cores (``partition``).

``partition(layers, target) -> CoreMap`` is a pure function of layer geometries and the target's
figures; it does not know where the layers came from (the compiler's IR or any lava-dl netx file,
see ``snn_deploy.compiler.netx_layers``).

**Core model** (every number from ``targets/<name>.yaml``). A layer is cut into tiles of
``tx x ty x tf`` output neurons (netx (x, y, f) order); one tile is one core, which must hold::

    neurons          tx * ty * tf                                  <= core.max_neurons
    fan-in axons     input neurons of the tile's receptive field    <= core.max_fan_in_axons
    fan-out axons    one per neuron (a lower bound: at least one)   <= core.max_fan_out_axons
    memory           neurons * core.neuron_state_bytes
                   + synapse bytes
                   + fan-in axons * core.axon_in_bytes
                   + fan-out axons * core.axon_out_bytes            <= core.memory_bytes

Synapse bytes: a conv tile stores its kernel slice once, ``kx*ky*(C_in/groups)*tf`` weights
(Loihi 2 shares convolution weights, ``core.conv_weight_sharing``; without sharing every neuron's
``fan_in`` weights), a dense tile ``tf * fan_in`` weights, at ``weight_bits`` each; an input
layer has none.

**Search.** Fewest cores first: for every channel split ``tf`` and row split ``ty`` the widest
feasible ``tx`` is found by bisection (every load grows with the tile), and the tiling with the
fewest cores wins; ties go to whole channels, then whole rows (column tiles talk to neighbours
only, which keeps hops short). **Placement**: cores are taken in layer order along a snake
(boustrophedon) path over each chip's mesh, ``chip.usable_neuro_cores`` per chip, then the next
chip, so consecutive tiles and layers sit next to each other. A network that needs more cores
than ``chip.max_chips`` chips hold, or a layer of which not even one neuron fits a core, is a
``UserError`` that says what overflows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from snn_deploy.errors import UserError

KINDS = ("input", "conv", "dense")


@dataclass(frozen=True)
class LayerGeometry:
    """One layer as the partitioner sees it (netx order).

    ``shape``: output ``(x, y, f)`` (dense: ``(1, 1, n)``); ``in_shape``: what its synapses
    receive (None for an input layer); ``kernel``/``stride``/``padding``/``dilation`` in (x, y).
    """

    name: str
    kind: str
    shape: tuple[int, int, int]
    in_shape: tuple[int, int, int] | None = None
    kernel: tuple[int, int] = (1, 1)
    stride: tuple[int, int] = (1, 1)
    padding: tuple[int, int] = (0, 0)
    dilation: tuple[int, int] = (1, 1)
    groups: int = 1
    weight_bits: int = 8

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"layer {self.name}: kind must be one of {KINDS}, got {self.kind!r}")
        if len(self.shape) != 3 or min(self.shape) < 1:
            raise ValueError(f"layer {self.name}: shape must be (x, y, f) >= 1, got {self.shape}")
        if self.kind != "input" and (self.in_shape is None or min(self.in_shape) < 1):
            raise ValueError(f"layer {self.name}: a {self.kind} layer needs its input shape")
        if self.kind == "conv" and self.in_shape[2] % self.groups:
            raise ValueError(
                f"layer {self.name}: {self.in_shape[2]} channels, {self.groups} groups"
            )

    @property
    def neurons(self) -> int:
        return int(np.prod(self.shape))

    @property
    def fan_in(self) -> int:
        """Synapses of one (interior) neuron."""
        if self.kind == "conv":
            return self.kernel[0] * self.kernel[1] * self.in_shape[2] // self.groups
        if self.kind == "dense":
            return int(np.prod(self.in_shape))
        return 0

    @property
    def synapses(self) -> int:
        """Connections (neurons x fan-in): the synaptic ops one step at full input activity."""
        return self.neurons * self.fan_in

    @property
    def input_neurons(self) -> int:
        return int(np.prod(self.in_shape)) if self.in_shape else 0

    @property
    def stored_weights(self) -> int:
        if self.kind == "conv":
            return self.fan_in * self.shape[2]
        return self.synapses


@dataclass(frozen=True)
class CoreModel:
    """The per-core figures of a target the partitioner uses."""

    max_neurons: int
    memory_bytes: int
    neuron_state_bytes: float
    max_fan_in_axons: int
    max_fan_out_axons: int
    axon_in_bytes: float
    axon_out_bytes: float
    conv_weight_sharing: bool
    usable_cores_per_chip: int
    mesh: tuple[int, int]
    max_chips: int

    @classmethod
    def from_target(cls, target) -> CoreModel:
        limits = target.core_limits
        return cls(
            max_neurons=limits.max_neurons,
            memory_bytes=limits.memory_bytes,
            neuron_state_bytes=float(target.value("core.neuron_state_bytes")),
            max_fan_in_axons=limits.max_fan_in_axons,
            max_fan_out_axons=limits.max_fan_out_axons,
            axon_in_bytes=float(target.value("core.axon_in_bytes")),
            axon_out_bytes=float(target.value("core.axon_out_bytes")),
            conv_weight_sharing=bool(target.value("core.conv_weight_sharing")),
            usable_cores_per_chip=int(target.value("chip.usable_neuro_cores")),
            mesh=target.mesh,
            max_chips=int(target.value("chip.max_chips")),
        )


@dataclass(frozen=True)
class CoreLoad:
    """What one tile puts on its core."""

    neurons: int
    synapse_bytes: int
    axons_in: int
    axons_out: int
    memory_bytes: int


def _receptive(n_out: int, stride: int, kernel: int, dilation: int, n_in: int) -> int:
    return min(n_in, (n_out - 1) * stride + (kernel - 1) * dilation + 1)


def tile_load(layer: LayerGeometry, tile: tuple[int, int, int], model: CoreModel) -> CoreLoad:
    """Resources of one ``(tx, ty, tf)`` tile of ``layer`` (see the module docstring)."""
    tx, ty, tf = tile
    neurons = tx * ty * tf
    bits = layer.weight_bits
    if layer.kind == "conv":
        rx = _receptive(tx, layer.stride[0], layer.kernel[0], layer.dilation[0], layer.in_shape[0])
        ry = _receptive(ty, layer.stride[1], layer.kernel[1], layer.dilation[1], layer.in_shape[1])
        per_group = layer.shape[2] // layer.groups
        groups_hit = min(layer.groups, math.ceil(tf / per_group)) if layer.groups > 1 else 1
        axons_in = rx * ry * (layer.in_shape[2] // layer.groups) * groups_hit
        weights = layer.fan_in * tf if model.conv_weight_sharing else neurons * layer.fan_in
    elif layer.kind == "dense":
        axons_in = layer.input_neurons
        weights = tf * layer.fan_in
    else:
        axons_in, weights = 0, 0
    synapse_bytes = math.ceil(weights * bits / 8)
    memory = math.ceil(
        neurons * model.neuron_state_bytes
        + synapse_bytes
        + axons_in * model.axon_in_bytes
        + neurons * model.axon_out_bytes
    )
    return CoreLoad(neurons, synapse_bytes, axons_in, neurons, memory)


LIMITS = ("neurons", "memory", "fan-in axons", "fan-out axons")


def load_excess(load: CoreLoad, model: CoreModel) -> dict[str, tuple[int, int]]:
    """The limits ``load`` exceeds: name -> (value, limit)."""
    pairs = {
        "neurons": (load.neurons, model.max_neurons),
        "memory": (load.memory_bytes, model.memory_bytes),
        "fan-in axons": (load.axons_in, model.max_fan_in_axons),
        "fan-out axons": (load.axons_out, model.max_fan_out_axons),
    }
    return {k: v for k, v in pairs.items() if v[0] > v[1]}


def load_violations(load: CoreLoad, model: CoreModel) -> list[str]:
    """Human-readable ``load_excess``."""
    unit = {"memory": " B"}
    return [
        f"{k} {v}{unit.get(k, '')} > {lim}{unit.get(k, '')}"
        for k, (v, lim) in load_excess(load, model).items()
    ]


def _splits(n: int) -> list[int]:
    """Distinct tile sizes ``ceil(n / k)``, largest first (O(sqrt n) of them)."""
    return sorted({math.ceil(n / k) for k in range(1, n + 1)}, reverse=True)


def _balanced(n: int, t: int) -> int:
    """The tile size that spreads ``n`` evenly over ``ceil(n / t)`` tiles."""
    return math.ceil(n / math.ceil(n / t))


def choose_tile(layer: LayerGeometry, model: CoreModel) -> tuple[int, int, int]:
    """The tiling with the fewest cores (ties: whole channels, then whole rows)."""
    x, y, f = layer.shape
    best, best_key = None, None
    tfs = _splits(f)
    tys = _splits(y) if layer.kind != "dense" else [y]
    for tf in tfs:
        for ty in tys:
            if load_violations(tile_load(layer, (1, ty, tf), model), model):
                continue
            lo, hi = 1, x  # widest feasible tx by bisection
            while lo < hi:
                mid = (lo + hi + 1) // 2
                if load_violations(tile_load(layer, (mid, ty, tf), model), model):
                    hi = mid - 1
                else:
                    lo = mid
            tile = (_balanced(x, lo), _balanced(y, ty), _balanced(f, tf))
            cores = math.ceil(x / tile[0]) * math.ceil(y / tile[1]) * math.ceil(f / tile[2])
            key = (cores, -tile[2], -tile[1])
            if best_key is None or key < best_key:
                best, best_key = tile, key
    if best is None:
        why = "; ".join(load_violations(tile_load(layer, (1, 1, 1), model), model))
        raise UserError(
            f"layer {layer.name} ({layer.kind} {layer.shape}): one neuron does not fit a core "
            f"({why})"
        )
    return best


@dataclass(frozen=True)
class LayerPlacement:
    """A layer on its cores: ``tile`` (tx, ty, tf), ``grid`` (tiles along x, y, f) and the mesh
    position ``(chip, row, col)`` of each tile in (x, y, f) order of tiles (f fastest)."""

    name: str
    kind: str
    shape: tuple[int, int, int]
    neurons: int
    synapses: int
    fan_in: int
    stored_weights: int
    tile: tuple[int, int, int]
    grid: tuple[int, int, int]
    load: CoreLoad
    binding: str
    positions: tuple[tuple[int, int, int], ...]
    mean_hops_out: float = 0.0
    chip_crossings_out: int = 0

    @property
    def num_cores(self) -> int:
        return len(self.positions)

    @property
    def chips(self) -> list[int]:
        return sorted({p[0] for p in self.positions})

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "kind": self.kind,
            "shape": list(self.shape),
            "neurons": self.neurons,
            "synapses": self.synapses,
            "fan_in": self.fan_in,
            "stored_weights": self.stored_weights,
            "cores": self.num_cores,
            "chips": self.chips,
            "tile": list(self.tile),
            "tiles": list(self.grid),
            "neurons_per_core": self.load.neurons,
            "synapse_bytes_per_core": self.load.synapse_bytes,
            "memory_bytes_per_core": self.load.memory_bytes,
            "axons_in_per_core": self.load.axons_in,
            "axons_out_per_core": self.load.axons_out,
            "binding": self.binding,
            "positions": [list(p) for p in self.positions],
            "mean_hops_out": round(self.mean_hops_out, 4),
            "chip_crossings_out": self.chip_crossings_out,
        }


@dataclass(frozen=True)
class CoreMap:
    """The placement of a whole network."""

    target: str
    layers: tuple[LayerPlacement, ...]
    cores_per_chip: int
    mesh: tuple[int, int]

    @property
    def total_cores(self) -> int:
        return sum(p.num_cores for p in self.layers)

    @property
    def chips_used(self) -> int:
        return len({pos[0] for p in self.layers for pos in p.positions})

    def as_dict(self) -> dict:
        return {
            "target": self.target,
            "total_cores": self.total_cores,
            "chips_used": self.chips_used,
            "cores_per_chip": self.cores_per_chip,
            "mesh": list(self.mesh),
            "layers": [p.as_dict() for p in self.layers],
        }


def mesh_position(index: int, model: CoreModel) -> tuple[int, int, int]:
    """Global core index -> (chip, row, col) along each chip's snake path."""
    chip, local = divmod(index, model.usable_cores_per_chip)
    rows, cols = model.mesh
    row, k = divmod(local, cols)
    col = k if row % 2 == 0 else cols - 1 - k
    return chip, row, col


def _binding(layer: LayerGeometry, tile: tuple[int, int, int], model: CoreModel) -> str:
    """The limit that keeps the layer from one tile fewer along its split axis (for the report):
    the load of the next tiling with fewer tiles along x (or y, or f) and the limit it breaks."""
    for axis in range(3):
        n, t = layer.shape[axis], tile[axis]
        if t < n:
            fewer = math.ceil(n / t) - 1
            bigger = list(tile)
            bigger[axis] = math.ceil(n / fewer)
            excess = load_excess(tile_load(layer, tuple(bigger), model), model)
            return next(iter(excess), "search")
    return "whole layer"


def _tile_ranges(n: int, t: int) -> list[tuple[int, int]]:
    return [(i, min(n, i + t)) for i in range(0, n, t)]


def _hops(src: LayerPlacement, dst: LayerPlacement, dst_geom: LayerGeometry) -> tuple[float, int]:
    """Mean mesh hops and chip crossings over connected (source tile, destination tile) pairs."""
    spos = np.array(src.positions).reshape(*src.grid, 3)
    dpos = np.array(dst.positions).reshape(*dst.grid, 3)
    if dst_geom.kind == "dense":
        a = spos.reshape(-1, 3)[:, None, :]
        b = dpos.reshape(-1, 3)[None, :, :]
        pairs = [(a, b)]
    else:
        pairs = []
        sx_r = _tile_ranges(src.shape[0], src.tile[0])
        sy_r = _tile_ranges(src.shape[1], src.tile[1])
        for ix, (x0, x1) in enumerate(_tile_ranges(dst.shape[0], dst.tile[0])):
            lo = x0 * dst_geom.stride[0] - dst_geom.padding[0]
            hi = (x1 - 1) * dst_geom.stride[0] - dst_geom.padding[0] + dst_geom.kernel[0] - 1
            sxs = [i for i, (a0, a1) in enumerate(sx_r) if a0 <= hi and a1 - 1 >= lo]
            for iy, (y0, y1) in enumerate(_tile_ranges(dst.shape[1], dst.tile[1])):
                lo_y = y0 * dst_geom.stride[1] - dst_geom.padding[1]
                hi_y = (y1 - 1) * dst_geom.stride[1] - dst_geom.padding[1] + dst_geom.kernel[1] - 1
                sys_ = [i for i, (a0, a1) in enumerate(sy_r) if a0 <= hi_y and a1 - 1 >= lo_y]
                s = spos[np.ix_(sxs, sys_)].reshape(-1, 3)[:, None, :]
                d = dpos[ix, iy].reshape(-1, 3)[None, :, :]
                pairs.append((s, d))
    total, count, crossings = 0.0, 0, 0
    for a, b in pairs:
        same_chip = a[..., 0] == b[..., 0]
        dist = np.abs(a[..., 1] - b[..., 1]) + np.abs(a[..., 2] - b[..., 2])
        total += float(np.sum(dist))
        count += int(dist.size)
        crossings += int(np.sum(~same_chip))
    return (total / count if count else 0.0), crossings


def partition(layers: list[LayerGeometry], target) -> CoreMap:
    """Place ``layers`` (in data-flow order) on ``target``'s cores; see the module docstring."""
    model = CoreModel.from_target(target)
    tiles = [choose_tile(layer, model) for layer in layers]
    counts = [
        math.ceil(g.shape[0] / t[0]) * math.ceil(g.shape[1] / t[1]) * math.ceil(g.shape[2] / t[2])
        for g, t in zip(layers, tiles, strict=True)
    ]
    capacity = model.usable_cores_per_chip * model.max_chips
    if sum(counts) > capacity:
        worst = sorted(zip(counts, (g.name for g in layers), strict=True), reverse=True)[:3]
        biggest = ", ".join(f"{n} ({c} cores)" for c, n in worst)
        raise UserError(
            f"the network needs {sum(counts)} neuro cores but target {target.name} has "
            f"{model.max_chips} chips x {model.usable_cores_per_chip} usable cores = {capacity}; "
            f"largest layers: {biggest}"
        )
    placements: list[LayerPlacement] = []
    next_core = 0
    for geom, tile, n in zip(layers, tiles, counts, strict=True):
        grid = tuple(math.ceil(s / t) for s, t in zip(geom.shape, tile, strict=True))
        positions = tuple(mesh_position(next_core + i, model) for i in range(n))
        next_core += n
        placements.append(
            LayerPlacement(
                name=geom.name,
                kind=geom.kind,
                shape=geom.shape,
                neurons=geom.neurons,
                synapses=geom.synapses,
                fan_in=geom.fan_in,
                stored_weights=geom.stored_weights,
                tile=tile,
                grid=grid,
                load=tile_load(geom, tile, model),
                binding=_binding(geom, tile, model),
                positions=positions,
            )
        )
    for i in range(len(placements) - 1):
        hops, crossings = _hops(placements[i], placements[i + 1], layers[i + 1])
        placements[i] = replace(placements[i], mean_hops_out=hops, chip_crossings_out=crossings)
    return CoreMap(
        target=target.name,
        layers=tuple(placements),
        cores_per_chip=model.usable_cores_per_chip,
        mesh=model.mesh,
    )
