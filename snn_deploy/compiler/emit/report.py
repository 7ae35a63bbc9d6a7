"""``report.md``: what the compiler did, per layer, in one Markdown page.

Deterministic (no timings, no dates): the same compile gives the same bytes, and the manifest
carries its hash. Timings go to the ``--json`` summary instead.
"""

from __future__ import annotations

from snn_deploy.compiler.emit.netx import netx_shape
from snn_deploy.compiler.ir import Graph
from snn_deploy.compiler.partition import CoreMap, render_core_table
from snn_deploy.compiler.schedule import Schedule
from snn_deploy.evaluation.kitti_ap import describe_scored
from snn_deploy.wording import plural


def _pct(x: float) -> str:
    return f"{100 * x:.2f}%"


def _ap(value) -> str:
    return "-" if value is None else f"{value:.4f}"


def scored_line(scored: dict) -> str:
    """``split val, 2 frames; objects counted ...`` of a compile's ``metrics["ap_scored"]``."""
    return f"split {scored['split']}, " + describe_scored(scored["frames"], scored["ground_truth"])


def synops_column(graph: Graph, activity: dict | None) -> list[str]:
    """Per layer: measured SynOps per frame (``activity`` = mean input events per frame per layer)
    or, without data, the bound at full input activity."""
    out = []
    for i, layer in enumerate(graph.layers):
        in_neurons = layer.in_shape[0] * layer.in_shape[1] * layer.in_shape[2]
        fan_out = layer.num_neurons * layer.fan_in / in_neurons
        if activity is not None:
            out.append(f"{activity['input_events'][i] * fan_out:,.0f}")
        else:
            out.append(f"<= {in_neurons * graph.input.num_steps * fan_out:,.0f}")
    return out


def render_report(
    graph: Graph,
    schedule: Schedule,
    core_map: CoreMap,
    checkpoint: dict,
    target: str,
    metrics: dict,
    activity: dict | None = None,
) -> str:
    inp = graph.input
    lines = [
        "# snn-deploy compile report",
        "",
        f"- checkpoint: `{checkpoint['name']}` (sha256 `{checkpoint['sha256'][:16]}...`)",
        f"- target: `{target}`; {core_map.total_cores} neuro cores on "
        f"{plural(core_map.chips_used, 'chip')}",
        f"- input: {inp.encoding} SpikeCloud, {inp.num_steps} scanlines, shape (x, y, f) "
        f"{tuple(netx_shape(inp.shape))}, graded spikes of {inp.message_bits} bits, "
        f"payload scale {list(inp.payload_scale)}, clip {inp.payload_clip}",
        f"- schedule: {schedule.num_steps} Lava steps per frame ({schedule.num_scanlines} "
        f"scanlines + {schedule.flush_steps} flush), reset interval {schedule.reset_interval}, "
        f"tap windows {[list(schedule.window(t)) for t in graph.taps]}",
        "",
        "## Layers",
        "",
        "| # | layer | out (x, y, f) | w exp | scale | vth | dv | w at limit | w zeroed "
        "| worst sum / 2^17 | cores | tile | SynOps/frame |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    synops = synops_column(graph, activity)
    for i, (layer, place) in enumerate(zip(graph.layers, core_map.layers, strict=True)):
        q, sat = layer.quant, layer.quant.saturation
        risk = f"{sat.accum_bound / sat.accum_limit:.2f}" + (" (risk)" if sat.overflow_risk else "")
        lines.append(
            f"| {i} | {layer.name} | {tuple(netx_shape(layer.out_shape))} | {q.weight_exp} "
            f"| {q.scale:.4g} | {layer.neuron.vth} | {layer.neuron.dv} "
            f"| {_pct(sat.weights_at_limit)} | {_pct(sat.weights_zeroed)} | {risk} "
            f"| {place.num_cores} | {tuple(place.tile)} | {synops[i]} |"
        )
    lines += [
        "",
        "Weights are even integers in [-256, 254] (8-bit mantissa, shift 1); netx's Conv has no "
        "weight exponent (0), so each layer's scale R is folded into vth and the bias "
        "(`w = 2 round(W R / 2)`, `vth = th R`). *worst sum / 2^17*: the largest synaptic sum a "
        "neuron can get in one step (all inputs at their maximum) over the 24-bit limit of "
        "`a_in << 6`; above 1 a worst-case input would wrap. SynOps: "
        + ("measured on the calibration data." if activity else "upper bound at full activity."),
        "",
        "## Core map",
        "",
        "Per layer the busiest core's registers, in the columns of Intel's Loihi 2 compiler log "
        "(Synapses = SynMem words), the tile (x, y, f) per core and what bound it.",
        "",
        render_core_table(core_map, markdown=True),
        "",
    ]
    ap = metrics.get("ap", {})
    lines += [
        "## Accuracy",
        "",
        "AP: KITTI devkit rules (`snn-deploy eval`), BEV AP_R40 moderate, mean over the classes"
        " with ground truth, on the `--data` split the compile evaluated"
        + (f": {scored_line(metrics['ap_scored'])}." if "ap_scored" in metrics else "."),
        *(f"Warning: {w}." for w in metrics.get("ap_scored", {}).get("warnings", [])),
        "",
        "| model | AP |",
        "|---|---|",
        f"| float (before quantisation) | {_ap(ap.get('float'))} |",
        f"| quantised | {_ap(ap.get('quantised'))} |",
        f"| quantised + finetuned ({metrics.get('finetune_epochs', 0)} epochs) "
        f"| {_ap(ap.get('finetuned'))} |",
        "",
    ]
    if not ap:
        lines += ["No `--data` was given, so no AP was measured.", ""]
    return "\n".join(lines)
