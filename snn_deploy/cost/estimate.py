"""Time and energy of a backbone on a target, from counts (neuromorphic) or MACs (GPU / CPU).

Neuromorphic (Loihi 2), per time step, in the structure of Timcheck et al. (2026): every core
works through its neuron updates, synaptic ops, synaptic-memory reads and spikes; the slowest
core and the barrier make the step, unless a chip-to-chip link is slower::

    t_core = max(neurons * t_update, synops * t_synop, words read * t_word, spikes sent * t_spike)
    t_link = max over chips of (messages the chip sends to other chips) / link rate
    t_in   = messages of an input adapter (an input layer off the cores) / link rate
    t_step = max(max over all cores of t_core + t_barrier, t_link, t_in)

A message crosses a chip link once per destination core on another chip (the rule of
``coremap``/``counts``; see ``docs/cost-model.md`` for why), at the link's graded or binary
rate by the sending layer's payload; an adapter's messages enter over the same kind of link.

Words read: each synaptic op belongs to a synaptic-memory row the core reads whole, so a core
reads ``synops * words_per_row / weights_per_row`` words (the rows of
``snn_deploy.compiler.resources``: a conv row holds the tile's output channels of one kernel tap
and input channel at the bits the core map stores per weight, a dense row one input's synapses
for the tile's neurons). A delta encoder of an input layer on cores works (and is priced) as
``core.input_encoder_units`` neurons. Beside the step, the row reports the chip links and the
step had a message crossed once per destination chip (the other, unpublished, rule).

Energy per frame: ``E_dyn = k * (SynOps*E_synop + neuron_updates*E_update +
messages*E_spike_in_tile + hops*E_hop)`` with ``k = cost.energy_calibration``, and, reported apart,
``E_static = power.static_w_per_chip * chips * frame run time``. Hop latency is pipelined behind
the per-core work and left out of ``t_step``.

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


def core_times(lc, target: Target) -> dict[str, np.ndarray]:
    """(frames, steps, cores) seconds of each kind of work on each core of one layer."""
    cost = target.cost
    shape = lc.synops_core.shape
    out = {
        "neuron updates": np.broadcast_to(
            lc.neurons_core[None, None, :]
            * neuron_units(lc.geometry, target)
            * cost.time_neuron_update_ns
            * 1e-9,
            shape,
        ),
        "synaptic ops": lc.synops_core * cost.time_synop_ns * 1e-9,
        "synaptic-memory reads": lc.synops_core
        * words_per_synop(lc, target)[None, None, :]
        * cost.time_synmem_word_ns
        * 1e-9,
    }
    if lc.out_spikes_core is not None:
        out["spikes sent"] = lc.out_spikes_core * cost.time_spike_ns * 1e-9
    return out


def neuromorphic_step_parts(counts: RunCounts, target: Target) -> dict[str, np.ndarray]:
    """(frames, steps) per step in seconds: the busiest core's time for each kind of work, the
    barrier and the busiest chip link; ``neuromorphic_step_times`` combines them."""
    parts: dict[str, np.ndarray] = {}
    for lc in counts.layers:
        for name, t in core_times(lc, target).items():
            worst = t.max(axis=2) if t.shape[2] else np.zeros(t.shape[:2])
            parts[name] = np.maximum(parts.get(name, 0.0), worst)
    shape = (counts.frames, counts.steps)
    parts["barrier"] = np.full(shape, target.cost.time_barrier_us * 1e-6)
    parts["chip links"] = _chip_link_time(counts, target)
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
    chip link when that is slower."""
    barrier = target.cost.time_barrier_us * 1e-6
    links = np.maximum(_chip_link_time(counts, target), _input_link_time(counts, target))
    return np.maximum(_slowest_core(counts, target) + barrier, links)


def _link_rate(lc, target: Target) -> float:
    """Messages per second a link carries for this layer's payload (graded or binary)."""
    graded = lc.geometry.out_message_bits > 0
    return (target.cost.chip_link_graded_spikes_per_s if graded
            else target.cost.chip_link_binary_spikes_per_s)  # fmt: skip


def _input_link_time(counts: RunCounts, target: Target) -> np.ndarray:
    """(frames, steps): an input adapter's messages over the link they enter the board by."""
    out = np.zeros((counts.frames, counts.steps))
    for lc in counts.layers:
        if lc.adapter_messages is not None and lc.adapter_messages.any():
            out = out + lc.adapter_messages / _link_rate(lc, target)
    return out


def _chip_link_time(
    counts: RunCounts, target: Target, crossings: str = "chip_crossings_out"
) -> np.ndarray:
    """(frames, steps): the busiest chip's outgoing chip-to-chip messages over the link rate
    (each chip sends over its own links; graded or binary spike rate by the layer's output).
    ``crossings``: the counts of the rule in use (one message per destination core), or
    ``chip_crossings_chip_out`` (one per destination chip) for the comparison."""
    total = None
    for lc in counts.layers:
        sent = getattr(lc, crossings)
        if sent is None or not sent.any():
            continue
        t = sent / _link_rate(lc, target)
        total = t if total is None else total + t
    if total is None:
        return np.zeros((counts.frames, counts.steps))
    return total.max(axis=2)


def estimate_neuromorphic(
    counts: RunCounts, target: Target, schedule: ScanTiming, backbone: str = "SCNet (streaming)"
) -> TargetResult:
    """Price a run's counts on a neuromorphic target (see the module docstring)."""
    if target.kind != "neuromorphic":
        raise UserError(f"target {target.name} is {target.kind}, not neuromorphic")
    if counts.steps != schedule.num_steps:
        raise UserError(
            f"the run has {plural(counts.steps, 'step')} per frame, the schedule "
            f"{schedule.num_steps}"
        )
    cost = target.cost
    step_parts = neuromorphic_step_parts(counts, target)
    steps = neuromorphic_step_times(counts, target)
    links = ("chip links", "input link")
    work = {k: v for k, v in step_parts.items() if k not in ("barrier", *links)}
    names = list(work) + list(links)
    # a link bounds the step when it outlasts the slowest core's work plus the barrier
    barrier = step_parts["barrier"]
    stacked = np.stack([*work.values(), *(step_parts[k] - barrier for k in links)])
    bound = np.bincount(stacked.argmax(axis=0).ravel(), minlength=len(names))
    bound_note = ", ".join(
        f"{name} {n}" for name, n in zip(names, bound.tolist(), strict=True) if n
    )
    pipes = [streaming_pipeline(*schedule.update_times(row), schedule.scanline_period_s)
             for row in steps]  # fmt: skip
    f = counts.frames
    k_cal = cost.energy_calibration
    layers, parts = [], {"synops": 0.0, "neuron_updates": 0.0, "spike_messages": 0.0, "hops": 0.0}
    for lc in counts.layers:
        g = lc.geometry
        e = {
            "synops": lc.synops.sum() * cost.energy_synop_pj,
            "neuron_updates": lc.neuron_updates.sum()
            * neuron_units(g, target)
            * cost.energy_neuron_update_pj,
            "spike_messages": lc.messages.sum() * cost.energy_spike_in_tile_pj,
            "hops": lc.hops.sum() * cost.energy_tile_hop_pj,
        }
        e = {k: float(v) * k_cal * 1e-12 / f for k, v in e.items()}
        for k, v in e.items():
            parts[k] += v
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
                neuron_updates=float(lc.neuron_updates.sum()) / f,
                out_spikes=float(lc.out_spikes.sum()) / f,
                messages=float(lc.messages.sum()) / f,
                hops=float(lc.hops.sum()) / f,
                macs=lc.macs / f,
                acs=lc.acs / f,
                dense_macs=float(g.dense_macs) * schedule.num_steps,
                sparsity=lc.sparsity,
                time_s=float(core.max(axis=2).sum()) / f if core.shape[2] else 0.0,
                energy_j=float(sum(e.values())),
            )
        )
    chips = max((lc.chip_crossings_out.shape[-1] for lc in counts.layers), default=1)
    run_time_s = float(steps.sum()) / f
    e_static = target.power.static_w_per_chip * chips * run_time_s
    figures = [
        "cost.time_synop_ns",
        "cost.time_neuron_update_ns",
        "cost.time_synmem_word_ns",
        "cost.time_spike_ns",
        "cost.time_barrier_us",
        "cost.chip_link_graded_spikes_per_s",
        "cost.chip_link_binary_spikes_per_s",
        "cost.energy_synop_pj",
        "cost.energy_neuron_update_pj",
        "cost.energy_spike_in_tile_pj",
        "cost.energy_tile_hop_pj",
        "cost.energy_calibration",
        "power.static_w_per_chip",
    ]
    mean_us = {k: round(float(v.mean()) * 1e6, 3) for k, v in step_parts.items()}
    per_chip = _chip_link_time(counts, target, "chip_crossings_chip_out")
    alt_links = np.maximum(per_chip, step_parts["input link"])
    alt_steps = np.maximum(_slowest_core(counts, target) + barrier, alt_links)
    alternative = {
        "chip links": round(float(per_chip.mean()) * 1e6, 3),
        "step": round(float(alt_steps.mean()) * 1e6, 3),
    }
    return TargetResult(
        target=target.name,
        kind=target.kind,
        backbone=backbone,
        t_bb_s=float(np.mean([p.t_bb_s for p in pipes])),
        t_bbtot_s=float(np.mean([p.t_bbtot_s for p in pipes])),
        e_dyn_j=float(sum(parts.values())),
        synops=counts.synops_per_frame,
        time_basis=MODELLED,
        energy_basis=MODELLED,
        sources=figure_sources(target, figures),
        notes=[
            (
                "counts from the run's own spikes"
                if counts.basis == MEASURED
                else "counts expected at an ASSUMED activity (no run)"
            )
            + f"; time and energy per operation from {target.path.name}",
            f"{plural(sum(lc.cores for lc in counts.layers), 'core')} on {plural(chips, 'chip')}; "
            "step time = "
            f"slowest core + barrier (or the busiest chip link); steps bound by: {bound_note}",
            f"static energy {e_static * 1e3:.4g} mJ per frame ({target.power.static_w_per_chip} W "
            f"per chip x {plural(chips, 'chip')} x {run_time_s * 1e3:.4g} ms), not in E_dyn",
        ],
        pipeline=pipes[0] if len(pipes) == 1 else _mean_pipeline(pipes),
        macs=float(sum(lc.macs for lc in counts.layers)) / f,
        layers=layers,
        energy_parts_j=parts,
        e_static_j=e_static,
        step_parts_us=mean_us,
        counts_basis=counts.basis,
        link_rule_alternative_us=alternative,
        step_bound_by={n: int(b) for n, b in zip(names, bound.tolist(), strict=True) if b},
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
