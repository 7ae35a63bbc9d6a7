"""Time and energy of a backbone on a target, from counts (neuromorphic) or MACs (GPU / CPU).

Neuromorphic (Loihi 2), per time step, as Intel's own Loihi 2 profiling scripts do::

    t_core = max(synops_core * t_synop, neurons_core * t_update)
    t_link = max over chips of (messages the chip sends to other chips) / link rate
    t_step = max(t_barrier, max over all cores of t_core, t_link)

and per frame ``E_dyn = SynOps*E_synop + neuron_updates*E_update + messages*E_spike_in_tile +
hops*E_hop`` (dynamic energy only: no static or idle power, as in the paper's Table VII). Hop
latency is pipelined behind the per-core work and left out of ``t_step``.

Host (GPU / CPU), dense: every scanline update computes every layer in full (a GPU cannot skip
silent neurons; paper III-F1), ``t_layer = max(2*MACs / (peak*efficiency), kernel overhead)`` or a
time measured on this machine; ``E_dyn = dynamic power * T_Bb``.

The scan's timing (T_Bb, T_BbTot, missed slots) comes from ``schedule``. EDP = E_dyn * T_BbTot.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from snn_deploy.cost.counts import RunCounts
from snn_deploy.errors import UserError
from snn_deploy.targets import Target
from snn_deploy.timeline import Pipeline, ScanTiming, full_scan_pipeline, streaming_pipeline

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

    @property
    def edp_js(self) -> float:
        return self.e_dyn_j * self.t_bbtot_s

    @property
    def missed_slots(self) -> tuple[int, ...]:
        return self.pipeline.missed_slots if self.pipeline is not None else ()


def _sources(target: Target, dotted: Sequence[str]) -> dict[str, str]:
    out = {}
    for d in dotted:
        fig = target.figure(d)
        label = target.sources.get(fig.source, "") if fig.source else ""
        out[d] = f"{fig.value} ({'estimate; ' if fig.estimate else ''}{label or 'no source'})"
    return out


def neuromorphic_step_parts(counts: RunCounts, target: Target) -> dict[str, np.ndarray]:
    """(frames, steps) per step: the barrier, the slowest core's work and the busiest chip
    link, in seconds; the step time is their maximum."""
    cost = target.neuro_cost
    t_syn, t_upd = cost.time_synop_ns * 1e-9, cost.time_neuron_update_ns * 1e-9
    core = np.zeros((counts.frames, counts.steps))
    for lc in counts.layers:
        work = np.maximum(lc.synops_core * t_syn, lc.neurons_core[None, None, :] * t_upd)
        core = np.maximum(core, work.max(axis=2))
    barrier = np.full(core.shape, cost.time_barrier_us * 1e-6)
    return {"barrier": barrier, "cores": core, "chip links": _chip_link_time(counts, target)}


def neuromorphic_step_times(counts: RunCounts, target: Target) -> np.ndarray:
    """(frames, steps) step times in seconds: the slowest core, at least the barrier."""
    parts = neuromorphic_step_parts(counts, target)
    return np.maximum.reduce(list(parts.values()))


def _chip_link_time(counts: RunCounts, target: Target) -> np.ndarray:
    """(frames, steps): the busiest chip's outgoing chip-to-chip messages over the link rate
    (each chip sends over its own links; graded or binary spike rate by the layer's output)."""
    total = None
    for lc in counts.layers:
        if not lc.chip_crossings.any():
            continue
        key = "graded" if lc.geometry.out_message_bits > 0 else "binary"
        rate = float(target.value(f"cost.chip_link_{key}_spikes_per_s"))
        t = lc.chip_crossings_out / rate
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
            f"the run has {counts.steps} steps per frame, the schedule {schedule.num_steps}"
        )
    cost = target.neuro_cost
    step_parts = neuromorphic_step_parts(counts, target)
    steps = np.maximum.reduce(list(step_parts.values()))
    stacked = np.stack(list(step_parts.values()))
    bound = np.bincount(stacked.argmax(axis=0).ravel(), minlength=len(step_parts))
    bound_note = ", ".join(
        f"{name} {n}" for name, n in zip(step_parts, bound.tolist(), strict=True) if n
    )
    pipes = [streaming_pipeline(*schedule.update_times(row), schedule.scanline_period_s)
             for row in steps]  # fmt: skip
    t_syn, t_upd = cost.time_synop_ns * 1e-9, cost.time_neuron_update_ns * 1e-9
    f = counts.frames
    layers, parts = [], {"synops": 0.0, "neuron_updates": 0.0, "spike_messages": 0.0, "hops": 0.0}
    for lc in counts.layers:
        g = lc.geometry
        e = {
            "synops": lc.synops.sum() * cost.energy_synop_pj * 1e-12 / f,
            "neuron_updates": lc.neuron_updates.sum() * cost.energy_neuron_update_pj * 1e-12 / f,
            "spike_messages": lc.messages.sum() * cost.energy_spike_in_tile_pj * 1e-12 / f,
            "hops": lc.hops.sum() * cost.energy_tile_hop_pj * 1e-12 / f,
        }
        for k, v in e.items():
            parts[k] += float(v)
        core = np.maximum(lc.synops_core * t_syn, lc.neurons_core[None, None, :] * t_upd)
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
                time_s=float(core.max(axis=2).sum()) / f,
                energy_j=float(sum(e.values())),
            )
        )
    figures = [
        "cost.time_synop_ns",
        "cost.time_neuron_update_ns",
        "cost.time_barrier_us",
        "cost.energy_synop_pj",
        "cost.energy_neuron_update_pj",
        "cost.energy_spike_in_tile_pj",
        "cost.energy_tile_hop_pj",
    ]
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
        sources=_sources(target, figures),
        notes=[
            "counts from the run's own spikes; time and energy per operation from "
            f"{target.path.name}",
            f"{sum(lc.cores for lc in counts.layers)} cores; step time = max(barrier, slowest "
            f"core, busiest chip link); steps bound by: {bound_note}",
        ],
        pipeline=pipes[0] if len(pipes) == 1 else _mean_pipeline(pipes),
        macs=float(sum(lc.macs for lc in counts.layers)) / f,
        layers=layers,
        energy_parts_j=parts,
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
        notes.append(f"update time measured on this machine: {update * 1e3:.3f} ms (fastest run)")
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
        sources=_sources(target, _host_figures(target)),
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
        notes.append(f"forward time measured on this machine: {fwd * 1e3:.3f} ms (fastest run)")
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
        sources=_sources(target, _host_figures(target)),
        notes=notes,
        pipeline=pipe,
        macs=float(sum(dense_macs)),
    )
