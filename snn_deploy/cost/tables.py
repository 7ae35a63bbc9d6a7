"""Table VII (backbones on targets) and Table VI (sparsity, operations, memory) as JSON, Markdown,
CSV and a PNG.

Every figure carries its basis: ``measured`` (timed or counted in this run, on this machine),
``modelled`` (a count from the run priced with a target file's per-operation figures) or
``assumed`` (counts expected at an activity the user assumed, no run), and the target file
figures it rests on. ``T_Bb``, ``T_BbTot``, ``E_dyn``, ``EDP`` and ``SynOps`` are each
``{value, unit, basis}`` for a DEPLOY, a netx file with an input and a netx file at an assumed
activity alike; a frame is one scan (DEPLOY) or the run's ``steps_per_frame`` steps (netx).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import asdict

from snn_deploy.cost.estimate import LayerCost, TargetResult
from snn_deploy.fsutil import save_figure
from snn_deploy.wording import plural

SCHEMA = "snn-deploy/energy/1"


def _fig(value: float, unit: str, basis: str, rng=None, scale: float = 1.0) -> dict:
    """A figure ``{value, unit, basis}``, with ``range`` [low, high] where it is modelled on
    calibrated figures (the model at both ends of its calibration runs' spread)."""
    out = {"value": float(value), "unit": unit, "basis": basis}
    if rng is not None and basis != "measured":
        out["range"] = [float(rng[0]) * scale, float(rng[1]) * scale]
    return out


def ranged(fig: dict, digits: int = 3) -> str:
    """A figure as Markdown prints it: ``4.34 (2.2-5.5)``, the range where it has one."""
    v = f"{fig['value']:.{digits}g}"
    rng = fig.get("range")
    return f"{v} ({rng[0]:.{digits}g}-{rng[1]:.{digits}g})" if rng else v


def row_json(r: TargetResult) -> dict:
    """One Table VII row: T_Bb, T_BbTot (ms), E_dyn (mJ), EDP (mJ s), SynOps per frame."""
    rg = r.ranges
    out = {
        "target": r.target,
        "kind": r.kind,
        "backbone": r.backbone,
        "T_Bb": _fig(r.t_bb_s * 1e3, "ms", r.time_basis, rg.get("T_Bb"), 1e3),
        "T_BbTot": _fig(r.t_bbtot_s * 1e3, "ms", r.time_basis, rg.get("T_BbTot"), 1e3),
        "E_dyn": _fig(r.e_dyn_j * 1e3, "mJ", r.energy_basis, rg.get("E_dyn"), 1e3),
        "EDP": _fig(r.edp_js * 1e3, "mJs", r.energy_basis, rg.get("EDP"), 1e3),
        # SynOps: the backbone's synaptic ops in this run (what a neuromorphic chip executes);
        # MACs: what the row's hardware multiplies (graded inputs on Loihi, everything densely
        # on a GPU/CPU).
        "SynOps": _fig(r.synops, "ops/frame", r.counts_basis if r.synops else "n/a"),
        "MACs": _fig(r.macs, "MAC/frame", r.counts_basis),
        "missed_slots": list(r.missed_slots),
        "sources": dict(r.sources),
        "notes": list(r.notes),
    }
    if r.e_static_j is not None:
        out["E_static"] = _fig(r.e_static_j * 1e3, "mJ", r.energy_basis, rg.get("E_static"), 1e3)
    if r.step_parts_us:
        # the mean per step of each part (busiest core per kind of work, barrier, links) and
        # how many steps each part bounded
        out["step_parts_us"] = dict(r.step_parts_us)
        out["step_bound_by"] = dict(r.step_bound_by)
        # the same step if a message crossed a chip link once per destination chip instead of
        # once per destination core (Loihi 2's rule is not published; docs/cost-model.md)
        out["if_one_message_per_destination_chip_us"] = dict(r.link_rule_alternative_us)
        # every loaded chip-to-chip link over the board's mesh, busiest first, and what the
        # links' pricing assumes; what enters the board each step
        out["link_loads"] = list(r.link_loads)
        out["link_model"] = dict(r.link_model)
        out["input_path"] = dict(r.input_path)
    if r.energy_parts_j:
        out["E_dyn_parts_mJ"] = {k: v * 1e3 for k, v in r.energy_parts_j.items()}
    if r.pipeline is not None:
        p = r.pipeline
        out["pipeline"] = {
            "scanline_period_ms": p.scanline_period_s * 1e3,
            "scan_ms": p.scan_time_s * 1e3,
            "update_start_ms": [s * 1e3 for s in p.start_s],
            "update_finish_ms": [f * 1e3 for f in p.finish_s],
            "final_start_ms": p.final_start_s * 1e3,
            "final_finish_ms": p.final_finish_s * 1e3,
        }
    return out


def layer_json(layer: LayerCost) -> dict:
    d = asdict(layer)
    d["shape"] = list(layer.shape)
    return d


def build_report(
    network: dict,
    streaming: Sequence[TargetResult],
    dense: Sequence[TargetResult] = (),
    baselines: Sequence[TargetResult] = (),
    table_vi: dict | None = None,
) -> dict:
    """The energy command's JSON document."""
    neuro = [r for r in streaming if r.kind == "neuromorphic"]
    return {
        "schema": SCHEMA,
        "network": network,
        "targets": {r.target: row_json(r) for r in streaming},
        "dense_reference": {r.target: row_json(r) for r in dense},
        "baselines": {f"{r.backbone}@{r.target}": row_json(r) for r in baselines},
        "layers": [layer_json(lc) for lc in neuro[0].layers] if neuro else [],
        "layers_target": neuro[0].target if neuro else None,
        "table_vi": table_vi or {},
    }


def _all_rows(report: dict) -> list[dict]:
    return (
        list(report["targets"].values())
        + list(report["dense_reference"].values())
        + list(report["baselines"].values())
    )


def _b(fig: dict) -> str:
    return {"measured": "meas.", "assumed": "assumed"}.get(fig["basis"], "model")


def _measured_lines(timed: dict) -> list[str]:
    """The spread of each time measured on this CPU (the rows give the median), as `run`
    gives its own, with the load it was taken at."""
    if not timed:
        return []
    lines = ["", "Measured on this CPU (meas. rows give the median of the timed runs):", ""]
    for fig in timed.values():
        ms, load = fig["ms"], fig["load_average"]
        busy = " (high: other processes shared the CPU)" if load.get("high") else ""
        lines.append(
            f"- {fig['what']}: median {ms['median']:.3f} ms, min {ms['min']:.3f} to max "
            f"{ms['max']:.3f} ms over {plural(fig['runs'], 'run')}; load average "
            f"{load['load_1min']:.1f} on {plural(load['cores'], 'core')}{busy}"
        )
    return lines


def _steps_rule(net: dict) -> str:
    """Over which steps each count of a frame runs (one rule for every table)."""
    steps, lines = net.get("steps_per_frame", "?"), net.get("num_scanlines", "?")
    flush = net.get("flush_steps") or 0
    over = f"{steps} steps ({lines} scanline steps + {flush} flush steps)" if flush else (
        f"{steps} steps")  # fmt: skip
    per = "scanline, no flush steps" if net.get("scanline_period_ms") else "input step"
    return (
        f"Counted over a frame's steps: SynOps, MACs and ACs on Loihi 2, neuron updates, "
        f"spikes, messages and hops over all {over}; dense MACs and a GPU/CPU row's MACs over "
        f"its {lines} dense updates (one per {per})"
    )


def render_markdown(report: dict) -> str:
    """Table VII, the per-layer breakdown and Table VI as Markdown."""
    net = report["network"]
    period = net.get("scanline_period_ms") or 0.0
    timeline = (
        f"{net.get('num_scanlines', '?')} scanlines of {period:.3g} ms"
        if period
        else f"{net.get('steps_per_frame', '?')} input steps back to back (no sensor)"
    )
    assumed = net.get("activity")
    lines = [
        f"## Backbones on targets (Table VII style): {net.get('name', 'network')}",
        "",
    ]
    if assumed:
        lines += [
            f"**Activity ASSUMED, not measured**: {assumed['description']}. SynOps, neuron "
            "updates and messages are the expected counts at that activity (no input, no run); "
            "time and energy are modelled from them.",
            "",
        ]
    lines += [
        f"{plural(net['frames'], 'frame') if 'frames' in net else '? frames'}, {timeline}; "
        "per frame. "
        "meas. = measured in this run; model = modelled from counts / MACs and the target file; "
        "a modelled figure's range (low-high) is the model at both ends of its calibration "
        "runs' spread (none where no figure of the row was calibrated on a measurement). "
        f"SynOps: the backbone's synaptic ops {'expected' if assumed else 'counted in the run'}; "
        "MACs: what that hardware "
        "multiplies (graded input on Loihi 2, every layer densely on a GPU/CPU).",
        "",
        f"{_steps_rule(net)}.",
        "",
        "| Backbone | Hardware | T_Bb ms | T_BbTot ms | E_dyn mJ | EDP mJs | SynOps | MACs "
        "| missed slots |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in _all_rows(report):
        syn = f"{r['SynOps']['value']:.3g}" if r["SynOps"]["value"] else "-"
        lines.append(
            f"| {r['backbone']} | {r['target']} | {ranged(r['T_Bb'], 4)} ({_b(r['T_Bb'])}) "
            f"| {ranged(r['T_BbTot'], 5)} ({_b(r['T_BbTot'])}) "
            f"| {ranged(r['E_dyn'], 3)} ({_b(r['E_dyn'])}) "
            f"| {ranged(r['EDP'], 3)} ({_b(r['EDP'])}) | {syn} | {r['MACs']['value']:.3g} "
            f"| {len(r['missed_slots'])} |"
        )
    lines += _measured_lines(net.get("measured_times") or {})
    parts = [r for r in _all_rows(report) if r.get("step_parts_us")]
    if parts:
        lines += [
            "",
            "Where a step's time goes (mean per step, us; the busiest core per kind",
            "of work, the barrier, the links):",
            "",
        ]
        for r in parts:
            what = ", ".join(f"{k} {v:.4g}" for k, v in r["step_parts_us"].items())
            bound = ", ".join(f"{k} {n}" for k, n in r.get("step_bound_by", {}).items())
            lines.append(f"- {r['target']}: {what}; steps bound by: {bound or '-'}")
            links = r.get("link_loads") or []
            if links:
                top = ", ".join(
                    f"{ln['from']}->{ln['to']} {ln['us_per_step']:.4g} us "
                    f"({ln['messages_per_step']:.4g} msgs)"
                    for ln in links[:5]
                )
                lines.append(f"  busiest chip links (of {len(links)} loaded, per step): {top}")
            if "E_static" in r:
                lines.append(f"  E_static {ranged(r['E_static'])} mJ per frame (not in E_dyn)")
    if report["layers"]:
        lines += [
            "",
            f"### Per layer on {report['layers_target']} (per frame, modelled from "
            f"{'ops expected at the assumed activity' if assumed else 'counted ops'})",
            "",
            f"{_steps_rule(net)}; neuron upd.: as the chip counts them (every allocated "
            "compartment per microcode pass, plus per spike).",
            "",
            "| layer | kind | shape | cores | SynOps | MACs | ACs | dense MACs | neuron upd. "
            "| spikes | msgs | hops | sparsity | busy ms | E mJ |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for lc in report["layers"]:
            lines.append(
                f"| {lc['name']} | {lc['kind']} | {'x'.join(map(str, lc['shape']))} "
                f"| {lc['cores']} | {lc['synops']:.3g} | {lc['macs']:.3g} | {lc['acs']:.3g} "
                f"| {lc['dense_macs']:.3g} | {lc['neuron_updates']:.3g} | {lc['out_spikes']:.3g} "
                f"| {lc['messages']:.3g} | {lc['hops']:.3g} | {lc['sparsity']:.4f} "
                f"| {lc['time_s'] * 1e3:.4f} | {lc['energy_j'] * 1e3:.4g} |"
            )
    vi = report.get("table_vi") or {}
    if vi:
        # M_Sensor and M_Feat are a LiDAR deployment's (sensor packets, tap features); a netx
        # file's rows carry neither, and its table has no such columns
        memory = all("m_sensor_bytes" in row for row in vi.values())
        lines += [
            "",
            f"### Sparsity{', operations and memory' if memory else ' and operations'} "
            "(Table VI style, per frame)",
            "",
            f"{_steps_rule(net)}.",
            "",
            "| Backbone | Spars. | MACs | ACs |" + (" M_Sensor | M_Feat |" if memory else ""),
            "|---|---|---|---|" + ("---|---|" if memory else ""),
        ]
        for name, row in vi.items():
            spars = "-" if row.get("sparsity") is None else f"{row['sparsity']:.4f}"
            acs = "-" if not row.get("acs") else f"{row['acs']:.3g}"
            mem = (f" {row['m_sensor_bytes'] / 1e6:.4f} MB | {row['m_feat_bytes'] / 1e6:.4f} MB |"
                   if memory else "")  # fmt: skip
            lines.append(f"| {name} | {spars} | {row['macs']:.3g} | {acs} |{mem}")
    lines += ["", "Sources of the modelled figures:", ""]
    seen = set()
    for r in _all_rows(report):
        for key, src in r["sources"].items():
            if (r["target"], key) not in seen:
                seen.add((r["target"], key))
                lines.append(f"- {r['target']} `{key}` = {src}")
    return "\n".join(lines) + "\n"


CSV_FIELDS = (
    "section", "backbone", "target", "T_Bb_ms", "T_Bb_basis", "T_BbTot_ms", "E_dyn_mJ",
    "E_dyn_basis", "EDP_mJs", "SynOps", "MACs", "missed_slots",
    "T_Bb_low_ms", "T_Bb_high_ms", "T_BbTot_low_ms", "T_BbTot_high_ms", "E_dyn_low_mJ",
    "E_dyn_high_mJ", "EDP_low_mJs", "EDP_high_mJs",
)  # fmt: skip


def _range_cells(r: dict) -> list[str]:
    """The low and high ends of T_Bb, T_BbTot, E_dyn and EDP (empty where a figure has none)."""
    cells = []
    for key in ("T_Bb", "T_BbTot", "E_dyn", "EDP"):
        rng = r[key].get("range")
        cells += [f"{rng[0]:.6g}", f"{rng[1]:.6g}"] if rng else ["", ""]
    return cells


def render_csv(report: dict) -> str:
    """Table VII rows, one per (backbone, target)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_FIELDS)
    for section in ("targets", "dense_reference", "baselines"):
        for r in report[section].values():
            w.writerow(
                [
                    section, r["backbone"], r["target"], f"{r['T_Bb']['value']:.6g}",
                    r["T_Bb"]["basis"], f"{r['T_BbTot']['value']:.6g}",
                    f"{r['E_dyn']['value']:.6g}", r["E_dyn"]["basis"],
                    f"{r['EDP']['value']:.6g}", f"{r['SynOps']['value']:.6g}",
                    f"{r['MACs']['value']:.6g}", len(r["missed_slots"]), *_range_cells(r),
                ]
            )  # fmt: skip
    return buf.getvalue()


def _yerr(rows: list[dict], key: str, offset: Sequence[float] | None = None):
    """Asymmetric error bars (2, rows) from each figure's range (0 where it has none)."""
    lo, hi = [], []
    for i, r in enumerate(rows):
        fig, off = r[key], (offset[i] if offset is not None else 0.0)
        rng = fig.get("range")
        v = fig["value"] - off
        lo.append(max(v - (rng[0] - off), 0.0) if rng else 0.0)
        hi.append(max((rng[1] - off) - v, 0.0) if rng else 0.0)
    return [lo, hi]


def _log_limits(ax, values: Sequence[float], yerr) -> None:
    """A log axis from a decade below the lowest bar (or error bar) to above the highest, so
    that bars start from a common floor and their heights compare."""
    ax.set_yscale("log")
    lows = [max(v - lo, 0.0) for v, lo in zip(values, yerr[0], strict=True)]
    highs = [v + hi for v, hi in zip(values, yerr[1], strict=True)]
    positive = [v for v in [*values, *lows] if v > 0] or [1e-3]
    ax.set_ylim(min(positive) / 10, max([*highs, *positive]) * 3)


def plot_report(report: dict, path) -> None:
    """Bar charts per row, hatched where modelled, solid where measured (legend), with error
    bars from each modelled figure's calibration range: E_dyn and what the backbone takes
    beyond the scan (T_BbTot - T_scan; T_BbTot itself where there is no sensor), both on log
    axes, as the rows span decades and a Loihi row ends a fraction of a millisecond after a
    100 ms scan. The title says so where the activity was assumed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    rows = _all_rows(report)
    labels = [f"{r['backbone']}\n{r['target']}" for r in rows]
    x = range(len(rows))
    fig, (ax_e, ax_t) = plt.subplots(1, 2, figsize=(max(8, 1.7 * len(rows)), 5.2))

    def style(bars, key):
        for bar, r in zip(bars, rows, strict=True):
            if r[key]["basis"] != "measured":
                bar.set_hatch("//")
                bar.set_facecolor("tab:orange")

    err = {"ecolor": "black", "capsize": 3, "elinewidth": 1}
    energy = [r["E_dyn"]["value"] for r in rows]
    style(ax_e.bar(x, [max(v, 1e-9) for v in energy], color="tab:blue",
                   yerr=_yerr(rows, "E_dyn"), error_kw=err), "E_dyn")  # fmt: skip
    _log_limits(ax_e, energy, _yerr(rows, "E_dyn"))
    for i, v in enumerate(energy):
        ax_e.annotate(f"{v:.3g}", (i, max(v, 1e-9)), ha="center", va="bottom", fontsize=7,
                      xytext=(8, 0), textcoords="offset points")  # fmt: skip
    ax_e.set_ylabel("E_dyn [mJ] per frame (log scale)")
    ax_e.set_title("E_dyn (error bars: calibration range)", fontsize=9)

    total = [r["T_BbTot"]["value"] for r in rows]
    scan = [
        min((r.get("pipeline") or {}).get("scan_ms", 0.0), t)
        for r, t in zip(rows, total, strict=True)
    ]
    after = [max(t - s, 1e-6) for t, s in zip(total, scan, strict=True)]
    style(ax_t.bar(x, after, color="tab:blue", yerr=_yerr(rows, "T_BbTot", scan),
                   error_kw=err), "T_BbTot")  # fmt: skip
    _log_limits(ax_t, after, _yerr(rows, "T_BbTot", scan))
    for i, (s, a) in enumerate(zip(scan, after, strict=True)):
        text = f"{s:.0f} + {a:.3g}" if s else f"{a:.3g}"
        ax_t.annotate(text, (i, a), ha="center", va="bottom", fontsize=7,
                      xytext=(8, 0), textcoords="offset points")  # fmt: skip
    if any(scan):
        ax_t.set_ylabel("T_BbTot - T_scan [ms] (log scale)")
        ax_t.set_title(
            f"T_BbTot = scan ({max(scan):.4g} ms) + the backbone after it (bars; labels: "
            "scan + after, ms)",
            fontsize=9,
        )
    else:
        ax_t.set_ylabel("T_BbTot [ms] per frame (log scale)")
        ax_t.set_title("T_BbTot (steps back to back, no sensor)", fontsize=9)
    for ax in (ax_e, ax_t):
        ax.set_xticks(list(x))
        ax.set_xticklabels(labels, fontsize=7, rotation=30, ha="right")
    fig.legend(
        handles=[Patch(facecolor="tab:blue", label="measured"),
                 Patch(facecolor="tab:orange", hatch="//", label="modelled")],
        loc="upper left", fontsize=8,
    )  # fmt: skip
    assumed = (report.get("network") or {}).get("activity")
    if assumed:
        fig.suptitle(f"Activity ASSUMED, not measured: {assumed['description']}", fontsize=9,
                     color="darkred")  # fmt: skip
    fig.tight_layout()
    try:
        save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)
