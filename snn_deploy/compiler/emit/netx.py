"""``backbone.net``: the quantised backbone in lava-dl's netx HDF5 layout.

One group per block, ``layer/0`` .. ``layer/N-1``, exactly the fields lava-dl's slayer
``export_hdf5`` writes for a CUBA conv block and ``lava.lib.dl.netx.hdf5.Network`` reads:

    type        (1,) S10 'conv'
    shape       (f, y, x)   netx reverses it to Lava's (x, y, f)
    inChannels, outChannels, groups
    kernelSize, stride, padding, dilation    in (y, x) order
    weight      (out, in, ky, kx) float32 even integers; netx flips the kernel and transposes to
                Lava's (out, kx, ky, in) and Lava's Conv correlates with it (no weight exponent)
    bias        (out,) float32 integer bias mantissas (netx: bias_mant, bias_exp = 6)
    neuron/     type 'CUBA', iDecay = du + 1 (netx subtracts 1), vDecay = dv, vThMant = vth,
                refDelay 1, gradedSpike False (binary output spikes)

No input layer is written: the first conv takes its input shape and graded-spike width from
``Network(input_shape=..., input_message_bits=...)`` (both in the manifest), so netx layer ``i``
is ``Network.layers[i]`` is IR layer ``i``. The model's tensors are (C, X, Y), netx's (x, y, f):
the torch kernel axes (kX, kY) become the stored (ky, kx) by one transpose. The file is written
with ``track_order=False`` and h5py's default of no object timestamps, so it is byte-identical for
the same graph.
"""

from __future__ import annotations

import numpy as np

from snn_deploy.compiler.ir import Graph


def netx_shape(chw: tuple[int, int, int]) -> list[int]:
    """Model (C, X, Y) -> netx/Lava (x, y, f)."""
    c, x, y = chw
    return [int(x), int(y), int(c)]


def stored_weight(weight: np.ndarray) -> np.ndarray:
    """Model (out, in, kX, kY) -> netx file (out, in, ky, kx)."""
    return np.ascontiguousarray(np.asarray(weight).transpose(0, 1, 3, 2))


def write_netx(graph: Graph, path) -> None:
    """Write the quantised ``graph`` to ``path`` (netx HDF5)."""
    import h5py

    if graph.stage != "quantised":
        raise ValueError(f"write_netx needs a quantised graph, got {graph.stage!r}")
    with h5py.File(path, "w", track_order=False, libver="earliest") as f:
        root = f.create_group("layer")
        for i, layer in enumerate(graph.layers):
            g = root.create_group(str(i))
            g.create_dataset("type", (1,), "S10", [b"conv"])
            g.create_dataset("shape", data=np.array(netx_shape(layer.out_shape)[::-1], np.int64))
            g.create_dataset("inChannels", data=np.int64(layer.in_shape[0]))
            g.create_dataset("outChannels", data=np.int64(layer.out_shape[0]))
            g.create_dataset("kernelSize", data=np.array(layer.kernel[::-1], np.int64))
            g.create_dataset("stride", data=np.array(layer.stride[::-1], np.int64))
            g.create_dataset("padding", data=np.array(layer.padding[::-1], np.int64))
            g.create_dataset("dilation", data=np.array([1, 1], np.int64))
            g.create_dataset("groups", data=np.int64(layer.groups))
            g.create_dataset("weight", data=stored_weight(layer.weight).astype(np.float32))
            g.create_dataset("bias", data=np.asarray(layer.bias, dtype=np.float32))
            n = layer.neuron
            g.create_dataset("neuron/type", data=np.bytes_("CUBA"))
            g.create_dataset("neuron/iDecay", data=np.int64(n.du + 1))
            g.create_dataset("neuron/vDecay", data=np.int64(n.dv))
            g.create_dataset("neuron/vThMant", data=np.int64(n.vth))
            g.create_dataset("neuron/refDelay", data=np.int64(1))
            g.create_dataset("neuron/gradedSpike", data=False)
