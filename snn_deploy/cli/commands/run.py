"""``snn-deploy run``: stream frames through the split deployment (backbone + host.onnx)."""

from __future__ import annotations

import click

from snn_deploy.cli.options import FRAMES, SCORE, check_device, integer, parallel_options


@click.command(short_help="Stream frames through the split deployment and time T_Tot.")
@click.argument("deploy", type=click.Path(file_okay=False))
@click.option("--data", required=True, type=click.Path(exists=True, file_okay=False),
              help="KITTI object tree (real or from snn-deploy simulate).")  # fmt: skip
@click.option("--frames", type=FRAMES, default=None, help="First N frames of the split (all).")
@click.option("--split", default="all", show_default=True,
              help="ImageSets split, or 'all' for every frame.")  # fmt: skip
@click.option("--backend", type=click.Choice(["emulator", "lava", "torch"]), default="emulator",
              show_default=True, help="How the backbone runs.")  # fmt: skip
@click.option(
    "--device", default="cpu", show_default=True, help="torch device: cpu, cuda or cuda:N."
)
@click.option(
    "--realtime",
    is_flag=True,
    help="Pace scanlines at the sensor's rate and report updates that miss their slot.",
)
@click.option(
    "--checkpoint",
    type=click.Path(dir_okay=False),
    help="torch backend: the float checkpoint compiled into DEPLOY (default: its name).",
)
@click.option(
    "--dense-checkpoint",
    type=click.Path(dir_okay=False),
    help="Trained dense-reference checkpoint (else it is timed with untrained weights).",
)
@click.option("-o", "--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Output directory (detections, PNGs, run.json).")  # fmt: skip
@click.option("--score-threshold", type=SCORE, default=None,
              help="BEV pictures: draw boxes scoring at least this (default: the recipe's "
              "model.head.display_score_threshold). Result files keep every decoded box.",
              )  # fmt: skip
@click.option("--repeats", type=integer(1, 100), default=3, show_default=True,
              help="Time each frame this many times (1 to 100); the table and run.json give the "
              "median with min to max.")  # fmt: skip
@click.option("--threads", type=integer(1, 256), default=1, show_default=True,
              help="torch CPU threads while timing (1 to 256): on a shared machine more threads "
              "wait for each other and the times swing.")  # fmt: skip
@click.option("--force", is_flag=True, help="Replace OUT if it holds an earlier run's output.")
@click.option("--json", "as_json", is_flag=True, help="Print only the JSON summary to stdout.")
@parallel_options
def command(deploy, data, frames, split, backend, device, realtime, checkpoint, dense_checkpoint,
            out_dir, score_threshold, repeats, threads, force, as_json, workers,
            cluster) -> None:  # fmt: skip
    """Stream each frame of DATA scanline by scanline through the DEPLOY backbone, sum the tap
    spikes on the host, run host.onnx once per scan and decode boxes. Writes KITTI result files
    (OUT/data/NNNNNN.txt), a BEV PNG per frame and a latency pipeline PNG, and measures the
    end-to-end latency T_Tot beside the dense full-scan reference on this machine (median and
    min to max of --repeats timed runs per frame).

    Without --realtime the frames can run in parallel (--workers N, --cluster ADDRESS): the
    result files are the same bytes; each frame is then timed while the others run."""
    import json

    # why: imported when the command runs, so that `--help` imports no numpy or torch
    from snn_deploy.parallel import check_workers
    from snn_deploy.runtime.run import run_deployment, run_table

    check_device(device)
    parallel = check_workers(workers, cluster)
    s = run_deployment(
        deploy, data, out_dir, frames=frames, backend=backend, device=device, realtime=realtime,
        split=split, force=force, progress=not as_json, dense_checkpoint=dense_checkpoint,
        checkpoint=checkpoint, score_threshold=score_threshold, repeats=repeats, threads=threads,
        workers=parallel,
    )  # fmt: skip
    doc = s.as_dict()
    if as_json:
        click.echo(json.dumps(doc, indent=2))
        return
    click.echo(run_table(doc))
    click.echo(f"wrote {out_dir}")
