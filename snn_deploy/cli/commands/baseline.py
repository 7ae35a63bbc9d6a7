"""``snn-deploy baseline``: classical CPU baselines beside SpikeCloudNet."""

from __future__ import annotations

import click

from snn_deploy.cli.options import FRAMES, SEED, integer
from snn_deploy.errors import UserError
from snn_deploy.fsutil import atomic_write, check_output_file
from snn_deploy.wording import plural


@click.group(short_help="Classical CPU baselines run on the same data as SpikeCloudNet.")
def command() -> None:
    """Classical CPU baselines run on the same data as SpikeCloudNet."""


@command.command(
    "people-rfc", short_help="Random Forest people detector of paper 001, with MLP and PointNet."
)
@click.option(
    "--data",
    required=True,
    type=click.Path(file_okay=False, exists=True),
    help="KITTI-format tree (real KITTI or `snn-deploy simulate` output).",
)
@click.option("--json", "as_json", is_flag=True, help="Print only the JSON report on stdout.")
@click.option(
    "--runs",
    default=5,
    show_default=True,
    type=integer(1, 1000),
    help="Seeded train/test runs to average.",
)
@click.option(
    "--models",
    default="rfc,mlp,pointnet",
    show_default=True,
    help="Comma-separated subset of rfc, mlp, pointnet.",
)
@click.option(
    "--seed", default=0, show_default=True, type=SEED, help="Seed of run 0 (run i uses seed + i)."
)
@click.option("--split", default="all", show_default=True, help="ImageSets split to read, or all.")
@click.option("--max-frames", type=FRAMES, default=None, help="Use only the first N frames.")
@click.option(
    "--fov",
    type=click.Choice(["auto", "camera", "all"]),
    default="auto",
    show_default=True,
    help="camera: keep points in the camera image (real KITTI labels cover only those); "
    "auto: camera for trees without sensor.json.",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also write the JSON report to this file.",
)
def people_rfc(
    data: str,
    as_json: bool,
    runs: int,
    models: str,
    seed: int,
    split: str,
    max_frames: int | None,
    fov: str,
    out: str | None,
) -> None:
    """Random Forest people detector of paper 001 with its MLP and PointNet comparisons.

    Region-growing ground removal, DBSCAN segments, a 75-d feature vector per segment, then
    each model is trained on 80 % of the frames and tested on the rest, averaged over RUNS
    seeded splits: precision, recall, F1 and support per person, inference ms per frame and per
    stage, training time (the paper's Table 2).
    """
    import json
    import os

    # why: imported when the command runs, so that `--help` imports no numpy or torch
    from snn_deploy.baselines.people_rfc import format_table, load_frames, run_experiment

    if out is not None:
        check_output_file(out, inputs=(data,), option="--out")
    names = tuple(m.strip() for m in models.split(",") if m.strip())
    if max_frames is not None and max_frames < 2:
        raise UserError(f"--max-frames must be >= 2 for an 80/20 frame split, got {max_frames}")
    frames = load_frames(data, split=split, fov=fov, max_frames=max_frames)
    report = run_experiment(frames, names, runs=runs, seed=seed)
    report["data"] = str(data)
    text = json.dumps(report, indent=2)
    if out is not None:
        atomic_write(out, text + "\n")
    if as_json:
        click.echo(text)
    else:
        click.echo(format_table(report, dataset=os.path.basename(os.path.normpath(data))))


@command.command("convert-labels", short_help="Convert labels between KITTI and paper 001's JSON.")
@click.argument("src", type=click.Path(file_okay=False, exists=True))
@click.argument("dst", type=click.Path(file_okay=False))
@click.option(
    "--to",
    "target",
    type=click.Choice(["paper", "kitti"]),
    required=True,
    help="paper: KITTI tree SRC -> one annotation JSON per frame in DST; kitti: JSON files in "
    "SRC -> DST/training/label_2 (DST must hold each frame's calib).",
)
def convert_labels(src: str, dst: str, target: str) -> None:
    """Convert labels between KITTI label_2 and paper 001's annotation format (its Table 1)."""
    # why: imported when the command runs, so that `--help` imports no numpy or torch
    from snn_deploy.baselines.annotations import convert_labels as convert

    count, kind, where = convert(src, dst, target)
    click.echo(f"wrote {plural(count, f'{kind} file')} to {where}")
