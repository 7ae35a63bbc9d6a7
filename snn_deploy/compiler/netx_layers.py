"""The partitioner's view of any lava-dl netx file, from the one netx reader.

:func:`read_netx_layers` reads the file with :func:`snn_deploy.netx.read_netx` (netx-strict) and
turns its layers into the partitioner's :class:`~snn_deploy.compiler.partition.LayerGeometry`.
A conv first layer needs an input shape: given, from ``manifest.json`` next to the file (a DEPLOY
directory), or inferred explicitly by :func:`snn_deploy.netx.infer_input_shape` (the smallest
input that fits); the notes returned say which.
"""

from __future__ import annotations

from pathlib import Path

from snn_deploy.compiler.partition import LayerGeometry
from snn_deploy.netx import infer_input_shape, read_netx


def _box(shape: tuple[int, ...]) -> tuple[int, int, int]:
    return tuple(shape) if len(shape) == 3 else (1, 1, int(sum(shape) if len(shape) == 1 else 0))


def read_netx_layers(
    path: str | Path, input_shape: tuple[int, int, int] | None = None, weight_bits: int = 8
) -> tuple[list[LayerGeometry], list[str]]:
    """Layer geometries of a netx file (data-flow order) and notes on what was inferred."""
    from snn_deploy.deploy import manifest_input_shape

    path = Path(path)
    notes: list[str] = []
    if input_shape is None:
        input_shape = manifest_input_shape(path.parent)
        if input_shape is not None:
            notes.append(f"input shape {input_shape} from {path.parent / 'manifest.json'}")
    if input_shape is None:
        inferred = infer_input_shape(path)
        if inferred is not None:
            input_shape, note = inferred
            notes.append(note)
    network = read_netx(path, input_shape=input_shape)
    layers = []
    for layer in network.layers:
        geom = layer.geometry
        in_shape = None if layer.kind == "input" else _box(geom.in_shape)
        if layer.recurrent:  # a dense_rec layer also listens to its own outputs
            in_shape = (1, 1, geom.fan_in)
        layers.append(
            LayerGeometry(
                geom.name,
                layer.kind,
                _box(geom.out_shape),
                in_shape,
                geom.kernel,
                geom.stride,
                geom.padding,
                geom.dilation,
                geom.groups,
                weight_bits,
                # lava-dl's sigma-delta input layers are fed by an input adapter, not neuro cores
                on_cores=not (layer.kind == "input" and layer.neuron_type == "SDNN"),
            )  # fmt: skip
        )
    return layers, notes
