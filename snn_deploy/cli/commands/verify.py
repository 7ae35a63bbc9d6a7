"""``snn-deploy verify``: Lava's fixed-point CPU simulation against the bit-exact emulator."""

from __future__ import annotations

import click

from snn_deploy.cli.options import (
    FRAMES,
    check_device,
    given,
    netx_run_options,
    parallel_options,
    refuse_options,
)
from snn_deploy.errors import UserError
from snn_deploy.wording import plural


@click.command(short_help="Compare Lava with the emulator, spike for spike: DEPLOY or NET.")
@click.argument("deploy", type=click.Path(), metavar="DEPLOY|NET")
@click.option("--data", type=click.Path(), help="DEPLOY: KITTI-format dataset root.")
@click.option("--frames", default=1, show_default=True, type=FRAMES,
              help="DEPLOY: frames to verify.")  # fmt: skip
@click.option("--split", default="all", show_default=True,
              help="DEPLOY: ImageSets split, or 'all' (every frame).")  # fmt: skip
@click.option("--input", "input_npy", type=click.Path(dir_okay=False),
              help="NET: input .npy or one-array .npz (spikes or graded values + time axis, or "
              "an input layer's bias).")  # fmt: skip
@netx_run_options("NET: ")
@click.option(
    "--mode",
    type=click.Choice(["dense", "sparse"]),
    default="dense",
    show_default=True,
    help="Emulator evaluation: convolutions, or scatter-add of the active inputs.",
)
@click.option("--device", default="cpu", show_default=True, help="Emulator torch device.")
@click.option("--spikes-only", is_flag=True, help="Compare outputs only (skip neuron state).")
@click.option("--json", "as_json", is_flag=True, help="Print only the JSON report to stdout.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@parallel_options
def command(deploy, data, frames, split, input_npy, steps, input_message_bits, reset_interval,
            reset_offset, num_layers, mode, device, spikes_only, as_json, quiet, workers,
            cluster) -> None:  # fmt: skip
    """DEPLOY (with --data): stream FRAMES frames of DATA, encoded with DEPLOY's recipe, through
    Lava's CPU simulation of DEPLOY/backbone.net (Loihi2SimCfg, fixed_pt) and through the
    emulator; compare every layer's spikes (and u, v) at every step, the taps' spike sums and the
    boxes host.onnx makes from them. NET (a netx .net file, with --input): run it on Lava's
    fixed_pt models and on the emulator with the same input; compare every layer's output and
    neuron state at every step. Exit 1 on any mismatch, naming the first divergence.

    A DEPLOY's frames can run in parallel (--workers N, --cluster ADDRESS): the report is the
    same but for the measured lava_seconds and emulator_seconds of each frame."""
    from pathlib import Path

    path = Path(deploy)
    ctx = click.get_current_context()
    net_only = {"--input": input_npy is not None, "--steps": steps is not None,
                "--input-message-bits": input_message_bits is not None,
                "--reset-interval": reset_interval is not None,
                "--reset-offset": given(ctx, "reset_offset"),
                "--num-layers": num_layers is not None}  # fmt: skip
    deploy_only = {"--data": data is not None, "--frames": given(ctx, "frames"),
                   "--split": given(ctx, "split"), "--workers": workers is not None,
                   "--cluster": cluster is not None}  # fmt: skip
    if path.is_file():
        if not input_npy:
            raise UserError(f"{path}: a netx file needs --input (the .npy to run it on)")
        refuse_options(deploy_only, "for a DEPLOY directory; a netx file takes --input")
    else:  # a DEPLOY (read after the Lava check below, so a missing one is that error)
        refuse_options(net_only, f"for a netx file; {path} is a DEPLOY directory, which takes "
                       "--data (its manifest has the schedule)")  # fmt: skip
        if not data:
            raise UserError("a DEPLOY directory needs --data (the frames to verify)")
    # why: lava.env imports multiprocessing and importlib.metadata (~20 ms on every `--help`)
    from snn_deploy.lava.env import require_lava

    require_lava("`snn-deploy verify`")  # before any work: nothing half-done without Lava
    check_device(device)
    if path.is_file():
        netx_kw = {"reset_interval": reset_interval, "reset_offset": reset_offset,
                   "num_layers": num_layers}  # fmt: skip
        _verify_net(path, input_npy, steps, input_message_bits, netx_kw, mode, device,
                    spikes_only, as_json)  # fmt: skip
        return
    # why: imported when the command runs (`--cluster` checks that Ray is installed)
    from snn_deploy.parallel import check_workers

    parallel = check_workers(workers, cluster)
    _verify_deploy(deploy, data, frames, split, mode, device, spikes_only, as_json, quiet,
                   parallel)  # fmt: skip


def _verify_net(path, input_npy, steps, bits, netx_kw, mode, device, spikes_only, as_json) -> None:
    import json

    # why: imported when the command runs, so that `--help` imports no numpy or torch
    from snn_deploy.verify.network import verify_netx

    report = verify_netx(path, input_npy, steps, bits, mode=mode, device=device,
                         spikes_only=spikes_only, **netx_kw)  # fmt: skip
    result = report.as_dict()
    if as_json:
        click.echo(json.dumps(result, indent=2))
    else:
        for layer in result["layers"]:
            counts = ", ".join(f"{k} {v}" for k, v in layer["mismatches"].items())
            click.echo(f"{layer['name']}: {counts} mismatches; nonzero outputs lava "
                       f"{layer['nonzero_lava']} emulator {layer['nonzero_emulator']}")  # fmt: skip
        click.echo(
            f"{result['input_kind']}, {plural(result['steps'], 'step')}, compared "
            f"{', '.join(result['compared'])}: {plural(report.total, 'mismatch', 'mismatches')}; "
            f"lava {report.lava_s:.1f} s, emulator {report.emulator_s:.2f} s"
        )
    if report.total:
        raise UserError(report.describe_failure())


def _verify_deploy(deploy, data, frames, split, mode, device, spikes_only, as_json, quiet,
                   workers):  # fmt: skip
    import json

    # why: imported when the command runs, so that `--help` imports no numpy or torch
    from snn_deploy.verify.deployment import describe_failure, verify_deployment

    variables = ("s",) if spikes_only else ("u", "v", "s")
    report = verify_deployment(
        deploy, data, frames=frames, split=split, device=device, mode=mode,
        variables=variables, progress=not quiet, workers=workers,
    )  # fmt: skip
    result = report.as_dict()
    if as_json:
        click.echo(json.dumps(result, indent=2))
    else:
        for f in report.frames:
            d = f.as_dict()
            click.echo(
                f"frame {f.frame}: {plural(f.num_steps, 'step')}, "
                f"{plural(len(f.layer_mismatches), 'layer')}, "
                f"{plural(d['total_mismatches'], 'mismatch', 'mismatches')}; spikes "
                + " ".join(str(s["spikes_lava"]) for s in f.layer_spikes)
                + f"; boxes lava {f.detections['lava']} emulator {f.detections['emulator']}; "
                f"lava {f.lava_s:.1f} s, emulator {f.emulator_s:.2f} s"
            )
        click.echo(
            f"compared {', '.join(result['compared'])}: "
            f"{plural(report.total, 'mismatch', 'mismatches')}"
        )
    if report.total:
        raise UserError(describe_failure(report))
