"""Import a SpikeCloudNet checkpoint into the IR (stage ``imported``).

The backbone must be SCNet: a chain of blocks, each exactly ``conv`` (Conv2d) -> ``bn``
(BatchNorm2d with running statistics) -> ``plif`` (PLIF). Anything else is a ``UserError`` that
names the block and the module or field at fault; the checkpoint loader has already refused other
architectures, NaN/infinite weights and state dicts that do not fit the recipe.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from snn_deploy.compiler.ir import BatchNorm, ConvLayer, Graph, InputLayer, PLIFNeuron
from snn_deploy.errors import UserError
from snn_deploy.fsutil import sha256_file
from snn_deploy.models.checkpoint import PACKAGED, load_checkpoint, resolve_checkpoint_path
from snn_deploy.models.plif import PLIF
from snn_deploy.netx.format import conv_output_size
from snn_deploy.wording import plural

BLOCK_MODULES = ("conv", "bn", "plif")


@dataclass
class Imported:
    """An imported checkpoint: the IR, the loaded model (for the host half) and provenance."""

    graph: Graph
    checkpoint: Any  # snn_deploy.models.checkpoint.Checkpoint
    name: str
    sha256: str


def _array(t, what: str) -> np.ndarray:
    if t is None:
        raise UserError(f"{what} is missing")
    arr = t.detach().cpu().double().numpy().copy()
    if not np.all(np.isfinite(arr)):
        raise UserError(
            f"{what} has {plural(int((~np.isfinite(arr)).sum()), 'NaN/infinite value')}"
        )
    return arr


def _block_layer(i: int, block, in_shape: tuple[int, int, int]) -> ConvLayer:
    from torch import nn

    name = f"backbone.blocks.{i}"
    children = dict(block.named_children())
    unknown = sorted(set(children) - set(BLOCK_MODULES))
    if unknown:
        kinds = ", ".join(f"{k} ({type(children[k]).__name__})" for k in unknown)
        raise UserError(f"{name}: unknown layer(s) {kinds}; a block is conv -> bn -> plif")
    for key, cls in (("conv", nn.Conv2d), ("bn", nn.BatchNorm2d), ("plif", PLIF)):
        if key not in children:
            raise UserError(
                f"{name}: missing '{key}' ({cls.__name__}); a block is conv -> bn -> plif"
            )
        if not isinstance(children[key], cls):
            raise UserError(
                f"{name}.{key}: unknown layer {type(children[key]).__name__}, "
                f"expected {cls.__name__}"
            )
    conv, bn, plif = block.conv, block.bn, block.plif
    if conv.padding_mode != "zeros" or isinstance(conv.padding, str):
        raise UserError(f"{name}.conv: padding {conv.padding!r}/{conv.padding_mode} unsupported")
    if tuple(conv.dilation) != (1, 1):
        raise UserError(f"{name}.conv: dilation {tuple(conv.dilation)} is not supported by netx")
    weight = _array(conv.weight, f"{name}.conv.weight")
    if bn.running_mean is None or bn.running_var is None:
        raise UserError(
            f"{name}.bn: missing BatchNorm statistics (running_mean/running_var); "
            "train with track_running_stats=True"
        )
    gamma = _array(bn.weight, f"{name}.bn.weight") if bn.affine else np.ones(bn.num_features)
    beta = _array(bn.bias, f"{name}.bn.bias") if bn.affine else np.zeros(bn.num_features)
    norm = BatchNorm(
        gamma=gamma,
        beta=beta,
        mean=_array(bn.running_mean, f"{name}.bn.running_mean"),
        var=_array(bn.running_var, f"{name}.bn.running_var"),
        eps=float(bn.eps),
    )
    if np.any(norm.var < 0):
        raise UserError(f"{name}.bn.running_var has negative entries")
    decay = float(plif.decay.detach())
    if not 0.0 < decay < 1.0:
        raise UserError(f"{name}.plif.decay_logit gives decay {decay}, outside (0, 1)")
    # a conv bias (not SCNet's, but harmless) goes in front of BN: BN(x + c) = BN'(x)
    if conv.bias is not None:
        norm = BatchNorm(
            gamma=norm.gamma,
            beta=norm.beta,
            mean=norm.mean - _array(conv.bias, f"{name}.conv.bias"),
            var=norm.var,
            eps=norm.eps,
        )
    stride = tuple(int(s) for s in conv.stride)
    padding = tuple(int(p) for p in conv.padding)
    kx, ky = weight.shape[2:]
    out_xy = tuple(
        conv_output_size(n, k, s, p, 1)
        for n, p, k, s in zip(in_shape[1:], padding, (kx, ky), stride, strict=True)
    )
    if min(out_xy) < 1:
        raise UserError(f"{name}.conv: the grid {in_shape[1:]} is too small for this block")
    try:
        return ConvLayer(
            name=name,
            in_shape=in_shape,
            out_shape=(int(weight.shape[0]), *out_xy),
            weight=weight,
            stride=stride,
            padding=padding,
            groups=int(conv.groups),
            bn=norm,
            neuron=PLIFNeuron(decay=decay, threshold=float(plif.threshold)),
        )
    except ValueError as exc:
        raise UserError(f"{name}: {exc}") from None


def payload_range(enc) -> tuple[float, ...]:
    """Design range of each encoding channel's payload: occupancy 1; density an unbounded point
    count (``inf``); combined (count, mean height above z0 up to the z extent, reflectivity 1)."""
    if enc.encoding == "occupancy":
        return (1.0,)
    if enc.encoding == "density":
        return (float("inf"),)
    z0, z1 = enc.grid.z_range
    return (float("inf"), float(z1 - z0), 1.0)


def import_model(model, recipe, source: dict | None = None) -> Graph:
    """The IR of a SpikeCloudNet ``model`` built from ``recipe`` (stage ``imported``)."""
    backbone = getattr(model, "backbone", None)
    blocks = getattr(backbone, "blocks", None)
    if backbone is None or blocks is None:
        raise UserError(f"model {type(model).__name__} has no backbone.blocks: not a SpikeCloudNet")
    enc = recipe.encoding
    gx, gy = enc.grid.shape
    shape: tuple[int, int, int] = (int(enc.num_channels), int(gx), int(gy))
    inp = InputLayer(
        shape=shape,
        num_steps=int(enc.num_scanlines),
        encoding=str(enc.encoding),
        payload_max=payload_range(enc),
    )
    layers = []
    for i, block in enumerate(blocks):
        layer = _block_layer(i, block, shape)
        layers.append(layer)
        shape = layer.out_shape
    taps = tuple(
        int(t) for t in getattr(backbone, "tap_indices", (len(layers) - 2, len(layers) - 1))
    )
    try:
        return Graph(
            input=inp, layers=tuple(layers), taps=taps, stage="imported", source=source or {}
        )
    except ValueError as exc:
        raise UserError(f"backbone: {exc}") from None


def import_checkpoint(path_or_name: str) -> Imported:
    """Load a checkpoint (``'default'``, ``'edge'``: the packaged ones) and import its backbone."""
    path = resolve_checkpoint_path(path_or_name)
    ckpt = load_checkpoint(path_or_name)
    name = str(path_or_name) if str(path_or_name) in PACKAGED else Path(path).name
    sha = sha256_file(path)
    graph = import_model(ckpt.model, ckpt.recipe, source={"name": name, "sha256": sha})
    return Imported(graph=graph, checkpoint=ckpt, name=name, sha256=sha)
