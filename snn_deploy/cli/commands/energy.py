"""``snn-deploy energy``: Table VII / VI from a run's real activity, per target."""

from __future__ import annotations

import click

from snn_deploy.cli.options import FRAMES, MESSAGE_BITS, STEPS, parallel_options

# the one definition of --input-layer (a light module, so --help stays fast)
from snn_deploy.compiler.input_layer import INPUT_LAYER_CHOICES, INPUT_LAYER_HELP
from snn_deploy.errors import UserError
from snn_deploy.fsutil import PLOT_SUFFIXES, atomic_write, check_output_file


@click.command(short_help="SynOps, latency and energy per target (Table VII).")
@click.argument("network", type=click.Path(exists=True))
@click.option("--data", type=click.Path(exists=True, file_okay=False),
              help="KITTI tree to run a DEPLOY on.")  # fmt: skip
@click.option("--frames", type=FRAMES, default=2, show_default=True, help="Frames of the split.")
@click.option("--split", default="all", show_default=True, help="ImageSets split, or 'all'.")
@click.option(
    "--input",
    "input_npy",
    type=click.Path(exists=True, dir_okay=False),
    help="For a netx file: input spikes (Lava shape + time axis) or input-layer bias, .npy.",
)
@click.option(
    "--steps",
    type=STEPS,
    help="For a netx file: time steps (default: the input's; with --activity, 1).",
)
@click.option(
    "--activity",
    metavar="R|FILE.json",
    help="For a netx file, instead of --input: price it at an ASSUMED activity, R = the "
    "fraction of each layer's neurons sending a message per step (0..1), or a JSON file of R "
    "per layer (list, or layer name -> R); no input, no emulator run.",
)
@click.option(
    "--input-layer",
    type=click.Choice(INPUT_LAYER_CHOICES),
    help="For a netx file. " + INPUT_LAYER_HELP + " On cores its neurons are priced there; "
    "through the adapter its messages are priced on the link they enter the board by.",
)
@click.option(
    "--input-message-bits",
    type=MESSAGE_BITS,
    default=None,
    help="For a netx file whose first layer is a synapse: graded input spike width (0 = "
    "binary; default: binary, and graded values are refused).",
)
@click.option(
    "--target",
    "targets",
    multiple=True,
    help="Targets to price (repeatable). Default: a DEPLOY's own board (its manifest's target) "
    "and agx-orin-15w, rtx2080, cpu; a netx file: loihi2, agx-orin-15w, rtx2080, cpu.",
)
@click.option(
    "--baseline",
    is_flag=True,
    help="Add the classical Random Forest people detector's per-frame CPU row.",
)
@click.option("--format", "fmt", type=click.Choice(["md", "csv", "json"]), default="md",
              show_default=True)  # fmt: skip
@click.option("--plot", type=click.Path(dir_okay=False), help="Write a PNG of E_dyn and T_BbTot.")
@click.option(
    "-o",
    "--out",
    "out_file",
    type=click.Path(dir_okay=False),
    help="Also write the table to this file.",
)
@parallel_options
def command(network, data, frames, split, input_npy, steps, activity, input_layer,
            input_message_bits, targets, baseline, fmt, plot, out_file, workers,
            cluster) -> None:  # fmt: skip
    """Per-layer SynOps, neuron updates, spike messages and tile hops from a real run, and per
    target T_Bb, T_BbTot, E_dyn and EDP (paper Table VII) with Table VI's sparsity, MACs, ACs,
    M_Sensor and M_Feat. NETWORK is a DEPLOY directory (with --data) or any netx file (with
    --input, or --activity for a price at an assumed activity). Every figure says whether it
    was measured, modelled or assumed, and from what.

    A DEPLOY's emulated frames run in parallel with --workers N or --cluster ADDRESS (Ray); the
    counts and everything priced from them are the same whatever the workers. The measured CPU
    times (the dense update, the dense full-scan reference, --baseline) are timed in this
    process after the frames, one at a time, and differ from run to run as timings do."""
    from pathlib import Path

    # why: imported when the command runs, so that `--help` imports no numpy or torch
    from snn_deploy.app.energy import (
        DEFAULT_TARGETS,
        activity_report,
        deployment_report,
        netx_report,
    )
    from snn_deploy.cost.tables import plot_report, render_csv, render_markdown

    inputs = (network, data, input_npy)
    if out_file:
        check_output_file(out_file, inputs=inputs, option="-o")
    if plot:
        check_output_file(plot, PLOT_SUFFIXES, inputs=inputs, option="--plot")
    progress = fmt != "json"
    path = Path(network)
    if path.is_dir():
        if not data:
            raise UserError("a DEPLOY directory needs --data (the frames to run)")
        for flag, given in (("--activity", activity), ("--input-layer", input_layer)):
            if given:
                raise UserError(f"{flag} is for a netx file, not a DEPLOY directory")
        # why: imported when the command runs (`--cluster` checks that Ray is installed)
        from snn_deploy.parallel import check_workers

        names = tuple(targets) or None  # None: the DEPLOY's own board and the hosts
        report = deployment_report(path, data, frames, names, split, progress, baseline,
                                   check_workers(workers, cluster))  # fmt: skip
    else:
        if workers is not None or cluster is not None:
            raise UserError("--workers and --cluster are for a DEPLOY directory's frames")
        names = tuple(targets) or DEFAULT_TARGETS
        if activity is not None and input_npy:
            raise UserError("give --input (a run) or --activity (an assumed activity), not both")
        if activity is not None:
            report = activity_report(path, activity, steps or 1, names, input_layer)
        elif not input_npy:
            raise UserError(
                f"{path}: a netx file needs --input (spikes or input-layer bias .npy) or "
                "--activity R"
            )
        else:
            report = netx_report(path, input_npy, steps, input_message_bits, names, progress,
                                 input_layer)  # fmt: skip
    text = _render(report, fmt, render_markdown, render_csv)
    if out_file:
        atomic_write(out_file, text)
    if plot:
        plot_report(report, plot)
    click.echo(text, nl=False)


def _render(report, fmt, md, csv) -> str:
    import json

    if fmt == "json":
        return json.dumps(report, indent=2) + "\n"
    return md(report) if fmt == "md" else csv(report)
