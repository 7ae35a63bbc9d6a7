"""The energy command's work: real activity -> counts -> every target's row -> the report.

Three entry points:

- ``deployment_report(deploy, data, frames)``: a compiled DEPLOY on frames of a KITTI tree. The
  bit-exact emulator runs the backbone (the deployed integers, Lava's timing) and the counter
  sees every layer's spikes; the board of the manifest (unless targets are given) is priced from
  those counts and the compiler's core map, the GPU/CPU targets from the dense MACs (CPU: timed
  here), the dense full-scan reference from its own MACs (CPU: timed here); Table VI from the
  same run.
- ``netx_report(net, input_npy, ...)``: any lava-dl netx file with its input (spikes with a
  trailing time axis, or an input layer's bias); the core map comes from the compiler's
  partitioner and there is no sensor time line (steps back to back).
- ``activity_report(net, activity, steps)``: any netx file (CUBA or sigma-delta, dense or conv)
  at an *assumed* activity (the fraction of each layer's neurons sending a message per step),
  without an input and without the emulator: the counter's expected counts on the partitioner's
  core map, then the same pricing.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from snn_deploy.baselines.people_rfc import process_points, warm_imports
from snn_deploy.compiler.netx_layers import partition_geometry, read_netx_layers
from snn_deploy.compiler.partition import CoreMap, partition, place_input_layer
from snn_deploy.cost.coremap import CoreSlices
from snn_deploy.cost.counts import ActivityCounter, RunCounts
from snn_deploy.cost.estimate import (
    MEASURED,
    TargetResult,
    estimate_host_full_scan,
    estimate_host_streaming,
    estimate_neuromorphic,
    figure_sources,
)
from snn_deploy.cost.tables import build_report
from snn_deploy.deploy import manifest_input_shape
from snn_deploy.emulator import Emulator
from snn_deploy.emulator.inputs import load_netx_input
from snn_deploy.encoding.metrics import m_feat_bits, sensor_footprint
from snn_deploy.errors import UserError
from snn_deploy.fsutil import read_text
from snn_deploy.netx import LayerGeometry, NetxNetwork, layer_name
from snn_deploy.parallel import Workers, absolute, map_frames
from snn_deploy.runtime.full_scan import FullScanReference, time_dense_netx_update
from snn_deploy.runtime.run import (
    DEFAULT_REPEATS,
    DEFAULT_THREADS,
    load_average,
    spread,
    spread_note,
    torch_threads,
)
from snn_deploy.runtime.session import open_deployment
from snn_deploy.targets import Target, load_target
from snn_deploy.timeline import ScanTiming
from snn_deploy.wording import plural

DEFAULT_TARGETS = ("loihi2", "agx-orin-15w", "rtx2080", "cpu")
HOST_TARGETS = DEFAULT_TARGETS[1:]  # beside a deployment's own board


def load_targets(names: Sequence[str]) -> list[Target]:
    return [load_target(n) for n in names]  # loading checks every figure, before any work


def count_emulated(
    geometry: list[LayerGeometry],
    core_map: CoreSlices,
    emulator,
    frames_inputs: Sequence[np.ndarray | None],
    num_steps: int,
    taps: Sequence[int] = (),
    input_bias: np.ndarray | None = None,
    progress: bool = False,
) -> RunCounts:
    """Run every frame's input (Lava input shape + (T,), or None with ``input_bias``) through
    ``emulator`` for ``num_steps`` steps and count its operations."""
    from tqdm import tqdm

    counter = ActivityCounter(geometry, core_map, taps)
    for inp in tqdm(frames_inputs, desc="activity (emulator)", unit="frame", file=sys.stderr,
                    disable=not progress):  # fmt: skip
        _count_frame(counter, geometry, emulator, inp, num_steps, input_bias)
    return counter.result()


class ActivityFrame:
    """One frame of a DEPLOY through the emulator, its operations counted -> the counter's
    frame (``ActivityCounter.finished_frames``). The deployment and its emulator are opened at
    the first frame, in the process that runs it (a worker receives this object, not its
    state)."""

    def __init__(self, deploy_dir, data, split: str) -> None:
        self.args = (absolute(deploy_dir), absolute(data), split)

    def __getstate__(self) -> dict:
        return {"args": self.args}

    @cached_property
    def _opened(self):
        deploy_dir, data, split = self.args
        session = open_deployment(deploy_dir, data, split=split)
        dep = session.deployment
        core_map = CoreSlices.from_partition(
            CoreMap.from_dict(dep.manifest.core_map.model_dump()), dep.network.geometry
        )
        # sparse mode: the same integers as dense, from the event-driven C kernels (a frame of
        # few events on a large grid steps only the pixels they reach)
        return session, core_map, dep.emulator("cpu", "sparse")

    def __call__(self, frame_id: str) -> list:
        session, core_map, emu = self._opened
        dep = session.deployment
        graded = dep.graded_input(session.encode(session.dataset.load(frame_id)))
        taps = [t.layer for t in dep.taps]
        geometry = dep.network.geometry
        counter = ActivityCounter(geometry, core_map, taps)
        _count_frame(counter, geometry, emu, graded, dep.schedule.num_steps)
        return counter.finished_frames()


def _count_frame(counter, geometry, emulator, inp, num_steps, input_bias=None) -> None:
    """One frame's input through ``emulator``, every step's operations counted."""
    trace = emulator.run(num_steps, input_spikes=inp, input_bias=input_bias, record=("s",))
    counter.begin_frame()
    for t in range(num_steps):
        x = np.zeros(geometry[0].in_shape) if inp is None else inp[..., t % inp.shape[-1]]
        counter.observe(x, [layer.s[..., t] for layer in trace.layers])
    counter.end_frame()


@dataclass(frozen=True)
class Measured:
    """A time measured on this CPU as `run` measures: every timed run (s), on `run`'s torch
    threads, and the load it was taken at; rows use the median."""

    what: str
    runs_s: tuple[float, ...]
    load: dict

    @property
    def median_s(self) -> float:
        return float(np.median(self.runs_s))

    def note(self) -> str:
        return spread_note(self.what, self.runs_s, self.load)

    def as_dict(self) -> dict:
        return {"what": self.what, "runs": len(self.runs_s),
                "ms": spread([r * 1e3 for r in self.runs_s]), "load_average": self.load,
                "torch_threads": DEFAULT_THREADS}  # fmt: skip


def _measured_row(row: TargetResult, measured: Measured | None) -> TargetResult:
    """A row whose time was measured, with the note on its spread and load."""
    if measured is not None and row.time_basis == MEASURED:
        row.notes.append(measured.note())
    return row


def _host_rows(
    targets: Sequence[Target],
    dense_macs: list[int],
    schedule: ScanTiming,
    measured_update: Measured | None,
    synops: float,
) -> list[TargetResult]:
    rows = []
    for t in targets:
        if t.kind == "neuromorphic":
            continue
        is_measured = measured_update is not None and t.host_cost.time_basis == MEASURED
        measured = measured_update.median_s if is_measured else None
        row = estimate_host_streaming(dense_macs, t, schedule, measured, synops=synops)
        rows.append(_measured_row(row, measured_update))
    return rows


def _measure_dense_update(geometry, repeats: int = DEFAULT_REPEATS) -> Measured:
    """One dense single-step update of these layers, timed ``repeats`` times on this CPU."""
    with torch_threads(DEFAULT_THREADS):
        runs = time_dense_netx_update(geometry, repeats=repeats)
    return Measured("one dense single-step update", tuple(runs), load_average())


def check_core_map_fits(core_map: CoreSlices, target: Target, board: str) -> None:
    """A neuromorphic ``target`` other than the DEPLOY's ``board`` is priced on the DEPLOY's own
    core map: refused, naming the cores, where that map does not fit the target's board (as
    ``compile`` and ``partition`` refuse a network that needs more cores)."""
    per_chip = target.chip.usable_neuro_cores
    used: dict[int, int] = {}
    for cores in core_map.layers:
        for c in cores:
            used[c.chip] = used.get(c.chip, 0) + 1
    busiest = max(used.values(), default=0)
    if len(used) <= target.board.chips and busiest <= per_chip:
        return
    raise UserError(
        f"the deployment's core map (compiled for {board}) uses {core_map.num_cores} neuro cores "
        f"on {plural(len(used), 'chip')}, up to {busiest} on one, but target {target.name} has "
        f"{plural(target.board.chips, 'chip')} x {per_chip} usable cores = "
        f"{target.usable_cores}: it "
        f"does not fit; compile it for {target.name} (`snn-deploy compile --target "
        f"{target.name}`) or price a larger board"
    )


def deployment_targets(manifest_target: str) -> tuple[str, ...]:
    """What ``energy DEPLOY`` prices without ``--target``: the board the DEPLOY was compiled
    for (its manifest's ``target``) and the host rows."""
    return (manifest_target, *(t for t in HOST_TARGETS if t != manifest_target))


def deployment_report(
    deploy_dir: str | os.PathLike,
    data: str | os.PathLike,
    frames: int | None = 2,
    target_names: Sequence[str] | None = None,
    split: str = "all",
    progress: bool = True,
    baseline: bool = False,
    exact_frames: bool = False,
    repeats: int = DEFAULT_REPEATS,
    workers: Workers | None = None,
) -> dict:
    """Table VII / VI for a DEPLOY on frames of ``data``; see the module docstring.
    ``exact_frames``: ``frames`` was asked for, so a split with fewer is refused (else the
    split's frames up to ``frames``); ``repeats``: timed runs of each figure measured on this
    CPU; ``workers``: where the emulated frames run (``snn_deploy.parallel``): the counts are
    the same whatever the workers, the measured times are taken in this process after them."""
    session = open_deployment(deploy_dir, data, split=split)
    dep, sched = session.deployment, session.deployment.schedule
    board = dep.manifest.target
    if target_names is None:
        try:
            targets = load_targets(deployment_targets(board))
        except UserError as exc:
            raise UserError(
                f"{deploy_dir}: compiled for target '{board}', which cannot be loaded by name "
                f"({exc}); give --target"
            ) from None
    else:
        targets = load_targets(target_names)
    ds = session.dataset
    ids = session.frame_ids(frames, exact=exact_frames)
    dt, dt_source = session.scanline_period
    schedule = ScanTiming(sched.num_scanlines, sched.steps_per_scanline, sched.flush_steps, dt)

    geometry = dep.network.geometry
    core_map = CoreSlices.from_partition(
        CoreMap.from_dict(dep.manifest.core_map.model_dump()), geometry
    )
    for t in targets:  # before any work
        if t.kind == "neuromorphic" and t.name != board:
            check_core_map_fits(core_map, t, board)
    taps = [t.layer for t in dep.taps]
    # the emulated activity, frame by frame wherever the frames run (snn_deploy.parallel),
    # summed in frame order; what is timed below runs here, one frame at a time
    counter = ActivityCounter(geometry, core_map, taps)
    work = ActivityFrame(deploy_dir, data, split)
    for frames_counts in map_frames(work, ids, workers, "activity (emulator)", progress):
        counter.add_frames(frames_counts)
    counts = counter.result()
    clouds = [session.encode(ds.load(fid)) for fid in ids]

    streaming: list[TargetResult] = []
    for t in targets:
        if t.kind == "neuromorphic":
            row = estimate_neuromorphic(counts, t, schedule)
            if t.name != board:
                row.notes.append(f"priced on the core map compiled for {board}")
            streaming.append(row)
    dense_macs = [g.dense_macs for g in geometry]
    measured_update = _measure_dense_update(geometry, repeats)
    streaming += _host_rows(targets, dense_macs, schedule, measured_update, counts.synops_per_frame)

    # The dense full-scan reference: its own MACs; timed on this CPU.
    reference = FullScanReference(dep.recipe, "cpu")
    ref_timings, nonzero = [], []
    with torch_threads(DEFAULT_THREADS):
        for cloud in clouds:
            timing, _, nz = reference.run(cloud, repeats=repeats)
            ref_timings.append(timing)
            nonzero.append(nz)
    ref_macs = [m for _, m in ref_timings[0].backbone_macs]
    ref_measured = Measured("the dense full-scan backbone forward",
                            tuple(r for t in ref_timings for r in t.backbone_runs_s),
                            load_average())  # fmt: skip
    dense_rows = []
    for t in targets:
        if t.kind == "neuromorphic":
            continue
        measured = ref_measured.median_s if t.host_cost.time_basis == MEASURED else None
        row = estimate_host_full_scan(ref_macs, t, schedule, measured)
        dense_rows.append(_measured_row(row, ref_measured))

    baseline_rows, baseline_measured = [], None
    if baseline:
        baseline_rows, baseline_measured = _baseline_rows(ds, ids, targets, repeats)
    timings = {"dense_update": measured_update, "dense_reference_backbone": ref_measured,
               "baseline": baseline_measured}  # fmt: skip

    taps_elements = sum(int(np.prod(t.shape)) for t in dep.taps)
    tap_spikes = sum(float(counts.layers[t.layer].host_spikes.sum()) for t in dep.taps)
    sensors = [sensor_footprint(c.points_per_scanline) for c in clouds]
    table_vi = {
        "SCNet (streaming)": {
            "sparsity": counts.spiking_sparsity,
            "macs": sum(lc.macs for lc in counts.layers) / counts.frames,
            "acs": sum(lc.acs for lc in counts.layers) / counts.frames,
            "m_sensor_bytes": float(np.mean([s.scanline_mean_bytes for s in sensors])),
            "m_sensor_basis": "mean scanline packet, 196 bits per point",
            "m_feat_bytes": m_feat_bits(num_spikes=int(round(tap_spikes / counts.frames))) / 8,
            "m_feat_basis": "tap spikes over the scan x 48 bits",
            "basis": MEASURED,
        },
        "dense full-scan reference": {
            "sparsity": 1.0 - float(np.mean(nonzero)) / taps_elements,
            "macs": float(sum(ref_macs)),
            "acs": 0.0,
            "m_sensor_bytes": float(np.mean([s.full_bytes for s in sensors])),
            "m_sensor_basis": "full scan, 196 bits per point",
            "m_feat_bytes": m_feat_bits(num_dense_elements=int(round(np.mean(nonzero)))) / 8,
            "m_feat_basis": "nonzero tap elements x 80 bits (untrained weights unless given)",
            "basis": MEASURED,
        },
    }
    network = {
        "name": Path(deploy_dir).name,
        "deploy": str(deploy_dir),
        "checkpoint": dep.manifest.checkpoint.model_dump(),
        "frames": counts.frames,
        "frame_ids": ids,
        "steps_per_frame": counts.steps,
        "num_scanlines": schedule.num_scanlines,
        "flush_steps": schedule.flush_steps,
        "scanline_period_ms": dt * 1e3,
        "scanline_period_source": dt_source,
        "cores": core_map.num_cores,
        "board": board,
        "activity_source": "snn_deploy.emulator (bit-exact with Lava fixed_pt)",
        "dense_update_measured_ms": measured_update.median_s * 1e3,
        "measured_times": {k: m.as_dict() for k, m in timings.items() if m is not None},
    }
    return build_report(network, streaming, dense_rows, baseline_rows, table_vi)


def _baseline_rows(ds, ids, targets, repeats: int = DEFAULT_REPEATS):
    """The classical Random Forest people detector's per-frame CPU time (ground removal,
    segmentation, features; measured ``repeats`` times per frame) priced on the CPU target,
    and that measurement."""
    cpu = [t for t in targets if t.kind == "cpu"]
    if not cpu:
        return [], None
    warm_imports()
    runs = []
    for fid in ids:
        frame = ds.load(fid)
        people = [o.to_lidar_box(frame.calib) for o in frame.objects if o.cls == "Pedestrian"]
        for _ in range(repeats):
            seg = process_points(frame.points, np.array(people).reshape(-1, 7), frame_id=fid)
            s = seg.stage_ms
            runs.append((s["ground_removal"] + s["segmentation"] + s["features"]) / 1e3)
    measured = Measured("the people detector's stages per frame", tuple(runs), load_average())
    t = measured.median_s
    target = cpu[0]
    rows = [
        TargetResult(
            target=target.name,
            kind=target.kind,
            backbone="people RF (classical)",
            t_bb_s=t,
            t_bbtot_s=t,
            e_dyn_j=target.host_cost.dynamic_w * t,
            synops=0.0,
            time_basis=MEASURED,
            energy_basis="modelled",
            sources=figure_sources(target, ["power.dynamic_w"]),
            notes=[
                "ground removal + segmentation + 75-d features per frame, measured; the "
                "forest's predict is excluded (it needs a trained model)",
                "a full-scan pipeline: T_BbTot counts from the end of the scan",
                measured.note(),
            ],
        )  # fmt: skip
    ]
    return rows, measured


def netx_report(
    net: str | os.PathLike,
    input_npy: str | os.PathLike,
    num_steps: int | None = None,
    input_message_bits: int | None = None,
    target_names: Sequence[str] = DEFAULT_TARGETS,
    progress: bool = True,
    input_layer: str | None = None,
    repeats: int = DEFAULT_REPEATS,
    reset_interval: int | None = None,
    reset_offset: int = 0,
    num_layers: int | None = None,
) -> dict:
    """Table VII for any netx file driven by ``input_npy`` (see the module docstring); the
    input is read by :func:`snn_deploy.emulator.inputs.load_netx_input` (shapes, message width,
    graded values) with netx's ``reset_interval`` / ``reset_offset`` / ``num_layers``, as
    ``emulate`` and ``verify`` read it."""
    shape = manifest_input_shape(Path(net).parent)  # a DEPLOY's backbone.net: its manifest's
    inp = load_netx_input(net, input_npy, num_steps, input_message_bits, reset_interval,
                          reset_offset, num_layers, shape)  # fmt: skip
    path, network, steps = inp.path, inp.network, inp.num_steps
    frames_inputs, bias = [inp.spikes], inp.bias
    targets = load_targets(target_names)
    layers, core_map = _netx_layers(network, _placing_target(targets), input_layer)
    emu = Emulator.from_network(network)
    counts = count_emulated(layers, core_map, emu, frames_inputs, steps, input_bias=bias,
                            progress=progress)  # fmt: skip
    doc = {
        "input": str(path),
        "input_kind": inp.kind,
        "activity_source": "snn_deploy.emulator (bit-exact with Lava fixed_pt)",
        "netx_keywords": {
            "reset_interval": network.reset_interval,
            "reset_offset": network.reset_offset,
            "num_layers": network.num_layers,
        },  # fmt: skip
    }
    return _price_netx(net, layers, core_map, counts, targets, doc, repeats)


def activity_report(
    net: str | os.PathLike,
    activity: str,
    num_steps: int = 1,
    target_names: Sequence[str] = DEFAULT_TARGETS,
    input_layer: str | None = None,
    num_layers: int | None = None,
    repeats: int = DEFAULT_REPEATS,
) -> dict:
    """Table VII for any netx file at an assumed activity (see the module docstring):
    ``activity`` is a fraction in [0, 1] for every layer, or a JSON file of one per layer
    (:func:`parse_activity`); ``num_layers``: netx's, the first N blocks of the file."""
    if num_steps < 1:
        raise UserError(f"--steps must be >= 1, got {num_steps}")
    targets = load_targets(target_names)
    placing = _placing_target(targets)
    layers, notes = read_netx_layers(net, None, placing.bits.weight, num_layers)
    layers, core_map = _core_map(layers, placing, input_layer)
    input_rate, rates, description = parse_activity(activity, layers)
    counter = ActivityCounter(layers, core_map)
    counter.observe_rates(input_rate, rates, steps=num_steps)
    counts = counter.result()
    doc = {
        "input": None,
        "input_kind": "none: activity assumed",
        "activity_source": "assumed (no run): " + description,
        "activity": {
            "assumed": True,
            "description": description,
            "input_rate": input_rate,
            "rates": {g.name: r for g, r in zip(layers, rates, strict=True)},
            "synops_rule": "input activity x MACs per conv layer (every event against its "
            "layer's nominal fan-out, taps into the padding included, as activity estimates "
            "count them); a run counts only the taps that land on neurons",
            "SynOps_in_bounds": {
                "value": counts.synops_in_bounds_per_frame,
                "unit": "ops/frame",
                "basis": "assumed",
            },
        },
        "notes": notes,
    }
    return _price_netx(net, layers, core_map, counts, targets, doc, repeats)


INPUT_KEY = "input"  # --activity's key for the events arriving at layer0 of a file without an
# input layer


def is_activity_file(spec: str) -> bool:
    """Whether ``--activity`` names a JSON file (anything that is not a number)."""
    try:
        float(spec)
    except ValueError:
        return True
    return False


def _read_activity_json(spec: str):
    try:
        return json.loads(read_text(spec, "activity file"))
    except json.JSONDecodeError as exc:
        raise UserError(f"{spec}: not valid JSON ({exc})") from None
    except RecursionError:
        raise UserError(f"{spec}: JSON nested too deep; give a number, a list or an object of "
                        "numbers") from None  # fmt: skip


def activity_key(key: str, names: Sequence[str]) -> str | None:
    """The layer an ``--activity`` object's key names: ``layerN`` or ``N`` alone (the same
    layer, :func:`snn_deploy.netx.layer_name`), or ``"input"``; None for no layer."""
    key = str(key)
    if key == INPUT_KEY:
        return key
    if key.isdigit() and key.isascii():
        key = layer_name(int(key))
    return key if key in names else None


def parse_activity(spec: str, layers: Sequence[LayerGeometry]) -> tuple[float, list[float], str]:
    """``--activity``: a number in [0, 1] (every layer, and the input of a network without an
    input layer), or a JSON file holding a number, a list with one number per layer, or an
    object of layer -> number, keyed by the layer's name (``layerN``, as partition prints it)
    or by ``N`` alone, the same layer. A network without an input layer also needs the rate of
    the events arriving at layer0, ``"input"`` (an object; a list cannot hold it); on one with
    an input layer its bias or adapter drives it, so ``"input"`` would have no effect and is
    refused. Every layer missing is named at once. Returns (input rate, rates, description)."""
    try:
        value = float(spec)
        where = "--activity"
    except ValueError:
        where = str(spec)
        value = _read_activity_json(spec)
    names = [g.name for g in layers]
    has_input = layers[0].kind == "input"
    if isinstance(value, bool) or not isinstance(value, (int, float, list, dict)):
        raise UserError(f"{where}: activity must be a number, a list or an object of numbers")
    extra = None
    if isinstance(value, (int, float)):
        rates = [value] * len(layers)
        extra = None if has_input else value
        also = "" if has_input else " (and of the input arriving at layer0)"
        description = f"{value:g} of every layer's neurons{also} send a message per step"
    elif isinstance(value, list):
        if len(value) != len(layers):
            raise UserError(f"{where}: {len(value)} rates for {len(layers)} layers ({names})")
        if not has_input:
            raise UserError(
                f"{where}: {names[0]} is not an input layer, so the rate of the events arriving "
                f'at it is needed too: give an object {{"{INPUT_KEY}": R, "{names[0]}": R, ...}}'
            )
        rates = list(value)
        description = f"per layer from {where}"
    else:
        rates, extra = _rates_by_key(value, names, has_input, where)
        description = f"per layer from {where}"
    checked = [*zip(names, rates, strict=True)] + ([] if extra is None else [(INPUT_KEY, extra)])
    for name, r in checked:
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not 0.0 <= r <= 1.0:
            raise UserError(f"{where}: activity of {name} must be a number in [0, 1], got {r!r}")
    input_rate = 0.0 if extra is None else float(extra)
    return input_rate, [float(r) for r in rates], description


def _rates_by_key(value: dict, names: list[str], has_input: bool, where: str):
    """An ``--activity`` object's rates in layer order, and its input rate (None with an input
    layer)."""
    by_layer: dict[str, object] = {}
    unknown = []
    for key, rate in value.items():
        layer = activity_key(key, names)
        if layer is None:
            unknown.append(str(key))
        elif layer in by_layer:
            raise UserError(f"{where}: layer {layer} given twice (as {layer} and as its number)")
        else:
            by_layer[layer] = rate
    if unknown:
        raise UserError(f"{where}: unknown layers {sorted(unknown)} (layers: {names}, or their "
                        f"numbers{'' if has_input else ', and input'})")  # fmt: skip
    if has_input and INPUT_KEY in by_layer:
        raise UserError(
            f"{where}: '{INPUT_KEY}' has no effect on this network: its input layer {names[0]} "
            f"is driven by its bias or adapter, not by arriving events; give {names[0]}'s rate"
        )
    wanted = names if has_input else [INPUT_KEY, *names]
    missing = [n for n in wanted if n not in by_layer]
    if missing:
        raise UserError(f"{where}: no activity for {len(missing)} of {len(wanted)} entries: "
                        f"{', '.join(missing)}")  # fmt: skip
    return [by_layer[n] for n in names], None if has_input else by_layer[INPUT_KEY]


def _placing_target(targets: Sequence[Target]) -> Target:
    """The board whose partition a netx file is priced on: the first neuromorphic target."""
    neuro = [t for t in targets if t.kind == "neuromorphic"]
    return neuro[0] if neuro else load_target("loihi2")


def _price_netx(net, layers, core_map: CoreSlices, counts: RunCounts, targets, doc: dict,
                repeats: int = DEFAULT_REPEATS) -> dict:  # fmt: skip
    """The rows of a netx file's counts on every target: neuromorphic from the counts, hosts
    from the dense MACs (CPU: timed here)."""
    steps = counts.steps
    # No sensor: steps back to back (period 0), one "scanline" per step, no flush.
    schedule = ScanTiming(steps, 1, 0, scanline_period_s=0.0)
    name = Path(net).name
    rows = [estimate_neuromorphic(counts, t, schedule, backbone=name)
            for t in targets if t.kind == "neuromorphic"]  # fmt: skip
    hosts = [t for t in targets if t.kind != "neuromorphic"]
    measured = _measure_dense_update(layers, repeats) if hosts else None
    for r in _host_rows(hosts, [g.dense_macs for g in layers], schedule, measured,
                        counts.synops_per_frame):  # fmt: skip
        r.backbone = name
        r.counts_basis = counts.basis
        rows.append(r)
    network = {
        "name": name,
        "netx": str(net),
        "input": doc.pop("input"),
        "input_kind": doc.pop("input_kind"),
        "frames": 1,
        "steps_per_frame": steps,
        "num_scanlines": steps,
        "scanline_period_ms": 0.0,
        "scanline_period_source": "none: steps back to back",
        "cores": core_map.num_cores,
        "input_layer": _input_layer_placement(layers, core_map),
        **doc,
        "dense_update_measured_ms": None if measured is None else measured.median_s * 1e3,
        "measured_times": {} if measured is None else {"dense_update": measured.as_dict()},
    }
    sparsity = {"sparsity": counts.spiking_sparsity,
                "macs": sum(lc.macs for lc in counts.layers),
                "acs": sum(lc.acs for lc in counts.layers)}  # fmt: skip
    # no M_Sensor / M_Feat: a netx file has no LiDAR sensor packets or tap features
    return build_report(network, rows, table_vi={"network": sparsity})


def _input_layer_placement(layers, core_map: CoreSlices) -> str | None:
    if not layers or layers[0].kind != "input":
        return None
    return "adapter" if core_map.adapter(0) else "cores"


def _core_map(
    layers: list[LayerGeometry], target: Target, input_layer: str | None
) -> tuple[list[LayerGeometry], CoreSlices]:
    """The layers as placed (``--input-layer`` applied) and the core map ``snn-deploy
    partition`` prints for them: the compiler's partitioner on the same geometry, so the two
    commands place a file on the same cores."""
    layers = place_input_layer(layers, input_layer)
    return layers, CoreSlices.from_partition(partition(layers, target), layers)


def _netx_layers(
    network: NetxNetwork, target: Target, input_layer: str | None = None
) -> tuple[list[LayerGeometry], CoreSlices]:
    """The partitioner's layers of a read netx file and their core map."""
    return _core_map(partition_geometry(network, target.bits.weight), target, input_layer)


def _partition_netx(network: NetxNetwork, target: Target) -> CoreSlices:
    """The core map of a read netx file (``scripts/validate_loihi2.py`` prices PilotNet on it)."""
    return _netx_layers(network, target)[1]
