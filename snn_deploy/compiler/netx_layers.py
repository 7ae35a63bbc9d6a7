"""The partitioner's view of any lava-dl netx file, from the one netx reader.

:func:`read_netx_layers` reads the file with :func:`snn_deploy.netx.read_netx` (netx-strict,
with its weights) and gives its layers' :class:`~snn_deploy.netx.LayerGeometry` with the
precision each layer's weights need (:func:`snn_deploy.compiler.resources.weight_precision`),
which neurons are sigma-delta ones and, by Intel's tutorials' default, which input layer sits on
neuro cores (:func:`snn_deploy.compiler.input_layer.input_on_cores`).
A conv first layer needs an input shape: given, from ``manifest.json`` next to the file (a DEPLOY
directory), or inferred explicitly by :func:`snn_deploy.netx.infer_input_shape` (the smallest
input that fits); the notes returned say which.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from snn_deploy.compiler.input_layer import input_on_cores
from snn_deploy.compiler.passes.quantise import weight_range
from snn_deploy.compiler.resources import weight_precision
from snn_deploy.deploy import manifest_input_shape
from snn_deploy.errors import UserError
from snn_deploy.netx import LayerGeometry, NetxNetwork, infer_input_shape, read_netx


def read_netx_layers(
    path: str | Path,
    input_shape: tuple[int, ...] | None = None,
    weight_bits: int = 8,
    num_layers: int | None = None,
) -> tuple[list[LayerGeometry], list[str]]:
    """Layer geometries of a netx file (data-flow order) and notes on what was inferred;
    ``num_layers``: netx's, only the file's first N blocks."""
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
    network = read_netx(path, input_shape=input_shape, params=True, num_layers=num_layers)
    return partition_geometry(network, weight_bits), notes


def partition_geometry(network: NetxNetwork, weight_bits: int = 8) -> list[LayerGeometry]:
    """The layers of a read netx network as the partitioner places them. ``weight_bits`` is the
    target's weight width: the precision of a layer read without its weights, and the most any
    layer is given; a stored weight beyond what it holds (the compiler's range) is a UserError
    naming the layer."""
    lo, hi = weight_range(weight_bits)
    out = []
    for layer in network.layers:
        span = layer.weight_span
        if span is not None and (span[0] < lo or span[1] > hi):
            raise UserError(
                f"{network.path}: {layer.name}: 'weight' holds values from {span[0]} to "
                f"{span[1]}, beyond the target's {weight_bits}-bit weights [{lo}, {hi}]"
            )
        bits = weight_bits
        if layer.weight is not None:
            w = layer.weight.reshape(layer.weight.shape[0], -1)
            if layer.weight_rec is not None:  # netx optimises the two matrices together
                w = np.hstack((w, layer.weight_rec))
            bits = min(weight_bits, weight_precision(w))
        geom = replace(layer.geometry, weight_bits=bits, sigma_delta=layer.neuron_type == "SDNN")
        if geom.kind == "input":
            geom = replace(geom, on_cores=input_on_cores(geom, None))
        out.append(geom)
    return out
