"""``snn-deploy compile``: a checkpoint -> a DEPLOY directory for Loihi 2 + host."""

from __future__ import annotations

import click

from snn_deploy.cli.options import FRAMES, check_device, integer
from snn_deploy.wording import plural


@click.command(short_help="Compile a checkpoint into a Loihi 2 + host deployment.")
@click.argument("checkpoint")
@click.option("--target", default="loihi2", show_default=True, help="Target name or YAML file.")
@click.option(
    "-o", "--output", "out_dir", required=True, type=click.Path(), help="DEPLOY directory to write."
)
@click.option("--force", is_flag=True, help="Replace DEPLOY if it holds an earlier deployment.")
@click.option(
    "--data", type=click.Path(), help="KITTI-format dataset: AP before/after, finetuning."
)
@click.option(
    "--finetune-epochs",
    default=0,
    show_default=True,
    type=integer(0, 100_000),
    help="QAT epochs (needs --data).",
)
@click.option(
    "--input-message-bits",
    default=8,
    show_default=True,
    type=integer(1, 24),
    help="Bits of the graded input spikes.",
)
@click.option("--max-frames", type=FRAMES, help="Use only the first frames of each split.")
@click.option("--device", default="cpu", show_default=True, help="torch device for finetuning.")
@click.option(
    "--emit", "emit", multiple=True, type=click.Choice(["nir"]), help="Extra formats to write."
)
@click.option("--json", "as_json", is_flag=True, help="Print only a JSON summary to stdout.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def command(
    checkpoint,
    target,
    out_dir,
    force,
    data,
    finetune_epochs,
    input_message_bits,
    max_frames,
    device,
    emit,
    as_json,
    quiet,
) -> None:
    """Compile CHECKPOINT (a path, or a packaged name: default, edge) into -o DEPLOY.

    Fuses BatchNorm, maps PLIF to CUBA-LIF, quantises to 8-bit even weights, optionally
    finetunes with the fixed-point forward in the loop, partitions onto neuro cores and writes
    backbone.net (netx), host.onnx, manifest.json and report.md.
    """
    import json

    # why: imported when the command runs, so that `--help` imports no numpy or torch
    from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint

    check_device(device)

    options = CompileOptions(
        target=target,
        input_message_bits=input_message_bits,
        data=data,
        finetune_epochs=finetune_epochs,
        emit_nir="nir" in emit,
        force=force,
        progress=not quiet,
        device=device,
        max_frames=max_frames,
    )
    result = compile_checkpoint(checkpoint, out_dir, options)
    summary = result.summary()
    for line in summary["metrics"].get("ap_scored", {}).get("warnings", []):
        click.echo(f"warning: {line}", err=True)  # stderr: --json keeps stdout one document
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    click.echo(
        f"compiled {summary['checkpoint']['name']} -> {summary['deploy']}: "
        f"{plural(summary['layers'], 'layer')}, {plural(summary['cores'], 'core')} on "
        f"{plural(summary['chips'], 'chip')}, {plural(summary['num_steps'], 'step')} per frame"
    )
    if summary["overflow_risk_layers"]:
        click.echo(
            f"note: worst-case 24-bit overflow possible in "
            f"{'layer' if len(summary['overflow_risk_layers']) == 1 else 'layers'} "
            f"{summary['overflow_risk_layers']} (see report.md)"
        )
    metrics = summary["metrics"]
    if "ap_scored" in metrics:
        # why: imported when the command runs, so that `--help` imports no numpy or torch
        from snn_deploy.compiler.emit.report import scored_line

        ap = ", ".join(f"{k} {'-' if v is None else f'{v:.2f}'}" for k, v in metrics["ap"].items())
        click.echo(f"AP ({metrics['ap_metric']}) on {scored_line(metrics['ap_scored'])}: {ap}")
    for name, seconds in summary["timings_s"].items():
        click.echo(f"  {name:<12} {seconds:8.3f} s")
