"""``snn-deploy emulate``: a netx file on the bit-exact emulator, every layer's output per step."""

from __future__ import annotations

import click

from snn_deploy.cli.options import check_device, netx_run_options
from snn_deploy.fsutil import atomic_write, check_output_file
from snn_deploy.wording import plural


@click.command(short_help="Run any netx file on the emulator; write every layer per step.")
@click.argument("net", type=click.Path(dir_okay=False))
@click.option("--input", "input_npy", required=True, type=click.Path(dir_okay=False),
              help="Input .npy (or an .npz of one array): spikes or graded values (shape + time "
              "axis), or an input layer's bias.")  # fmt: skip
@netx_run_options()
@click.option("--mode", type=click.Choice(["dense", "sparse"]), default="dense",
              show_default=True,
              help="Convolutions / matmuls, or scatter-add of the active inputs.")  # fmt: skip
@click.option("--device", default="cpu", show_default=True, help="torch device.")
@click.option("--state", is_flag=True, help="Also write each layer's neuron state (u, v or "
              "sigma, act, residue) as LAYER_VAR arrays after the outputs.")  # fmt: skip
@click.option("-o", "--out", "out_file", required=True, type=click.Path(dir_okay=False),
              help="Traces .npz: one array per layer (layer0, layer1, ...: the names partition "
              "and energy print), neuron shape + time.")  # fmt: skip
def command(net, input_npy, steps, input_message_bits, reset_interval, reset_offset, num_layers,
            mode, device, state, out_file) -> None:  # fmt: skip
    """Run NET (a netx .net file, CUBA or SDNN) on the emulator and write every layer's output
    at every step, in Lava's sink layout (the layer's neuron shape + time). Layer N (layerN) is
    netx.hdf5.Network(...).layers[N], as in every other command. A DEPLOY's backbone.net
    takes the input shape of its manifest.json, (x, y, f) + (T,). Works without Lava.

    lava-dl's recorded PilotNet-LIF vectors (tests/lava/lib/dl/netx/gts/pilotnet_lif, input
    image.npy): --reset-interval 16, as lava-dl's test runs them, matches their steps 0-16;
    the recording resets every 17 steps, so --reset-interval 17 matches all 24
    (docs/emulator.md, "PilotNet-LIF's recorded vectors")."""
    import io
    from pathlib import Path

    import numpy as np

    from snn_deploy.deploy import manifest_input_shape

    # why: imported when the command runs, so that `--help` imports no numpy or torch
    from snn_deploy.emulator.inputs import load_netx_input, run_input
    from snn_deploy.emulator.trace import RECORDABLE
    from snn_deploy.netx import layer_name

    check_output_file(out_file, (".npz",), inputs=(net, input_npy), option="-o")
    check_device(device)
    inp = load_netx_input(net, input_npy, steps, input_message_bits, reset_interval, reset_offset,
                          num_layers, manifest_input_shape(Path(net).parent))  # fmt: skip
    record = RECORDABLE if state else ("s",)
    trace = run_input(inp, record, mode=mode, device=device)
    arrays = {layer_name(i): layer.s for i, layer in enumerate(trace.layers)}
    if state:
        for i, layer in enumerate(trace.layers):
            for name in RECORDABLE:
                if name != "s" and getattr(layer, name) is not None:
                    arrays[f"{layer_name(i)}_{name}"] = getattr(layer, name)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write(out_file, buf.getvalue())
    shapes = ", ".join(f"{k} {tuple(v.shape)}" for k, v in arrays.items() if "_" not in k)
    click.echo(
        f"{inp.kind}, {plural(inp.num_steps, 'step')}, {plural(len(trace.layers), 'layer')}: "
        f"{shapes} -> {out_file}"
    )
