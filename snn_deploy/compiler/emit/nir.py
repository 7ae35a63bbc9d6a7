"""``backbone.nir`` (``--emit nir``): the deployed backbone as a NIR graph.

The graph is the quantised network in integer units, so NIR tools simulate what Loihi runs, up to
Lava's rounding of the decay: per block a ``Conv2d`` (even integer weights, bias = the bias
mantissa, (C, X, Y) layout, dt = one scanline) and a ``CubaLIF`` whose forward-Euler step at
``dt = 1`` is Lava's LIF with ``du = 4095``::

    tau_syn = 1                    -> I[t] = w_in * S[t]   (the current forgets everything)
    tau_mem = 4096 / dv, r = tau_mem, v_leak = 0
                                   -> v[t] = (1 - dv/4096) v[t-1] + I[t]
    v_threshold = vth, v_reset = 0 (fire on v > vth, hard reset)

Potentials are in units of 64 (Lava's ``v >> 6``). ``Input`` feeds integer graded spikes
(manifest ``input_quantisation``); one ``Output`` node per tap.
"""

from __future__ import annotations

import numpy as np

from snn_deploy.compiler.ir import DECAY_UNITY, Graph


def build_nir(graph: Graph):
    import nir

    if graph.stage != "quantised":
        raise ValueError(f"build_nir needs a quantised graph, got {graph.stage!r}")
    nodes = {"input": nir.Input(input_type={"input": np.array(graph.input.shape)})}
    edges = []
    prev = "input"
    for i, layer in enumerate(graph.layers):
        conv, lif = f"conv{i}", f"lif{i}"
        nodes[conv] = nir.Conv2d(
            input_shape=tuple(int(n) for n in layer.in_shape[1:]),
            weight=np.asarray(layer.weight, dtype=np.float32),
            stride=tuple(layer.stride),
            padding=tuple(layer.padding),
            dilation=(1, 1),
            groups=layer.groups,
            bias=np.asarray(layer.bias, dtype=np.float32),
        )
        shape = layer.out_shape
        tau_mem = DECAY_UNITY / layer.neuron.dv
        full = np.ones(shape, dtype=np.float32)
        nodes[lif] = nir.CubaLIF(
            tau_syn=full * 1.0,
            tau_mem=full * tau_mem,
            r=full * tau_mem,
            v_leak=full * 0.0,
            v_threshold=full * float(layer.neuron.vth),
            v_reset=full * 0.0,
            w_in=full * 1.0,
        )
        edges += [(prev, conv), (conv, lif)]
        prev = lif
    for k, t in enumerate(graph.taps):
        name = f"tap{k}"
        nodes[name] = nir.Output(output_type={"output": np.array(graph.layers[t].out_shape)})
        edges.append((f"lif{t}", name))
    return nir.NIRGraph(nodes=nodes, edges=edges, metadata={"dt": 1.0, "units": "v / 64"})


def write_nir(graph: Graph, path) -> None:
    import nir

    nir.write(str(path), build_nir(graph))
