"""The paper's Table VII, and Table VI's columns, from the packaged edge network's own spikes.

    .venv/bin/python scripts/reproduce_table_vii.py [--frames 3] [--seed 4321] [--data DIR]
        [--checkpoint edge] [--deploy DIR] [--json] [--plot PNG]

1. Simulates ``--frames`` urban scans (seed ``--seed``) unless ``--data`` names a KITTI tree;
   the edge recipe's grid (X 0-10 m, Y -5..5 m) takes the points that fall in its range.
2. Compiles ``--checkpoint`` (default: the packaged ``edge`` network, ``recipes/edge.yaml``) for
   ``loihi2``, as ``snn-deploy compile edge --target loihi2`` does, unless ``--deploy`` names a
   compiled deployment to price instead.
3. Runs the deployment's integer backbone on those frames in the emulator (bit-exact with Lava)
   and prices the counted activity on Loihi 2 and on the AGX Orin (15 W): the function behind
   ``snn-deploy energy DEPLOY --data DATA``.
4. Prints Table VII row by row beside the paper's with the ratio ours / paper, the Loihi 2 row's
   breakdown (energy per kind of operation, step time per part), and Table VI's columns beside
   the paper's SCNet row at the recipe's lambda_reg. ``--json`` prints the same numbers.

The paper's figures are read from ``snn_deploy/assets/paper/spikeclouds.yaml`` (with their
citation). Nothing is fitted to them: where the model lands is the model's.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import click

from snn_deploy.app.energy import deployment_report
from snn_deploy.cli.main import run_command
from snn_deploy.cli.options import FRAMES, SEED
from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint
from snn_deploy.cost.paper import TABLE_VII_FIGURES, load_paper_tables
from snn_deploy.cost.tables import plot_report
from snn_deploy.data.simulator import simulate_dataset
from snn_deploy.deploy import load_deployment
from snn_deploy.fsutil import check_output_file

#: Our report's figure of each Table VII column.
OURS = {"T_Bb_ms": "T_Bb", "T_BbTot_ms": "T_BbTot", "E_dyn_mJ": "E_dyn", "EDP_mJs": "EDP"}


def _ratio(ours: float | None, paper: float | None) -> float | None:
    return None if ours is None or not paper else ours / paper


def compare(report: dict, lambda_reg: float, tables=None) -> dict:
    """Table VII and Table VI of ``report`` (``deployment_report``'s) beside the paper's."""
    tables = tables or load_paper_tables()
    rows = []
    for p in tables.table_vii:
        mine = report["targets"].get(p.target) if p.backbone == "SCNet" else None
        ours = {k: mine[OURS[k]]["value"] for k in TABLE_VII_FIGURES} if mine else None
        # a modelled figure's range: the model at both ends of its calibration runs' spread
        spread = {k: mine[OURS[k]].get("range") for k in TABLE_VII_FIGURES} if mine else None
        paper = {k: getattr(p, k) for k in TABLE_VII_FIGURES}
        rows.append({
            "backbone": p.backbone, "hardware": p.hardware, "target": p.target, "paper": paper,
            "ours": ours, "ours_range": spread,
            "paper_in_range": {k: bool(spread[k] and spread[k][0] <= paper[k] <= spread[k][1])
                               for k in TABLE_VII_FIGURES if paper[k] is not None}
            if mine else None,
            "ratio": {k: _ratio(ours[k], paper[k]) for k in TABLE_VII_FIGURES} if ours else None,
        })  # fmt: skip
    dense = report["dense_reference"].get("agx-orin-15w")
    loihi = report["targets"].get("loihi2", {})
    vi_paper = tables.scnet_table_vi(lambda_reg)
    vi_ours = report["table_vi"]["SCNet (streaming)"]
    table_vi = {
        "lambda_reg": lambda_reg,
        "paper": vi_paper.model_dump(),
        "ours": {
            "sparsity": vi_ours["sparsity"],
            "macs": vi_ours["macs"],
            "acs": vi_ours["acs"],
            "m_sensor_mb": vi_ours["m_sensor_bytes"] / 1e6,
            "m_feat_mb": vi_ours["m_feat_bytes"] / 1e6,
        },
    }
    table_vi["ratio"] = {k: _ratio(v, table_vi["paper"][k]) for k, v in table_vi["ours"].items()}
    return {
        "citation": tables.citation,
        "table_vii": rows,
        "dense_reference_agx_orin": (
            {k: dense[OURS[k]]["value"] for k in TABLE_VII_FIGURES} if dense else None
        ),
        "loihi2_breakdown": {
            "E_dyn_parts_mJ": loihi.get("E_dyn_parts_mJ"),
            "step_parts_us": loihi.get("step_parts_us"),
            "step_bound_by": loihi.get("step_bound_by"),
            "SynOps_per_frame": loihi.get("SynOps", {}).get("value"),
            "notes": loihi.get("notes", []),
        },
        "table_vi": table_vi,
    }


def _num(v: float | None, fmt: str = ".3g") -> str:
    return "-" if v is None else format(v, fmt)


def _ranged(v: float | None, rng) -> str:
    """``4.34 (2.2-5.5)``: our figure and its calibration range, where it has one."""
    if not rng:
        return _num(v)
    return f"{_num(v, '.4g')} ({rng[0]:.4g}-{rng[1]:.4g})"


def render(result: dict) -> str:
    run = result["run"]
    out = [
        f"Table VII: {run['checkpoint']} on {run['frames']} frames of {run['data']}; "
        f"{run['cores']} Loihi 2 cores on {run['chips']} chip(s), {run['steps_per_frame']} "
        "steps per frame",
        "",
        "ours: value (range: the model at both ends of its calibration runs' spread); "
        "paper in range: whether the paper's figure lies in it",
        "",
        "| backbone | hardware | T_Bb ms | T_BbTot ms | E_dyn mJ | EDP mJs | "
        "ours / paper (T_Bb / T_BbTot / E_dyn / EDP) | paper in range |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in result["table_vii"]:
        p = r["paper"]
        out.append(
            f"| {r['backbone']} (paper) | {r['hardware']} | "
            + " | ".join(_num(p[k], "g") for k in TABLE_VII_FIGURES)
            + " | | |"
        )
        if r["ours"]:
            o, q, rg = r["ours"], r["ratio"], r["ours_range"]
            inside = r["paper_in_range"]
            out.append(
                f"| {r['backbone']} (ours) | {r['hardware']} | "
                + " | ".join(_ranged(o[k], rg[k]) for k in TABLE_VII_FIGURES)
                + " | "
                + " / ".join(_num(q[k], ".2f") for k in TABLE_VII_FIGURES)
                + " | "
                + " / ".join(
                    ("yes" if inside[k] else "no") if rg[k] and k in inside else "-"
                    for k in TABLE_VII_FIGURES
                )
                + " |"
            )
    dense = result["dense_reference_agx_orin"]
    if dense:
        out.append(
            "| dense full-scan reference (ours; not PillarNet) | AGX Orin | "
            + " | ".join(_num(dense[k]) for k in TABLE_VII_FIGURES)
            + " | | |"
        )
    b = result["loihi2_breakdown"]
    out += ["", "Loihi 2 row, what makes it:"]
    if b["E_dyn_parts_mJ"]:
        parts = ", ".join(f"{k} {v:.3g}" for k, v in b["E_dyn_parts_mJ"].items())
        out.append(f"- E_dyn parts, mJ per frame: {parts}")
    if b["step_parts_us"]:
        parts = ", ".join(f"{k} {v:.3g}" for k, v in b["step_parts_us"].items())
        bound = ", ".join(f"{k} {v}" for k, v in b["step_bound_by"].items())
        out.append(f"- mean per step, us: {parts}; steps bound by: {bound}")
    out.append(f"- SynOps per frame: {_num(b['SynOps_per_frame'])}")
    vi = result["table_vi"]
    out += [
        "",
        f"Table VI (the paper's SCNet row at lambda_reg {vi['lambda_reg']:g} is the full KITTI "
        "range; ours is the edge range):",
        "",
        "| | sparsity | MACs | ACs | M_Sensor MB | M_Feat MB |",
        "|---|---|---|---|---|---|",
    ]
    cols = ("sparsity", "macs", "acs", "m_sensor_mb", "m_feat_mb")
    for name in ("paper", "ours", "ratio"):
        fmt = ".4f" if name != "ratio" else ".3f"
        vals = [
            _num(vi[name][c], fmt if c == "sparsity" or name == "ratio" else ".3g") for c in cols
        ]
        out.append(f"| {name} | " + " | ".join(vals) + " |")
    out += ["", f"Paper: {result['citation']}"]
    return "\n".join(out) + "\n"


@click.command(
    help=__doc__.splitlines()[0], context_settings={"help_option_names": ["-h", "--help"]}
)
@click.option("--frames", type=FRAMES, default=3, show_default=True, help="Frames priced.")
@click.option("--seed", type=SEED, default=4321, show_default=True, help="Simulator seed.")
@click.option("--data", help="A KITTI tree instead of simulated scans.")
@click.option("--checkpoint", default="edge", show_default=True, help="Checkpoint path or name.")
@click.option("--deploy", help="A compiled deployment to price instead of compiling.")
@click.option("--json", "as_json", is_flag=True, help="Print the numbers as JSON.")
@click.option("--plot", help="Write the energy command's PNG of the rows here.")
def command(frames, seed, data, checkpoint, deploy, as_json, plot) -> None:
    if plot:  # before any work; never onto or inside an input (a deployment directory)
        check_output_file(plot, (".png",), inputs=(data, deploy, checkpoint), option="--plot")
    with tempfile.TemporaryDirectory(prefix="table-vii-") as tmp:
        data_dir = data
        if data_dir is None:
            data_dir = str(Path(tmp) / "sim")
            simulate_dataset(data_dir, frames, seed=seed)
        deploy_dir = deploy
        if deploy_dir is None:
            deploy_dir = str(Path(tmp) / "deploy")
            compile_checkpoint(checkpoint, deploy_dir, CompileOptions(target="loihi2"))
        report = deployment_report(deploy_dir, data_dir, frames)
        # its recipe and chips; deployment_report has just checked the files' hashes
        manifest = load_deployment(deploy_dir, check_hashes=False).manifest
    result = compare(report, manifest.recipe.train.lambda_reg)
    net = report["network"]
    result["run"] = {
        "checkpoint": deploy or checkpoint,
        "data": data or f"simulated urban scans, seed {seed}",
        "frames": net["frames"],
        "cores": net["cores"],
        "chips": manifest.core_map.chips_used,
        "steps_per_frame": net["steps_per_frame"],
    }
    if plot:
        plot_report(report, plot)
    click.echo(json.dumps(result, indent=2) if as_json else render(result), nl=False)


def main(argv=None) -> None:
    """A user command: the CLI's error lines, signals and exit codes (``cli.main.run_command``)."""
    run_command(command, argv, "reproduce_table_vii.py")


if __name__ == "__main__":
    main()
