"""Pass 1: fold BatchNorm into the conv weights and a per-channel neuron bias.

Loihi convolutions have no bias, but the neuron has one, so for each output channel ``o``::

    k[o] = gamma[o] / sqrt(var[o] + eps)
    BN(conv(W, s))[o] = k[o] conv(W, s)[o] + (beta[o] - mean[o] k[o])
                      = conv(W', s)[o] + b[o],   W'[o] = k[o] W[o],   b[o] = beta[o] - mean[o] k[o]

The bias then reaches the neuron every step, as Lava's ``bias_mant`` does.
"""

from __future__ import annotations

from snn_deploy.compiler.ir import Graph


def fuse_bn(graph: Graph) -> Graph:
    """``imported`` -> ``fused``: every layer's BatchNorm becomes part of its weights and bias."""
    if graph.stage != "imported":
        raise ValueError(f"fuse_bn needs an imported graph, got stage {graph.stage!r}")
    layers = []
    for layer in graph.layers:
        k = layer.bn.scale
        weight = layer.weight * k[:, None, None, None]
        bias = layer.bn.beta - layer.bn.mean * k
        layers.append(layer.replace(weight=weight, bias=bias, bn=None))
    return graph.replace(layers=tuple(layers), stage="fused")
