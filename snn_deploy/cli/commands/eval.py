"""``snn-deploy eval``: KITTI AP (devkit rules) of a checkpoint, a deployment or result files."""

from __future__ import annotations

from pathlib import Path

import click

from snn_deploy.cli.options import FRAMES, SCORE, check_device, parallel_options
from snn_deploy.errors import UserError
from snn_deploy.wording import plural


def _fmt(v) -> str:
    return "    -" if v is None else f"{v:5.1f}"


def _is_deployment(path: str) -> bool:
    return Path(path).is_dir() and (Path(path) / "manifest.json").is_file()


@click.command(short_help="Average precision with the KITTI devkit's rules.")
@click.argument("model", required=False)
@click.option(
    "--data",
    required=True,
    type=click.Path(file_okay=False),
    help="KITTI-format tree (real KITTI or `snn-deploy simulate` output).",
)
@click.option(
    "--split",
    default=None,
    help="ImageSets split, or 'all' [default: val for a model, all for --results].",
)
@click.option(
    "--results",
    "results_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Score this KITTI results directory (NNNNNN.txt with scores) instead of a model.",
)
@click.option("--frames", type=FRAMES, default=None, help="DEPLOY: first N frames of the split.")
@click.option("--json", "as_json", is_flag=True, help="Print only the JSON report on stdout.")
@click.option(
    "--device", default="cpu", show_default=True, help="torch device: cpu, cuda or cuda:N."
)
@click.option(
    "--score-threshold",
    type=SCORE,
    default=None,
    help="CHECKPOINT or DEPLOY: drop detections below this score (default: the recipe's "
    "decoder threshold, head.score_threshold).",
)
@click.option(
    "--region",
    type=click.Choice(["all", "bev-grid"]),
    default="all",
    show_default=True,
    help="all: every labelled object counts (KITTI); bev-grid: objects whose centre lies "
    "outside the model's BEV grid are ignored (a project variant, not KITTI AP).",
)
@click.option(
    "--small-sets",
    type=click.Choice(["devkit", "recall-positions"]),
    default="devkit",
    show_default=True,
    help="Threshold rule for a class/difficulty with at most 40 objects: devkit keeps the "
    "devkit's get_thresholds, which caps AP at (n-1)/40 there; recall-positions (a project "
    "variant, not KITTI AP) samples each recall step k/40. Above 40 objects both are the "
    "devkit's.",
)
@parallel_options
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="DEPLOY: write OUT/eval.json (the --json report) once every frame is "
              "scored, and each frame's record as it finishes (for --resume).")  # fmt: skip
@click.option("--resume", is_flag=True,
              help="DEPLOY with -o OUT: keep the frames OUT already holds and score the rest "
              "(the same DEPLOY, data, split, frames and options only).")  # fmt: skip
@click.option("--force", is_flag=True, help="-o OUT: replace an earlier evaluation there.")
def command(
    model, data, split, results_dir, frames, as_json, device, score_threshold, region, small_sets,
    workers, cluster, out_dir, resume, force,
) -> None:  # fmt: skip
    """Average precision with the KITTI devkit's rules (R40 and R11; 2D, BEV and 3D boxes;
    IoU 0.7 car / 0.5 pedestrian and cyclist in the rectified camera frame; difficulty filters
    on ground truth and detections; DontCare and Van / Person_sitting ignored).

    MODEL is a float checkpoint (a path, or `default` or `edge`, the packaged ones) or a
    deployment directory from `snn-deploy compile` (the integer model, run through the emulator
    backend as `snn-deploy run` streams it). Without MODEL, --results DIR scores a KITTI results
    directory. A class without ground truth has no AP (null).

    A DEPLOY's frames run in parallel with --workers N (local processes) or --cluster ADDRESS
    (Ray); the report is the same bytes as one process's. With -o OUT the run can be
    interrupted and continued with --resume; OUT/eval.json appears only when every frame is
    scored.
    """
    import json

    # why: imported when the command runs, so that `--help` imports no numpy or torch
    from snn_deploy.evaluation import run as ev

    options = {"region": region, "small_sets": small_sets}
    if (model is None) == (results_dir is None):
        raise UserError("eval: give a MODEL (checkpoint or deployment) or --results DIR, not both")
    check_device(device)
    if frames is not None and (model is None or not _is_deployment(model)):
        raise UserError("--frames applies to a deployment only")
    if score_threshold is not None and model is None:
        raise UserError("--score-threshold applies to a model (the result files hold their own)")
    deployment = model is not None and _is_deployment(model)
    for flag, given in (("--workers", workers), ("--cluster", cluster), ("-o", out_dir),
                        ("--resume", resume), ("--force", force)):  # fmt: skip
        if given and not deployment:
            raise UserError(f"{flag} applies to a deployment only")
    if (resume or force) and out_dir is None:
        raise UserError("--resume and --force apply to -o OUT")
    if resume and force:
        raise UserError("give --resume (go on) or --force (start anew), not both")
    notes = []
    if split is None:
        split = "all" if results_dir is not None else "val"
        if model is not None:
            notes.append(_default_split_note(data, split))
    scored = None

    def report_doc(evaluation, source, scored) -> dict:
        doc = {"source": source, "data": str(data), "split": split, **evaluation.as_dict()}
        if score_threshold is not None:
            doc["score_threshold"] = score_threshold
        if scored:
            doc["frames"] = scored
        doc["warnings"] = notes + doc["warnings"]
        return doc

    if results_dir is not None:
        evaluation, n, total = ev.evaluate_results(results_dir, data, split, **options)
        source, scored = (
            f"results {results_dir}",
            f"result files for {n} of {plural(total, 'frame')}",
        )
    elif _is_deployment(model):
        # why: imported when the command runs, so that `--help` imports no numpy or torch
        from snn_deploy.app.evaluate import evaluate_deployment
        from snn_deploy.parallel import check_workers

        source = f"deployment {model} (integer model, emulator backend)"

        def report_text(evaluation, n) -> str:  # OUT/eval.json: the --json report, same bytes
            return json.dumps(report_doc(evaluation, source, plural(n, "frame")), indent=2) + "\n"

        evaluation, n = evaluate_deployment(
            model, data, split, frames=frames, device=device, progress=not as_json,
            score_threshold=score_threshold, workers=check_workers(workers, cluster),
            out_dir=out_dir, resume=resume, force=force, report=report_text, **options,
        )  # fmt: skip
        scored = plural(n, "frame")
    else:
        evaluation = ev.evaluate_checkpoint(
            model, data, split, device=device, score_threshold=score_threshold,
            progress=not as_json, **options,
        )  # fmt: skip
        source = f"checkpoint {model} (float model)"
    doc = report_doc(evaluation, source, scored)
    for line in doc["warnings"]:  # on stderr, so that --json keeps stdout one JSON document
        click.echo(f"warning: {line}", err=True)
    if as_json:
        click.echo(json.dumps(doc, indent=2))
        return
    rules = "devkit rules" if not evaluation.variants else "devkit rules with project variants"
    click.echo(f"KITTI AP ({rules}, %) of {source} on {data} split {split}"
               + (f" ({scored})" if scored else ""))  # fmt: skip
    click.echo(f"scored split {split}: {evaluation.scope()}")
    click.echo(f"{'class':<12}{'metric':<8}{'':<5}{'easy':>7}{'mod.':>7}{'hard':>7}")
    r11 = evaluation.table("R11")
    for cls, per_metric in evaluation.table("R40").items():
        for metric, vals in per_metric.items():
            for name, table_vals in (("R40", vals), ("R11", r11[cls][metric])):
                click.echo(
                    f"{cls:<12}{metric:<8}{name:<5}  {_fmt(table_vals['easy'])}  "
                    f"{_fmt(table_vals['moderate'])}  {_fmt(table_vals['hard'])}"
                )
    for variant in evaluation.variants:
        click.echo(f"variant {variant}: not the KITTI benchmark's AP")
    if out_dir is not None:
        click.echo(f"wrote {Path(out_dir) / 'eval.json'}")


def _default_split_note(data: str, split: str) -> str:
    """A model is scored on its validation split unless told otherwise: say how much that is."""
    # why: imported when the command runs, so that `--help` imports no numpy or torch
    from snn_deploy.data.kitti import KittiDataset

    n, total = len(KittiDataset(data, split)), len(KittiDataset(data, "all"))
    return (
        f"no --split given: scoring the {split} split ({n} of the {plural(total, 'frame')} of "
        f"{data}); "
        "--split all scores every frame"
    )
