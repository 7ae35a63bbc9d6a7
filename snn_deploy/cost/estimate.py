"""Time and energy of a backbone on a target, from counts (neuromorphic) or MACs (GPU / CPU).

Neuromorphic (Loihi 2), per time step, in the structure of Timcheck et al. (2026): every core
works through its neuron updates, synaptic ops, synaptic-memory reads and spikes; the slowest
core and the barrier make the step, unless a chip-to-chip link or the input link is slower::

    t_core = max(neuron updates * t_update, synops * t_synop, words read * t_word,
                 spikes sent * t_spike)
    t_link = max over every directed chip-to-chip link of its bytes / link bytes per second
    t_in   = the messages entering the board (``input_path``) at the link's rate
    t_step = max(max over all cores of t_core + t_barrier, t_link, t_in)

Neuron updates are the chip's own count (``chip_neuron_updates``: every allocated compartment
of a core per microcode pass, plus what a spike adds: Intel's profiler). A message crosses chip
links once per destination core on another chip, over the dimension-order route between the
two chips of the board's mesh (``snn_deploy.cost.board``), each link it crosses loaded with it
(``link_loads``); 12 bytes a graded spike, 8 a binary one. Beside the step, the row reports the
links and the step under the other rule (a message per destination chip).

Words read: each synaptic op belongs to a synaptic-memory row the core reads whole, so a core
reads ``synops * words_per_row / weights_per_row`` words (the rows of
``snn_deploy.compiler.resources``: a conv row holds the tile's output channels of one kernel tap
and input channel at the bits the core map stores per weight, a dense row one input's synapses
for the tile's neurons).

Energy per frame: ``E_dyn = k * (SynOps*E_synop + neuron_updates*E_update +
messages*E_spike_in_tile + hops*E_hop)`` with ``k = cost.energy_calibration``, and, reported apart,
``E_static = power.static_w_per_chip * chips * frame run time``. Hop latency is pipelined behind
the per-core work and left out of ``t_step``.

Every modelled figure is priced three times: at the target's values and at both ends of its
calibration ranges (``Target.calibration_end``); ``TargetResult.ranges`` holds [low, high].

Host (GPU / CPU), dense: every scanline update computes every layer in full (a GPU cannot skip
silent neurons; paper III-F1), ``t_layer = max(2*MACs / (peak*efficiency), kernel overhead)`` or a
time measured on this machine; ``E_dyn = dynamic power * T_Bb``.

The scan's timing (T_Bb, T_BbTot, missed slots) comes from ``schedule``. EDP = E_dyn * T_BbTot.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from snn_deploy.compiler.resources import is_encoder, stored_bits_per_weight
from snn_deploy.cost.counts import RunCounts
from snn_deploy.errors import UserError
from snn_deploy.targets import Target
from snn_deploy.timeline import Pipeline, ScanTiming, full_scan_pipeline, streaming_pipeline
from snn_deploy.wording import plural

MODELLED = "modelled"
MEASURED = "measured"


@dataclass(frozen=True)
class LayerCost:
    """One layer's share of a frame (means over the frames of the run)."""

    name: str
    kind: str
    shape: tuple[int, ...]
    neurons: int
    cores: int
    synops: float
    neuron_updates: float
    out_spikes: float
    messages: float
    hops: float
    macs: float
    acs: float
    dense_macs: float
    sparsity: float
    time_s: float
    energy_j: float


@dataclass
class TargetResult:
    """One row of Table VII: a backbone on a target, per frame (means over frames)."""

    target: str
    kind: str
    backbone: str
    t_bb_s: float
    t_bbtot_s: float
    e_dyn_j: float
    synops: float
    time_basis: str
    energy_basis: str
    sources: dict[str, str]
    notes: list[str] = field(default_factory=list)
    pipeline: Pipeline | None = None
    macs: float = 0.0  # multiply-accumulates per frame: graded synaptic ops, or dense host MACs
    layers: list[LayerCost] = field(default_factory=list)
    energy_parts_j: dict[str, float] = field(default_factory=dict)
    e_static_j: float | None = None  # static power x run time, apart from E_dyn
    step_parts_us: dict[str, float] = field(default_factory=dict)  # mean per step, busiest core
    step_bound_by: dict[str, int] = field(default_factory=dict)  # steps each part bounds
    # the step under the unpublished alternative rule (a message per destination chip), in us
    link_rule_alternative_us: dict[str, float] = field(default_factory=dict)
    counts_basis: str = MEASURED  # SynOps etc. counted in a run, or "assumed" activity
    # [low, high] of T_Bb, T_BbTot (s), E_dyn, E_static (J), EDP (J s): the model at both ends
    # of its calibration runs' spread; empty where the figures rest on no calibration
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    link_loads: list[dict] = field(default_factory=list)  # busiest first, mean per step
    link_model: dict = field(default_factory=dict)
    input_path: dict = field(default_factory=dict)

    @property
    def edp_js(self) -> float:
        return self.e_dyn_j * self.t_bbtot_s

    @property
    def missed_slots(self) -> tuple[int, ...]:
        return self.pipeline.missed_slots if self.pipeline is not None else ()


def figure_sources(target: Target, dotted: Sequence[str]) -> dict[str, str]:
    out = {}
    for d in dotted:
        fig = target.figure(d)
        label = target.sources.get(fig.source, "") if fig.source else ""
        out[d] = f"{fig.value} ({'estimate; ' if fig.estimate else ''}{label or 'no source'})"
    return out


def words_per_synop(lc, target: Target) -> np.ndarray:
    """(cores,) synaptic-memory words a core reads per synaptic op of this layer: a row holds
    the tile's output channels (of one group) at the bits the partitioner stores per weight
    (the core map's record, or the partitioner's rule on the geometry where it has none)."""
    g, core = lc.geometry, target.core
    tf = lc.channels_core.astype(np.float64)
    if g.kind == "conv":
        tf = np.minimum(tf, g.out_shape[2] // g.groups)
    if g.kind not in ("conv", "dense") or not tf.size:
        return np.zeros(tf.shape)
    bits = lc.stored_bits if lc.stored_bits is not None else stored_bits_per_weight(g, core)
    return np.ceil(tf * bits / core.synmem_word_bits) / tf


def neuron_units(g, target: Target) -> int:
    """Neuron units one neuron of the layer takes (and is updated as): a delta encoder of an
    input layer on cores ``core.input_encoder_units`` (YOLO-KP's input row), else 1."""
    return target.core.input_encoder_units if is_encoder(g) else 1


def chip_neuron_updates(lc, target: Target) -> np.ndarray:
    """(frames, steps, cores) neuron updates as the chip counts them (Intel's profiler):
    every allocated compartment of a core (its tile, padding included; a delta encoder's
    ``input_encoder_units``) once per microcode pass of its neuron model, every step, plus the
    updates each output spike adds (``core`` section: ``neuron_passes_*``,
    ``neuron_updates_per_spike_*``). An input layer in an adapter has no cores: none."""
    core = target.core
    shape = lc.synops_core.shape
    if not lc.cores:
        return np.zeros(shape)
    sd = lc.geometry.sigma_delta
    passes = core.neuron_passes_sigma_delta if sd else core.neuron_passes_cuba
    per_spike = (
        core.neuron_updates_per_spike_sigma_delta if sd else core.neuron_updates_per_spike_cuba
    )
    allocated = lc.allocated_core if lc.allocated_core is not None else lc.neurons_core
    out = np.broadcast_to(
        (allocated * neuron_units(lc.geometry, target) * passes).astype(np.float64), shape
    )
    if per_spike and lc.out_spikes_core is not None:
        out = out + per_spike * lc.out_spikes_core
    return out


def core_times(lc, target: Target) -> dict[str, np.ndarray]:
    """(frames, steps, cores) seconds of each kind of work on each core of one layer."""
    cost = target.cost
    out = {
        "neuron updates": chip_neuron_updates(lc, target) * cost.time_neuron_update_ns * 1e-9,
        "synaptic ops": lc.synops_core * cost.time_synop_ns * 1e-9,
        "synaptic-memory reads": lc.synops_core
        * words_per_synop(lc, target)[None, None, :]
        * cost.time_synmem_word_ns
        * 1e-9,
    }
    if lc.out_spikes_core is not None:
        out["spikes sent"] = lc.out_spikes_core * cost.time_spike_ns * 1e-9
    return out


def _message_bytes(graded: bool, target: Target) -> float:
    cost = target.cost
    return cost.graded_spike_bytes if graded else cost.binary_spike_bytes


def _layer_bytes(lc, target: Target) -> float:
    """Bytes a message of this layer takes on a chip link (graded or binary payload)."""
    return _message_bytes(lc.geometry.out_message_bits > 0, target)


@dataclass(frozen=True)
class LinkLoads:
    """Every directed chip-to-chip link a run's messages cross, over their routes
    (``snn_deploy.cost.board``): (frames, steps, links) messages and seconds, for the rule in
    use (a message per destination core) and the other one (per destination chip)."""

    links: list[tuple[int, int]]
    positions: dict[int, tuple[int, int, int]]
    messages: np.ndarray
    seconds: np.ndarray
    seconds_chip_rule: np.ndarray


def link_loads(counts: RunCounts, target: Target) -> LinkLoads:
    """Route every (source chip, destination chip) pair of every layer over the board's mesh
    and load each link it crosses: one sparse product per layer (pairs x links)."""
    from snn_deploy.cost.board import chip_position, link_incidence

    box = target.board.box
    layers = [lc for lc in counts.layers if lc.chip_pairs is not None and len(lc.chip_pairs)]
    all_pairs = np.unique(np.concatenate([lc.chip_pairs for lc in layers]), axis=0) if layers \
        else np.zeros((0, 2), np.int64)  # fmt: skip
    if len(all_pairs) and all_pairs.max() >= target.board.chips:
        raise UserError(
            f"the core map uses chip {int(all_pairs.max())}, board {target.name} has "
            f"{target.board.chips} chips"
        )
    incidence, links = link_incidence(all_pairs, box)
    shape = (counts.frames, counts.steps, len(links))
    messages, seconds, chip_rule = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    key = {tuple(p): i for i, p in enumerate(all_pairs.tolist())}
    rate = target.cost.chip_link_bytes_per_s
    for lc in layers:
        rows = incidence[[key[tuple(p)] for p in lc.chip_pairs.tolist()]]
        per_core = (lc.pair_messages.reshape(-1, rows.shape[0]) @ rows).reshape(shape)
        per_chip = (lc.pair_messages_chip.reshape(-1, rows.shape[0]) @ rows).reshape(shape)
        messages += per_core
        seconds += per_core * _layer_bytes(lc, target) / rate
        chip_rule += per_chip * _layer_bytes(lc, target) / rate
    used = {c for link in links for c in link}
    positions = {c: chip_position(c, box) for c in sorted(used)}
    return LinkLoads(links, positions, messages, seconds, chip_rule)


def _input_link_time(counts: RunCounts, target: Target) -> np.ndarray:
    """(frames, steps): the messages that enter the board each step over its input link (the
    host's link into the first chip): an input adapter's messages, or the input values a
    first layer on cores receives from outside (``input_messages``)."""
    rate = target.cost.chip_link_bytes_per_s
    return input_messages(counts)[0] * _input_bytes(counts, target) / rate


def input_messages(counts: RunCounts) -> tuple[np.ndarray, str]:
    """(frames, steps) messages entering the board per step, and where they go: an adapter's
    messages (one per destination core of the layer it feeds), or the nonzero input values
    arriving at a first layer on cores (none for a bias-driven input)."""
    lc = counts.layers[0]
    if lc.adapter_messages is not None and not lc.cores:
        return lc.adapter_messages.astype(np.float64), "adapter"
    return lc.in_events.astype(np.float64), "cores"


def _input_bytes(counts: RunCounts, target: Target) -> float:
    lc = counts.layers[0]
    if not lc.cores:
        return _layer_bytes(lc, target)
    return _message_bytes(lc.geometry.in_message_bits > 0 or lc.geometry.graded_input, target)


def neuromorphic_step_parts(counts: RunCounts, target: Target) -> dict[str, np.ndarray]:
    """(frames, steps) per step in seconds: the busiest core's time for each kind of work, the
    barrier, the busiest chip link and the input link; ``neuromorphic_step_times`` combines
    them."""
    return _step_parts(counts, target, link_loads(counts, target))


def _step_parts(counts: RunCounts, target: Target, loads: LinkLoads) -> dict[str, np.ndarray]:
    parts: dict[str, np.ndarray] = {}
    for lc in counts.layers:
        for name, t in core_times(lc, target).items():
            worst = t.max(axis=2) if t.shape[2] else np.zeros(t.shape[:2])
            parts[name] = np.maximum(parts.get(name, 0.0), worst)
    shape = (counts.frames, counts.steps)
    parts["barrier"] = np.full(shape, target.cost.time_barrier_us * 1e-6)
    parts["chip links"] = loads.seconds.max(axis=2) if loads.links else np.zeros(shape)
    parts["input link"] = _input_link_time(counts, target)
    return parts


def _slowest_core(counts: RunCounts, target: Target) -> np.ndarray:
    """(frames, steps): the slowest core's time (the max over its kinds of work)."""
    out = np.zeros((counts.frames, counts.steps))
    for lc in counts.layers:
        t = np.maximum.reduce(list(core_times(lc, target).values()))
        if t.shape[2]:
            out = np.maximum(out, t.max(axis=2))
    return out


def neuromorphic_step_times(counts: RunCounts, target: Target) -> np.ndarray:
    """(frames, steps) step times in seconds: the slowest core plus the barrier, or the busiest
    chip link or the input link when slower."""
    parts = neuromorphic_step_parts(counts, target)
    return _combine(counts, target, parts)


def _combine(counts: RunCounts, target: Target, parts: dict[str, np.ndarray]) -> np.ndarray:
    links = np.maximum(parts["chip links"], parts["input link"])
    return np.maximum(_slowest_core(counts, target) + parts["barrier"], links)


def _link_name(link: tuple[int, int]) -> str:
    return f"chip link {link[0]}->{link[1]}"


@dataclass
class _Priced:
    """One pricing of a run's counts on a target (at the value, or at a calibration end)."""

    steps: np.ndarray
    parts: dict[str, np.ndarray]
    pipes: list
    energy_parts: dict[str, float]
    layers: list
    e_static: float
    run_time_s: float

    @property
    def t_bb_s(self) -> float:
        return float(np.mean([p.t_bb_s for p in self.pipes]))

    @property
    def t_bbtot_s(self) -> float:
        return float(np.mean([p.t_bbtot_s for p in self.pipes]))

    @property
    def e_dyn_j(self) -> float:
        return float(sum(self.energy_parts.values()))


def _price(counts: RunCounts, target: Target, schedule: ScanTiming, loads: LinkLoads) -> _Priced:
    cost = target.cost
    parts = _step_parts(counts, target, loads)
    steps = _combine(counts, target, parts)
    pipes = [streaming_pipeline(*schedule.update_times(row), schedule.scanline_period_s)
             for row in steps]  # fmt: skip
    f = counts.frames
    k_cal = cost.energy_calibration
    layers, energy = [], {"synops": 0.0, "neuron_updates": 0.0, "spike_messages": 0.0, "hops": 0.0}
    for lc in counts.layers:
        g = lc.geometry
        updates = float(chip_neuron_updates(lc, target).sum())
        e = {
            "synops": lc.synops.sum() * cost.energy_synop_pj,
            "neuron_updates": updates * cost.energy_neuron_update_pj,
            "spike_messages": lc.messages.sum() * cost.energy_spike_in_tile_pj,
            "hops": lc.hops.sum() * cost.energy_tile_hop_pj,
        }
        e = {k: float(v) * k_cal * 1e-12 / f for k, v in e.items()}
        for k, v in e.items():
            energy[k] += v
        t = core_times(lc, target)
        core = np.maximum.reduce(list(t.values()))
        layers.append(
            LayerCost(
                name=g.name,
                kind=g.kind,
                shape=g.out_shape,
                neurons=g.neurons,
                cores=lc.cores,
                synops=float(lc.synops.sum()) / f,
                neuron_updates=updates / f,
                out_spikes=float(lc.out_spikes.sum()) / f,
                messages=float(lc.messages.sum()) / f,
                hops=float(lc.hops.sum()) / f,
                macs=lc.macs / f,
                acs=lc.acs / f,
                # what a GPU computes: one dense update per scanline (no flush steps), the
                # same updates the GPU rows count
                dense_macs=float(g.dense_macs) * schedule.num_scanlines,
                sparsity=lc.sparsity,
                time_s=float(core.max(axis=2).sum()) / f if core.shape[2] else 0.0,
                energy_j=float(sum(e.values())),
            )
        )
    run_time_s = float(steps.sum()) / f
    e_static = target.power.static_w_per_chip * _chips(counts) * run_time_s
    return _Priced(steps, parts, pipes, energy, layers, e_static, run_time_s)


def _chips(counts: RunCounts) -> int:
    return max((lc.chip_crossings_out.shape[-1] for lc in counts.layers), default=1)


def _ranges(value: _Priced, low: _Priced, high: _Priced) -> dict[str, tuple[float, float]]:
    """[low, high] of each modelled figure (T_Bb, T_BbTot s; E_dyn, E_static J; EDP J s) from
    the model at the two ends of its calibration runs' spread; each end holds the value."""
    out = {}
    for name, get in (("T_Bb", lambda p: p.t_bb_s), ("T_BbTot", lambda p: p.t_bbtot_s),
                      ("E_dyn", lambda p: p.e_dyn_j), ("E_static", lambda p: p.e_static),
                      ("EDP", lambda p: p.e_dyn_j * p.t_bbtot_s)):  # fmt: skip
        ends = (get(low), get(value), get(high))
        out[name] = (min(ends), max(ends))
    return out


def _bound_by(parts: dict[str, np.ndarray], loads: LinkLoads) -> list[str]:
    """Per step, the part that bounds it (a link bounds when it outlasts the slowest core's
    work plus the barrier); a chip link is named by its chips."""
    barrier = parts["barrier"]
    work = {k: v for k, v in parts.items() if k not in ("barrier", "chip links", "input link")}
    names = list(work) + ["chip links", "input link"]
    stacked = np.stack([*work.values(), parts["chip links"] - barrier,
                        parts["input link"] - barrier])  # fmt: skip
    which = stacked.argmax(axis=0)
    labels = []
    busiest = loads.seconds.argmax(axis=2) if loads.links else None
    for idx in np.ndindex(which.shape):
        name = names[which[idx]]
        if name == "chip links":
            name = _link_name(loads.links[int(busiest[idx])])
        labels.append(name)
    return labels


def _link_table(loads: LinkLoads) -> list[dict]:
    """Every loaded link, busiest first (mean per step): ``{from, to, messages_per_step,
    us_per_step}`` and the chips' board positions."""
    if not loads.links:
        return []
    msgs = loads.messages.reshape(-1, len(loads.links)).mean(axis=0)
    us = loads.seconds.reshape(-1, len(loads.links)).mean(axis=0) * 1e6
    order = np.lexsort((np.arange(len(us)), -us))
    out = []
    for i in order:
        if msgs[i] <= 0:
            continue
        a, b = loads.links[int(i)]
        # rounded off the float noise of the sparse sums (counts are whole in a run)
        out.append({"from": a, "to": b, "messages_per_step": round(float(msgs[i]), 6),
                    "us_per_step": round(float(us[i]), 6), "from_xyz": list(loads.positions[a]),
                    "to_xyz": list(loads.positions[b])})  # fmt: skip
    return out


def link_model(target: Target) -> dict:
    """What the chip links' pricing assumes, from the target file."""
    cost, board = target.cost, target.board
    return {
        "board_chips": board.chips,
        "arrangement_xyz": list(board.box),
        "arrangement_note": target.figure("board.arrangement").note
        if "arrangement" in target.figures.get("board", {})
        else "not given: the chips in a line",
        "links": "each chip to its neighbour along x, y and z, one directed link each way",
        "routing": board.routing + " (x, then y, then z)",
        "placement": "chips filled in layer order (the partitioner), chip k at the k-th "
        "position of a snake path through the board, so chips k and k + 1 are neighbours",
        "link_bytes_per_s": cost.chip_link_bytes_per_s,
        "graded_spike_bytes": cost.graded_spike_bytes,
        "binary_spike_bytes": cost.binary_spike_bytes,
        "graded_spikes_per_s": cost.chip_link_graded_spikes_per_s,
        "binary_spikes_per_s": cost.chip_link_binary_spikes_per_s,
        "message_rule": "one message per (spike, destination core on another chip), each "
        "over its own route; Loihi 2's rule is not published, the per-destination-chip rule is "
        "given beside it (if_one_message_per_destination_chip_us)",
        "source": target.sources.get(target.figure("cost.chip_link_bytes_per_s").source or "", ""),
    }


def input_path(counts: RunCounts, target: Target, parts: dict[str, np.ndarray]) -> dict:
    """What enters the board each step, over which link, at which rate (see the docs)."""
    msgs, where = input_messages(counts)
    cost = target.cost
    nbytes = _input_bytes(counts, target)
    entry = counts.entry_chip
    per_step = float(msgs.mean())
    common = {
        "messages_per_step": per_step,
        "message_bytes": nbytes,
        "rate_messages_per_s": cost.chip_link_bytes_per_s / nbytes,
        "us_per_step": float(parts["input link"].mean()) * 1e6,
    }
    if where == "adapter":
        path = {
            "placement": "adapter",
            "what": "the input layer's messages from an adapter off the board, one per "
            "destination core, into the first chip over the host link, then over the chip "
            "links to cores on other chips (in link_loads)",
        }
    else:
        path = {
            "placement": "cores",
            "what": "the input values a first layer on cores receives each step (none for an "
            "input driven by its bias), into the first chip over the host link; the layer's "
            "own spikes travel the mesh like any layer's",
        }
    return {
        **path,
        "link": f"host -> chip {entry}",
        **common,
        "rate_basis": "estimate: the host link's rate is not published; taken as a PIO chip "
        "link's (8 bits x 800 MHz, Intel's profiling script), at the message's bytes",
        "on_board_buffer": {
            "what": "Intel's benchmarks feed the input from a CyclicBuffer on the embedded CPUs "
            "(skip_layers=1: the input layer's encoding done ahead on the host): the same "
            "messages would be injected on the first chip, crossing no host link per step",
            "us_per_step": common["us_per_step"],
            "rate_basis": "estimate: the embedded CPUs' injection rate is not published; "
            "taken as the PIO link's",
        },
    }


FIGURES = [
    "cost.time_synop_ns",
    "cost.time_neuron_update_ns",
    "cost.time_synmem_word_ns",
    "cost.time_spike_ns",
    "cost.time_barrier_us",
    "cost.chip_link_bytes_per_s",
    "cost.graded_spike_bytes",
    "cost.binary_spike_bytes",
    "core.neuron_passes_cuba",
    "core.neuron_passes_sigma_delta",
    "core.neuron_updates_per_spike_cuba",
    "core.neuron_updates_per_spike_sigma_delta",
    "cost.energy_synop_pj",
    "cost.energy_neuron_update_pj",
    "cost.energy_spike_in_tile_pj",
    "cost.energy_tile_hop_pj",
    "cost.energy_calibration",
    "power.static_w_per_chip",
]


def estimate_neuromorphic(
    counts: RunCounts, target: Target, schedule: ScanTiming, backbone: str = "SCNet (streaming)"
) -> TargetResult:
    """Price a run's counts on a neuromorphic target (see the module docstring), at the target's
    figures and at both ends of its calibration ranges."""
    if target.kind != "neuromorphic":
        raise UserError(f"target {target.name} is {target.kind}, not neuromorphic")
    if counts.steps != schedule.num_steps:
        raise UserError(
            f"the run has {plural(counts.steps, 'step')} per frame, the schedule "
            f"{schedule.num_steps}"
        )
    loads = link_loads(counts, target)
    priced = _price(counts, target, schedule, loads)
    # a target without calibration ranges gives its figures none (not a range of zero width)
    ranged = target.ranged_figures
    ends = [_price(counts, target.calibration_end(e), schedule, loads) for e in ("low", "high")
            ] if ranged else []  # fmt: skip
    step_parts, steps = priced.parts, priced.steps
    labels = _bound_by(step_parts, loads)
    bound: dict[str, int] = {}
    for name in labels:
        bound[name] = bound.get(name, 0) + 1
    bound_note = ", ".join(f"{name} {n}" for name, n in bound.items())
    f = counts.frames
    chips = _chips(counts)
    mean_us = {k: round(float(v.mean()) * 1e6, 3) for k, v in step_parts.items()}
    table = _link_table(loads)
    if table:
        busiest = table[0]
        mean_us[f"busiest {_link_name((busiest['from'], busiest['to']))}"] = busiest["us_per_step"]
    per_chip = loads.seconds_chip_rule.max(axis=2) if loads.links else np.zeros(steps.shape)
    alt_links = np.maximum(per_chip, step_parts["input link"])
    alt_steps = np.maximum(_slowest_core(counts, target) + step_parts["barrier"], alt_links)
    alternative = {
        "chip links": round(float(per_chip.mean()) * 1e6, 3),
        "step": round(float(alt_steps.mean()) * 1e6, 3),
    }
    ranged_note = ", ".join(ranged) or "none: the target file has no calibration range"
    return TargetResult(
        target=target.name,
        kind=target.kind,
        backbone=backbone,
        t_bb_s=priced.t_bb_s,
        t_bbtot_s=priced.t_bbtot_s,
        e_dyn_j=priced.e_dyn_j,
        synops=counts.synops_per_frame,
        time_basis=MODELLED,
        energy_basis=MODELLED,
        sources=figure_sources(target, FIGURES),
        notes=[
            (
                "counts from the run's own spikes"
                if counts.basis == MEASURED
                else "counts expected at an ASSUMED activity (no run)"
            )
            + f"; time and energy per operation from {target.path.name}",
            f"{plural(sum(lc.cores for lc in counts.layers), 'core')} on "
            f"{plural(chips, 'chip')}; step time = slowest core + barrier (or the busiest chip "
            f"link, or the input link); steps bound by: {bound_note}",
            f"static energy {priced.e_static * 1e3:.4g} mJ per frame "
            f"({target.power.static_w_per_chip} W per chip x {plural(chips, 'chip')} x "
            f"{priced.run_time_s * 1e3:.4g} ms), not in E_dyn",
            f"ranges: the model at both ends of its calibration runs' spread ({ranged_note})",
        ],
        pipeline=priced.pipes[0] if len(priced.pipes) == 1 else _mean_pipeline(priced.pipes),
        macs=float(sum(lc.macs for lc in counts.layers)) / f,
        layers=priced.layers,
        energy_parts_j=priced.energy_parts,
        e_static_j=priced.e_static,
        step_parts_us=mean_us,
        counts_basis=counts.basis,
        link_rule_alternative_us=alternative,
        step_bound_by=bound,
        ranges=_ranges(priced, *ends) if ends else {},
        link_loads=table,
        link_model=link_model(target),
        input_path=input_path(counts, target, step_parts),
    )


def _mean_pipeline(pipes: Sequence[Pipeline]) -> Pipeline:
    return Pipeline(
        scanline_period_s=pipes[0].scanline_period_s,
        num_scanlines=pipes[0].num_scanlines,
        start_s=tuple(np.mean([p.start_s for p in pipes], axis=0)),
        finish_s=tuple(np.mean([p.finish_s for p in pipes], axis=0)),
        final_start_s=float(np.mean([p.final_start_s for p in pipes])),
        final_finish_s=float(np.mean([p.final_finish_s for p in pipes])),
    )


def host_update_time(dense_macs: Sequence[float], target: Target) -> float:
    """Modelled time of one dense update of layers with these MACs on a host target."""
    hc = target.host_cost
    rate = hc.peak_flops * hc.efficiency
    return float(sum(max(2.0 * m / rate, hc.kernel_overhead_us * 1e-6) for m in dense_macs))


def _host_figures(target: Target) -> list[str]:
    return [
        "compute.peak_flops",
        "compute.efficiency",
        "compute.kernel_overhead_us",
        "power.dynamic_w",
    ]


def estimate_host_streaming(
    dense_macs: Sequence[float],
    target: Target,
    schedule: ScanTiming,
    measured_update_s: float | None = None,
    backbone: str = "SCNet (streaming)",
    synops: float = 0.0,
) -> TargetResult:
    """The spiking backbone run densely, one single-step update per scanline (paper III-F1).

    ``dense_macs``: per layer MACs of one update. ``measured_update_s``: a time measured on this
    machine for one update (then the time is labelled measured).
    """
    if target.kind not in ("gpu", "cpu"):
        raise UserError(f"target {target.name} is {target.kind}, not a GPU/CPU host")
    hc = target.host_cost
    measured = measured_update_s is not None
    update = float(measured_update_s) if measured else host_update_time(dense_macs, target)
    # One dense update per scanline: no per-layer delay on a host, so no flush steps.
    pipe = streaming_pipeline([update] * schedule.num_scanlines, 0.0, schedule.scanline_period_s)
    notes = [f"{schedule.num_scanlines} dense single-step updates of {sum(dense_macs):.3g} MACs"]
    if measured:
        notes.append(f"update time measured on this machine: {update * 1e3:.3f} ms")
    return TargetResult(
        target=target.name,
        kind=target.kind,
        backbone=backbone,
        t_bb_s=pipe.t_bb_s,
        t_bbtot_s=pipe.t_bbtot_s,
        e_dyn_j=hc.dynamic_w * pipe.t_bb_s,
        synops=synops,
        time_basis=MEASURED if measured else MODELLED,
        energy_basis=MODELLED,
        sources=figure_sources(target, _host_figures(target)),
        notes=notes,
        pipeline=pipe,
        macs=float(sum(dense_macs)) * schedule.num_scanlines,
    )


def estimate_host_full_scan(
    dense_macs: Sequence[float],
    target: Target,
    schedule: ScanTiming,
    measured_forward_s: float | None = None,
    backbone: str = "dense full-scan reference",
) -> TargetResult:
    """A full-scan backbone: one dense forward after the whole scan is accumulated."""
    if target.kind not in ("gpu", "cpu"):
        raise UserError(f"target {target.name} is {target.kind}, not a GPU/CPU host")
    hc = target.host_cost
    measured = measured_forward_s is not None
    fwd = float(measured_forward_s) if measured else host_update_time(dense_macs, target)
    pipe = full_scan_pipeline(schedule.num_scanlines, fwd, schedule.scanline_period_s)
    notes = [f"one dense forward of {sum(dense_macs):.3g} MACs after the scan"]
    if measured:
        notes.append(f"forward time measured on this machine: {fwd * 1e3:.3f} ms")
    return TargetResult(
        target=target.name,
        kind=target.kind,
        backbone=backbone,
        t_bb_s=pipe.t_bb_s,
        t_bbtot_s=pipe.t_bbtot_s,
        e_dyn_j=hc.dynamic_w * pipe.t_bb_s,
        synops=0.0,
        time_basis=MEASURED if measured else MODELLED,
        energy_basis=MODELLED,
        sources=figure_sources(target, _host_figures(target)),
        notes=notes,
        pipeline=pipe,
        macs=float(sum(dense_macs)),
    )
