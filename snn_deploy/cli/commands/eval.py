"""``snn-deploy eval``: KITTI-style AP of a checkpoint on a split."""

from __future__ import annotations

import click


def _fmt(v) -> str:
    return "   -" if v is None else f"{v:5.1f}"


@click.command()
@click.argument("checkpoint")
@click.option(
    "--data",
    required=True,
    type=click.Path(file_okay=False),
    help="KITTI-format tree (real KITTI or `snn-deploy simulate` output).",
)
@click.option("--split", default="val", show_default=True, help="ImageSets split to evaluate.")
@click.option("--json", "as_json", is_flag=True, help="Print only the JSON AP table on stdout.")
@click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True)
@click.option(
    "--score-threshold",
    type=click.FloatRange(0.0, 1.0),
    default=None,
    help="Drop detections below this score (default: the recipe's head.score_threshold).",
)
def command(
    checkpoint: str, data: str, split: str, as_json: bool, device: str, score_threshold
) -> None:
    """Average precision (KITTI R40, BEV and 3D, rotated IoU 0.7 car / 0.5 pedestrian and
    cyclist) per class and difficulty. CHECKPOINT is a path or `default` (the packaged one).

    Objects whose centre lies outside the model's BEV grid are ignored (neither missed nor
    matched); a class without ground truth has no AP (null).
    """
    import json

    from snn_deploy.errors import UserError
    from snn_deploy.evaluation.run import evaluate_checkpoint

    if device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise UserError("--device cuda: no CUDA device is visible")
    ap = evaluate_checkpoint(
        checkpoint, data, split, device=device, score_threshold=score_threshold, progress=True
    )
    if as_json:
        click.echo(json.dumps(ap, indent=2))
        return
    click.echo(f"AP (R40, %) on {data} split {split}")
    click.echo(f"{'class':<12}{'metric':<8}{'easy':>7}{'mod.':>7}{'hard':>7}")
    for cls, per_metric in ap.items():
        for metric, vals in per_metric.items():
            click.echo(
                f"{cls:<12}{metric:<8}  {_fmt(vals['easy'])}  {_fmt(vals['moderate'])}  "
                f"{_fmt(vals['hard'])}"
            )
