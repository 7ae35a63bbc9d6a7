"""``snn-deploy energy``: Table VII / VI from a run's real activity, per target."""

from __future__ import annotations

import click

from snn_deploy.cli.options import (
    FRAMES,
    given,
    integer,
    netx_run_options,
    parallel_options,
    refuse_options,
)

# the one definition of --input-layer (a light module, so --help stays fast)
from snn_deploy.compiler.input_layer import INPUT_LAYER_CHOICES, INPUT_LAYER_HELP
from snn_deploy.errors import UserError
from snn_deploy.fsutil import PLOT_SUFFIXES, atomic_write, check_output_file

DEFAULT_FRAMES = 2


@click.command(short_help="SynOps, latency and energy per target (Table VII).")
@click.argument("network", type=click.Path(exists=True))
@click.option("--data", type=click.Path(exists=True, file_okay=False),
              help="DEPLOY: the KITTI tree to run it on.")  # fmt: skip
@click.option("--frames", type=FRAMES, default=None,
              help=f"DEPLOY: frames of the split (default: {DEFAULT_FRAMES}, or all when the "
              "split has fewer; more than it has is refused).")  # fmt: skip
@click.option("--split", default="all", show_default=True,
              help="DEPLOY: ImageSets split, or 'all'.")  # fmt: skip
@click.option(
    "--repeats",
    type=integer(1, 100),
    default=None,
    help="Time each figure measured on this CPU this many times (1 to 100; default: as `run "
    "--repeats`); rows give the median, with min to max and the load in their notes, as `run` "
    "does.",
)
@click.option(
    "--input",
    "input_npy",
    type=click.Path(exists=True, dir_okay=False),
    help="For a netx file: input spikes (Lava shape + time axis) or input-layer bias, .npy "
    "(or an .npz of one array).",
)
@netx_run_options("For a netx file: ", steps_help="; with --activity, 1")
@click.option(
    "--activity",
    metavar="R|FILE.json",
    help="For a netx file, instead of --input: price it at an ASSUMED activity, R = the "
    "fraction of each layer's neurons sending a message per step (0..1), or a JSON file of R "
    "per layer (format: docs/cost-model.md, 'Pricing at an assumed activity': a list, or an "
    'object keyed by the layer names partition prints, layerN, or N alone, plus "input" for '
    "a file without an input layer); no input, no emulator run.",
)
@click.option(
    "--input-layer",
    type=click.Choice(INPUT_LAYER_CHOICES),
    help="For a netx file. " + INPUT_LAYER_HELP + " On cores its neurons are priced there; "
    "through the adapter its messages are priced on the link they enter the board by.",
)
@click.option(
    "--target",
    "targets",
    multiple=True,
    help="Targets to price (repeatable). Default: a DEPLOY's own board (its manifest's target) "
    "and agx-orin-15w, rtx2080, cpu; a netx file: loihi2, agx-orin-15w, rtx2080, cpu. A board "
    "a DEPLOY's core map does not fit is refused.",
)
@click.option(
    "--baseline",
    is_flag=True,
    help="DEPLOY: add the classical Random Forest people detector's per-frame CPU row.",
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
def command(network, data, frames, split, repeats, input_npy, steps, input_message_bits,
            reset_interval, reset_offset, num_layers, activity, input_layer, targets, baseline,
            fmt, plot, out_file, workers, cluster) -> None:  # fmt: skip
    """Per-layer SynOps, neuron updates, spike messages and tile hops from a real run, and per
    target T_Bb, T_BbTot, E_dyn and EDP (paper Table VII) with Table VI's sparsity, MACs, ACs,
    M_Sensor and M_Feat. NETWORK is a DEPLOY directory (with --data) or any netx file (with
    --input, or --activity for a price at an assumed activity). Every figure says whether it
    was measured, modelled or assumed, and from what. Layers are named as partition, emulate
    and verify name them (layerN = netx's Network.layers[N]).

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
        is_activity_file,
        netx_report,
    )
    from snn_deploy.cost.tables import plot_report, render_csv, render_markdown

    ctx = click.get_current_context()
    path = Path(network)
    activity_file = activity if activity is not None and is_activity_file(activity) else None
    inputs = (network, data, input_npy, activity_file)
    if out_file:
        check_output_file(out_file, inputs=inputs, option="-o")
    if plot:
        check_output_file(plot, PLOT_SUFFIXES, inputs=inputs, option="--plot")
    progress = fmt != "json"
    timing = {} if repeats is None else {"repeats": repeats}  # else the app's default, run's
    run_options = {"--steps": steps is not None,
                   "--input-message-bits": input_message_bits is not None,
                   "--reset-interval": reset_interval is not None,
                   "--reset-offset": given(ctx, "reset_offset"),
                   "--num-layers": num_layers is not None}  # fmt: skip
    if path.is_dir():
        _check_deploy_dir(path)
        refuse_options({"--input": input_npy is not None, "--activity": activity is not None,
                        "--input-layer": input_layer is not None, **run_options},
                       "for a netx file, not a DEPLOY directory (its manifest has the input "
                       "and the schedule; --data gives the frames)")  # fmt: skip
        if not data:
            raise UserError(f"{path}: a DEPLOY directory needs --data (the frames to run)")
        # why: imported when the command runs (`--cluster` checks that Ray is installed)
        from snn_deploy.parallel import check_workers

        names = tuple(targets) or None  # None: the DEPLOY's own board and the hosts
        report = deployment_report(
            path, data, frames or DEFAULT_FRAMES, names, split, progress, baseline,
            exact_frames=frames is not None, workers=check_workers(workers, cluster), **timing,
        )  # fmt: skip
    else:
        refuse_options({"--data": data is not None, "--frames": frames is not None,
                        "--split": given(ctx, "split"), "--baseline": baseline,
                        "--workers": workers is not None, "--cluster": cluster is not None},
                       "for a DEPLOY directory; a netx file takes --input or "
                       "--activity")  # fmt: skip
        names = tuple(targets) or DEFAULT_TARGETS
        netx_kw = {"reset_interval": reset_interval, "reset_offset": reset_offset,
                   "num_layers": num_layers}  # fmt: skip
        if activity is not None and input_npy:
            raise UserError("give --input (a run) or --activity (an assumed activity), not both")
        if activity is not None:
            refuse_options({k: run_options[k] for k in ("--input-message-bits",
                            "--reset-interval", "--reset-offset")},
                           "for a run on --input; --activity prices an assumed activity "
                           "without one")  # fmt: skip
            report = activity_report(path, activity, steps or 1, names, input_layer,
                                     num_layers=num_layers, **timing)  # fmt: skip
        elif not input_npy:
            raise UserError(
                f"{path}: a netx file needs --input (spikes or input-layer bias .npy) or "
                "--activity R"
            )
        else:
            report = netx_report(path, input_npy, steps, input_message_bits, names, progress,
                                 input_layer, **timing, **netx_kw)  # fmt: skip
    text = _render(report, fmt, render_markdown, render_csv)
    if out_file:
        atomic_write(out_file, text)
    if plot:
        plot_report(report, plot)
    click.echo(text, nl=False)


def _check_deploy_dir(path) -> None:
    """A directory NETWORK must be a DEPLOY (it holds a manifest)."""
    # why: snn_deploy.deploy imports numpy and pydantic; only a directory argument needs it
    from snn_deploy.deploy import MANIFEST

    if not (path / MANIFEST).is_file():
        raise UserError(
            f"{path}: not a DEPLOY directory (no {MANIFEST}); NETWORK is a directory written by "
            "`snn-deploy compile -o` or a netx .net file"
        )


def _render(report, fmt, md, csv) -> str:
    import json

    if fmt == "json":
        return json.dumps(report, indent=2) + "\n"
    return md(report) if fmt == "md" else csv(report)
