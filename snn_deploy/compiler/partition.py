"""Pass 5: place every layer's neurons and synapses on neuro cores (``partition``).

``partition(layers, target) -> CoreMap`` is a pure, deterministic function of layer geometries
(:class:`snn_deploy.netx.LayerGeometry`, tiled as ``shape`` (x, y, f) boxes) and the target's
figures; it does not know where the layers came from (the compiler's IR or any lava-dl netx
file, see ``snn_deploy.compiler.netx_layers``).

**Core model**: ``snn_deploy.compiler.resources``: a tile of ``tx x ty x tf`` output neurons is
one core, with the registers of Intel's compiler log (AxonIn, NeuronGr, Neurons, Synapses =
SynMem words, AxonMap, AxonMem) against the limits of the target's ``core`` section.

**Search**, the way Intel's compiler splits (its log: a ``SynMem`` violation of 61440 words
against 12000, ``max_ratio=6``, then a further split): start from the whole layer (conv and
input layers: the widest power-of-two column count when ``core.tile_x_power_of_two``), then
while a register is over its limit divide the tile by the ratio ``ceil(use / limit)``: SynMem
(and a dense layer's neurons) by splitting the output channels ``f``; a conv or input layer's
neurons by splitting columns ``x`` (in powers of two), then rows ``y``, then ``f``. AxonMap and
AxonMem depend on the next layer's tiles and are checked after the search.

**Placement**: cores are taken in layer order along a snake (boustrophedon) path over each
chip's mesh, ``chip.usable_neuro_cores`` per chip, then the next chip of the board, so
consecutive tiles and layers sit next to each other; each layer records the mean mesh hops and
the chip crossings to the next layer's cores. An input layer with ``on_cores=False`` (a
sigma-delta encoder of the input frames, which lava-dl's SDNN networks run in the input
adapter) takes no core. A network that needs more cores than the board has, or a layer of which
not even one neuron fits a core, is a ``UserError`` that names the layer and the register.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from snn_deploy.compiler.input_layer import INPUT_LAYER_CHOICES, input_on_cores
from snn_deploy.compiler.netx_layers import read_netx_layers
from snn_deploy.compiler.resources import (
    ADDRESS,
    REGISTERS,
    CoreRegisters,
    axon_registers,
    describe,
    is_encoder,
    over_limits,
    padded_volume,
    register_limits,
    stored_bits_per_weight,
    tile_ranges,
    tile_registers,
)
from snn_deploy.errors import UserError
from snn_deploy.netx import LayerGeometry
from snn_deploy.targets import Target, load_target
from snn_deploy.wording import plural


def place_input_layer(layers: list[LayerGeometry], input_layer: str | None) -> list[LayerGeometry]:
    """``layers`` with the input layer on cores or off them per ``--input-layer`` (None keeps
    what each layer says)."""
    if input_layer is None:
        return list(layers)
    return [
        replace(g, on_cores=input_on_cores(g, input_layer)) if g.kind == "input" else g
        for g in layers
    ]


def _balanced(n: int, t: int) -> int:
    """The tile size that spreads ``n`` evenly over ``ceil(n / t)`` tiles."""
    return math.ceil(n / math.ceil(n / max(1, t)))


def _cores(shape, tile) -> int:
    return math.prod(math.ceil(s / t) for s, t in zip(shape, tile, strict=True))


def _sizes(n: int, pow2: bool) -> list[int]:
    """Tile sizes to try along an axis of ``n``, largest first: powers of two up to ``n``, or
    the balanced sizes ``ceil(n / k)``."""
    if pow2:
        return [1 << k for k in range(n.bit_length() - 1, -1, -1)]
    return sorted({_balanced(n, math.ceil(n / k)) for k in range(1, n + 1)}, reverse=True)


def _footprint(layer: LayerGeometry, tx: int, ty: int) -> int:
    """Input (x, y) positions a (tx, ty) tile of a conv layer reads (its own for other kinds)."""
    if layer.kind != "conv":
        return tx * ty
    ext = [(t - 1) * layer.stride[a] + (layer.kernel[a] - 1) * layer.dilation[a] + 1
           for a, t in enumerate((tx, ty))]  # fmt: skip
    return ext[0] * ext[1]


def _fill(regs: CoreRegisters, layer: LayerGeometry, tile, core) -> tuple[float, str]:
    """The fullest of a tile's limits: (use / limit, its column)."""
    limits = register_limits(layer, core)
    uses = [(regs.neurons / limits["Neurons"], "Neurons")]
    if layer.kind == "conv":
        uses.append((regs.synapses / limits["Synapses"], "SynMem"))
        uses.append((padded_volume(tile) / core.tile_address_space, ADDRESS))
    return max(uses)


def _search_tile(layer: LayerGeometry, core) -> tuple[tuple[int, int, int], str] | None:
    """A conv or input layer's tile. Its output channels stay whole unless one (1, 1, f) column
    of them is over a limit (the Synapses register, mostly): then f is the largest balanced
    split within every limit (splitting f sends every input spike to one more core). Then, of
    the (x, y) within every limit (x a power of two when ``core.tile_x_power_of_two``, y
    balanced), the one needing the fewest cores; ties go to the smallest receptive field (the
    input positions a core hears), then to the squarest tile, then to the larger y."""
    x, y, f = layer.shape
    tf = next(
        (t for t in _sizes(f, False)
         if not over_limits(tile_registers(layer, (1, 1, t), core), layer, core, (1, 1, t))),
        None,
    )  # fmt: skip
    if tf is None:
        return None
    limit = register_limits(layer, core)["Neurons"]
    units = core.input_encoder_units if is_encoder(layer) else 1
    best, best_key = None, None
    for tx in _sizes(x, core.tile_x_power_of_two):
        for ty in _sizes(y, False):
            if tx * ty * tf * units > limit:
                continue
            tile = (tx, ty, tf)
            regs = tile_registers(layer, tile, core)
            if over_limits(regs, layer, core, tile):
                continue
            key = (_cores(layer.shape, tile), _footprint(layer, tx, ty), tx + ty, -ty)
            if best_key is None or key < best_key:
                best, best_key = (tile, regs), key
    if best is None:
        return None
    tile, regs = best
    fill, col = _fill(regs, layer, tile, core)
    binding = "whole layer" if tile == layer.shape else f"{col} {100 * fill:.1f} %"
    return tile, binding


def _ratio_tile(layer: LayerGeometry, core) -> tuple[tuple[int, int, int], str] | None:
    """A dense layer's tile by the ratio split of Intel's log (a ``SynMem`` violation of
    61440 words against 12000, ``max_ratio=6``, then a further split): from the whole layer,
    divide the output channels by ``ceil(use / limit)`` while a register is over its limit."""
    f = layer.shape[2]
    tf, bound = f, []
    for _ in range(2 * f.bit_length() + 8):
        tile = (1, 1, tf)
        excess = over_limits(tile_registers(layer, tile, core), layer, core, tile)
        if not excess:
            return tile, _ratio_binding(layer, tile, core, bound)
        ratio = max(math.ceil(use / lim) for use, lim in excess.values())
        new = _balanced(f, math.ceil(tf / ratio))
        if new == tf:
            break
        tf, bound = new, list(excess)
    return None


def _ratio_binding(layer: LayerGeometry, tile, core, bound: list[str]) -> str:
    """What split a dense layer, each with its fill of the final tile (``SynMem 83.3 %``), as
    the search's binding reads; "whole layer" where nothing did."""
    if not bound:
        return "whole layer"
    regs, limits = tile_registers(layer, tile, core), register_limits(layer, core)
    use = {col: getattr(regs, attr) / limits[col] for attr, col in REGISTERS if col in limits}
    use[ADDRESS] = padded_volume(tile) / core.tile_address_space
    return " + ".join(f"{'SynMem' if c == 'Synapses' else c} {100 * use[c]:.1f} %" for c in bound)


def choose_tile(layer: LayerGeometry, core) -> tuple[tuple[int, int, int], str]:
    """The tile of ``layer`` (see the module docstring) and what bound it."""
    chosen = _ratio_tile(layer, core) if layer.kind == "dense" else _search_tile(layer, core)
    if chosen is not None:
        return chosen
    one = (1, 1, 1)
    excess = over_limits(tile_registers(layer, one, core), layer, core, one)
    raise UserError(
        f"layer {layer.name} ({layer.kind} {layer.shape}): one neuron does not fit a core "
        f"({describe(excess) or 'no tile within every limit'})"
    )


@dataclass(frozen=True)
class LayerPlacement:
    """A layer on its cores: ``tile`` (tx, ty, tf), ``grid`` (tiles along x, y, f), the
    per-core ``registers`` (the busiest core) and the mesh position ``(chip, row, col)`` of each
    tile in (x, y, f) order of tiles (f fastest)."""

    name: str
    kind: str
    shape: tuple[int, int, int]
    neurons: int
    synapses: int
    fan_in: int
    stored_weights: int
    weight_bits: int
    stored_bits: int
    tile: tuple[int, int, int]
    grid: tuple[int, int, int]
    registers: CoreRegisters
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
            "weight_bits": self.weight_bits,
            "stored_bits_per_weight": self.stored_bits,
            "cores": self.num_cores,
            "chips": self.chips,
            "tile": list(self.tile),
            "tiles": list(self.grid),
            "registers_per_core": self.registers.as_dict(),
            "neurons_per_core": self.registers.neurons,
            "synmem_words_per_core": self.registers.synapses,
            "binding": self.binding,
            "positions": [list(p) for p in self.positions],
            "mean_hops_out": round(self.mean_hops_out, 4),
            "chip_crossings_out": self.chip_crossings_out,
        }

    @classmethod
    def from_dict(cls, doc: dict) -> LayerPlacement:
        """The inverse of :meth:`as_dict` (its derived keys, e.g. ``cores``, are not read)."""
        regs = doc["registers_per_core"]
        return cls(
            name=str(doc["name"]),
            kind=str(doc["kind"]),
            shape=_ints(doc["shape"]),
            neurons=int(doc["neurons"]),
            synapses=int(doc["synapses"]),
            fan_in=int(doc["fan_in"]),
            stored_weights=int(doc["stored_weights"]),
            weight_bits=int(doc["weight_bits"]),
            stored_bits=int(doc["stored_bits_per_weight"]),
            tile=_ints(doc["tile"]),
            grid=_ints(doc["tiles"]),
            registers=CoreRegisters(**{attr: int(regs[col]) for attr, col in REGISTERS}),
            binding=str(doc["binding"]),
            positions=tuple(_ints(p) for p in doc["positions"]),
            mean_hops_out=float(doc["mean_hops_out"]),
            chip_crossings_out=int(doc["chip_crossings_out"]),
        )


def _ints(values) -> tuple[int, ...]:
    return tuple(int(v) for v in values)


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
    def input_layer(self) -> str | None:
        """Where the input layer sits (one of ``INPUT_LAYER_CHOICES``), None without one."""
        if not self.layers or self.layers[0].kind != "input":
            return None
        return INPUT_LAYER_CHOICES[0] if self.layers[0].num_cores else INPUT_LAYER_CHOICES[1]

    @property
    def chips_used(self) -> int:
        return len({pos[0] for p in self.layers for pos in p.positions})

    def as_dict(self) -> dict:
        return {
            "target": self.target,
            "total_cores": self.total_cores,
            "input_layer": self.input_layer,
            "chips_used": self.chips_used,
            "cores_per_chip": self.cores_per_chip,
            "mesh": list(self.mesh),
            "layers": [p.as_dict() for p in self.layers],
        }

    @classmethod
    def from_dict(cls, doc: dict) -> CoreMap:
        """The inverse of :meth:`as_dict` (the manifest's ``core_map``); a malformed document is
        a ``UserError`` naming the layer."""
        if not isinstance(doc, dict) or not isinstance(doc.get("layers"), list | tuple):
            raise UserError("core map: no 'layers' list")
        layers = []
        for i, entry in enumerate(doc["layers"]):
            try:
                layers.append(LayerPlacement.from_dict(entry))
            except (KeyError, TypeError, ValueError) as exc:
                name = entry.get("name", i) if isinstance(entry, dict) else i
                raise UserError(f"core map: layer {name}: malformed entry ({exc})") from None
        try:
            return cls(str(doc["target"]), tuple(layers), int(doc["cores_per_chip"]),
                       _ints(doc["mesh"]))  # fmt: skip
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"core map: malformed ({exc})") from None


def mesh_position(index: int, cores_per_chip: int, mesh: tuple[int, int]) -> tuple[int, int, int]:
    """Global core index -> (chip, row, col) along each chip's snake path."""
    chip, local = divmod(index, cores_per_chip)
    _, cols = mesh
    row, k = divmod(local, cols)
    col = k if row % 2 == 0 else cols - 1 - k
    return chip, row, col


def _hops(src: LayerPlacement, dst: LayerPlacement, dst_geom: LayerGeometry) -> tuple[float, int]:
    """Mean mesh hops and chip crossings over connected (source tile, destination tile) pairs."""
    if not src.positions or not dst.positions:
        return 0.0, 0
    spos = np.array(src.positions).reshape(*src.grid, 3)
    dpos = np.array(dst.positions).reshape(*dst.grid, 3)
    if dst_geom.kind == "dense":
        pairs = [(spos.reshape(-1, 3)[:, None, :], dpos.reshape(-1, 3)[None, :, :])]
    else:
        pairs = []
        sx_r = tile_ranges(src.shape[0], src.tile[0])
        sy_r = tile_ranges(src.shape[1], src.tile[1])
        for ix, (x0, x1) in enumerate(tile_ranges(dst.shape[0], dst.tile[0])):
            lo, hi = dst_geom.input_span(0, x0, x1)
            sxs = [i for i, (a0, a1) in enumerate(sx_r) if a0 <= hi and a1 - 1 >= lo]
            for iy, (y0, y1) in enumerate(tile_ranges(dst.shape[1], dst.tile[1])):
                lo_y, hi_y = dst_geom.input_span(1, y0, y1)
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


def partition(layers: list[LayerGeometry], target, input_layer: str | None = None) -> CoreMap:
    """Place ``layers`` (in data-flow order) on ``target``'s cores; see the module docstring.
    ``input_layer``: ``"cores"`` or ``"adapter"`` (``INPUT_LAYER_CHOICES`` of
    ``snn_deploy.compiler.input_layer``) places an input layer so; None keeps each layer's
    ``on_cores`` (Intel's tutorials' default when the layers come from ``netx_layers``)."""
    layers = place_input_layer(layers, input_layer)
    core = target.core
    chosen = [
        choose_tile(g, core) if g.on_cores else ((g.shape[0], g.shape[1], g.shape[2]), "adapter")
        for g in layers
    ]
    tiles = [t for t, _ in chosen]
    counts = [_cores(g.shape, t) if g.on_cores else 0 for g, t in zip(layers, tiles, strict=True)]
    capacity = target.usable_cores
    if sum(counts) > capacity:
        per_layer = ", ".join(f"{g.name} {c}" for g, c in zip(layers, counts, strict=True))
        raise UserError(
            f"the network needs {sum(counts)} neuro cores but target {target.name} has "
            f"{plural(target.board.chips, 'chip')} x {target.chip.usable_neuro_cores} usable "
            "cores = "
            f"{capacity}; cores per layer: {per_layer}"
        )
    placements: list[LayerPlacement] = []
    next_core, per_chip = 0, target.chip.usable_neuro_cores
    for i, (geom, (tile, binding), n) in enumerate(zip(layers, chosen, counts, strict=True)):
        regs = tile_registers(geom, tile, core)
        if n:
            dst = next((g for g in layers[i + 1 : i + 2]), None)
            axon_map, axon_mem = axon_registers(geom, tile, dst, tiles[i + 1] if dst else None)
            regs = replace(regs, axon_map=axon_map, axon_mem=axon_mem)
            excess = over_limits(regs, geom, core)
            if excess:
                raise UserError(
                    f"layer {geom.name} ({geom.kind} {geom.shape}), tile {tile}: {describe(excess)}"
                )
        else:
            regs = CoreRegisters(0, 0, 0, 0)
        grid = (
            tuple(math.ceil(s / t) for s, t in zip(geom.shape, tile, strict=True))
            if n
            else (0, 0, 0)
        )
        positions = tuple(mesh_position(next_core + k, per_chip, target.mesh) for k in range(n))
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
                weight_bits=geom.weight_bits if geom.kind != "input" else 0,
                stored_bits=stored_bits_per_weight(geom, core),
                tile=tile,
                grid=grid,
                registers=regs,
                binding=binding,
                positions=positions,
            )
        )
    for i in range(len(placements) - 1):
        hops, crossings = _hops(placements[i], placements[i + 1], layers[i + 1])
        placements[i] = replace(placements[i], mean_hops_out=hops, chip_crossings_out=crossings)
    return CoreMap(
        target=target.name,
        layers=tuple(placements),
        cores_per_chip=per_chip,
        mesh=target.mesh,
    )


def _bits_cell(p: LayerPlacement) -> str:
    """Bits stored per weight; a dense layer's stored slot with its weights' precision."""
    if p.kind == "input":
        return "-"
    if p.stored_bits != p.weight_bits:
        return f"{p.stored_bits} ({p.weight_bits})"
    return str(p.stored_bits)


def partition_netx(
    net, target: str, input_shape=None, input_layer: str | None = None,
    num_layers: int | None = None,
) -> tuple[CoreMap, list[str], Target]:  # fmt: skip
    """``snn-deploy partition``: the layers of the netx file ``net`` (its first ``num_layers``
    blocks, as netx reads them) placed on the cores of the neuromorphic ``target`` (a name or
    YAML file). Returns the core map, the reader's notes and the target."""
    tgt = load_target(target)
    if tgt.kind != "neuromorphic":
        raise UserError(f"target {tgt.name} is a {tgt.kind} target, not a neuromorphic one")
    layers, notes = read_netx_layers(net, input_shape, tgt.bits.weight, num_layers)
    return partition(layers, tgt, input_layer=input_layer), notes, tgt


def render_core_table(core_map: CoreMap, markdown: bool = False) -> str:
    """Per layer the busiest core's registers, in the columns of Intel's compiler log."""
    head = ["layer", "kind", "shape (x,y,f)", "tile (x,y,f)", "bits/weight", "AxonIn", "NeuronGr",
            "Neurons", "Synapses", "AxonMap", "AxonMem", "cores", "bound by"]  # fmt: skip
    rows = []
    for p in core_map.layers:
        r = p.registers.as_dict()
        tile = str(tuple(p.tile)) if p.num_cores else "-"
        bits = _bits_cell(p)
        regs = [str(v) for v in r.values()]
        rows.append([p.name, p.kind, str(tuple(p.shape)), tile, bits, *regs, str(p.num_cores),
                     p.binding])  # fmt: skip
    rows.append(["total", *[""] * 10, str(core_map.total_cores), ""])
    if markdown:
        rows[-1] = [f"**{v}**" if v else "" for v in rows[-1]]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])
    width = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" if i < 4 or i == 12 else f"{{:>{w}}}" for i, w in enumerate(width))
    out = [fmt.format(*head), "-" * (sum(width) + 2 * len(width))]
    out += [fmt.format(*r) for r in rows[:-1]]
    return "\n".join(out + ["-" * (sum(width) + 2 * len(width)), fmt.format(*rows[-1])])
