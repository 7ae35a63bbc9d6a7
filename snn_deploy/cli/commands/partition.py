"""``snn-deploy partition``: size any lava-dl netx network on a target's neuro cores."""

from __future__ import annotations

from pathlib import Path

import click

from snn_deploy.cli.options import num_layers_option
from snn_deploy.compiler.input_layer import INPUT_LAYER_CHOICES, INPUT_LAYER_HELP
from snn_deploy.errors import UserError
from snn_deploy.wording import plural


def _shape(text: str | None):
    if text is None:
        return None
    try:
        parts = tuple(int(v) for v in text.split(","))
    except ValueError:
        parts = ()
    if len(parts) != 3:
        raise click.BadParameter("give X,Y,C (three integers)", param_hint="--input-shape")
    return parts


def _check_not_a_directory(path: Path) -> None:
    """NET is a file; a DEPLOY directory is pointed to its netx file."""
    if not path.is_dir():
        return
    # why: snn_deploy.deploy imports numpy and pydantic; only a directory argument needs it
    from snn_deploy.deploy import BACKBONE

    if (path / BACKBONE).is_file():
        raise UserError(f"{path}: is a DEPLOY directory; partition takes a netx file: give "
                        f"{path / BACKBONE}")  # fmt: skip
    raise UserError(f"{path}: is a directory; partition takes a netx .net file")


@click.command(short_help="Place a netx network on a target's cores.")
@click.argument("net", type=click.Path())
@click.option("--target", default="loihi2", show_default=True, help="Target name or YAML file.")
@click.option("--input-shape", help="X,Y,C of the input when the file has no input layer.")
@click.option("--input-layer", type=click.Choice(INPUT_LAYER_CHOICES), help=INPUT_LAYER_HELP)
@num_layers_option()
@click.option("--json", "as_json", is_flag=True, help="Print only JSON to stdout.")
def command(net, target, input_shape, input_layer, num_layers, as_json) -> None:
    """Place the layers of NET (a netx .net file) on TARGET's cores and print, per layer, the
    per-core registers of Intel's compiler log (AxonIn, NeuronGr, Neurons, Synapses = SynMem
    words, AxonMap, AxonMem), the tile, the bits stored per weight (a conv weight at the
    precision its values need, by lava-dl netx's optimize_weight_bits; a dense synapse as a
    16-bit weight slot and index, its weights' precision in brackets), the cores and the total.
    Layers are named layerN, N their place in netx's Network.layers, as every command names
    them."""
    import json

    # why: imported when the command runs, so that `--help` imports no numpy or torch
    from snn_deploy.compiler.partition import partition_netx, render_core_table

    _check_not_a_directory(Path(net))
    core_map, notes, tgt = partition_netx(net, target, _shape(input_shape), input_layer,
                                          num_layers)  # fmt: skip
    if as_json:
        out = core_map.as_dict()
        out["net"] = str(net)
        out["notes"] = notes
        click.echo(json.dumps(out, indent=2))
        return
    for note in notes:
        click.echo(f"note: {note}", err=True)
    click.echo(render_core_table(core_map))
    click.echo(
        f"{plural(core_map.total_cores, 'core')} on {plural(core_map.chips_used, 'chip')} of "
        f"{tgt.name}"
    )
