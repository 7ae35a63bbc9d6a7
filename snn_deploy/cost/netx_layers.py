"""The geometry of a netx network (lava-dl HDF5), read with h5py alone.

``read_netx_layers`` walks ``layer/0, layer/1, ...`` the way ``lava.lib.dl.netx.hdf5.Network``
builds its ``layers`` list (an ``input`` entry without a neuron only sets the input shape, a
``flatten`` entry only reshapes), so index ``i`` here is ``Network(...).layers[i]``. Shapes are in
netx's (x, y, c) order: the file stores them reversed (c, y, x), like its conv weights
``(out, in/groups, ky, kx)`` and its strides, paddings and dilations ``(y, x)``.

It never imports Lava (``import lava.lib.dl.netx`` costs seconds and pulls in torch), so the cost
model can size any netx file that lava-dl exports.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from snn_deploy.errors import UserError

LAYER_KINDS = ("input", "conv", "dense")


def conv_output_size(n: int, kernel: int, stride: int, padding: int, dilation: int) -> int:
    """Lava's conv output length: ``(n + 2p - d(k - 1) - 1) // s + 1``."""
    return (n + 2 * padding - dilation * (kernel - 1) - 1) // stride + 1


@dataclass(frozen=True)
class LayerGeometry:
    """One netx block (synapses + neurons) as the cost model sees it.

    ``in_shape`` / ``out_shape``: (x, y, c) for input and conv layers, (n,) for dense.
    ``kernel``, ``stride``, ``padding``, ``dilation``: (x, y) pairs, meaningful for conv only.
    ``in_message_bits``: payload bits of the spikes arriving (0 = binary spikes, so every synaptic
    op is an accumulate; > 0 = graded spikes, so it is a multiply-accumulate).

    Output neuron ``(i, j, c')`` of a conv layer receives input ``(x, y, c)`` when
    ``x = i*sx - px + kx*dx`` and ``y = j*sy - py + ky*dy`` for some kernel tap and ``c`` lies in
    the group of ``c'``; its fan-in is ``kx*ky*C/groups`` and its dense MACs per step are
    ``X'*Y'*C' * kx*ky*C/groups``.
    """

    index: int
    name: str
    kind: str
    in_shape: tuple[int, ...]
    out_shape: tuple[int, ...]
    kernel: tuple[int, int] = (1, 1)
    stride: tuple[int, int] = (1, 1)
    padding: tuple[int, int] = (0, 0)
    dilation: tuple[int, int] = (1, 1)
    groups: int = 1
    in_message_bits: int = 0
    out_message_bits: int = 0

    def __post_init__(self) -> None:
        if self.kind not in LAYER_KINDS:
            raise ValueError(f"layer {self.name}: unknown kind {self.kind!r}")
        if min(self.in_shape) < 1 or min(self.out_shape) < 1:
            raise ValueError(f"layer {self.name}: empty shape {self.in_shape} -> {self.out_shape}")
        if self.kind == "conv":
            if len(self.in_shape) != 3 or len(self.out_shape) != 3:
                raise ValueError(f"layer {self.name}: conv shapes must be (x, y, c)")
            if self.in_shape[2] % self.groups or self.out_shape[2] % self.groups:
                raise ValueError(f"layer {self.name}: channels not divisible by groups")
            for axis in (0, 1):
                want = conv_output_size(
                    self.in_shape[axis],
                    self.kernel[axis],
                    self.stride[axis],
                    self.padding[axis],
                    self.dilation[axis],
                )
                if want != self.out_shape[axis]:
                    raise ValueError(
                        f"layer {self.name}: output size {self.out_shape[axis]} on axis {axis} "
                        f"does not follow from input {self.in_shape[axis]} (expected {want})"
                    )
        if self.kind == "input" and self.in_shape != self.out_shape:
            raise ValueError(f"layer {self.name}: an input layer keeps its shape")

    @property
    def neurons(self) -> int:
        return math.prod(self.out_shape)

    @property
    def inputs(self) -> int:
        return math.prod(self.in_shape)

    @property
    def fan_in(self) -> int:
        """Synapses per output neuron (inside the borders)."""
        if self.kind == "conv":
            return self.kernel[0] * self.kernel[1] * self.in_shape[2] // self.groups
        if self.kind == "dense":
            return self.inputs
        return 1

    @property
    def dense_macs(self) -> int:
        """Multiply-accumulates of one dense update of this layer (what a GPU computes)."""
        return self.neurons * self.fan_in

    @property
    def graded_input(self) -> bool:
        return self.in_message_bits > 0

    def axis_fanout(self, axis: int) -> np.ndarray:
        """Per input coordinate on ``axis``: how many (output position, kernel tap) pairs it feeds.

        The conv fan-out of input ``(x, y, c)`` is ``fx[x] * fy[y] * C'/groups`` (separable);
        this is where borders and strides thin it out.
        """
        n_in, n_out = self.in_shape[axis], self.out_shape[axis]
        k, s, p, d = self.kernel[axis], self.stride[axis], self.padding[axis], self.dilation[axis]
        out = np.zeros(n_in, dtype=np.int64)
        i = np.arange(n_out)
        for tap in range(k):
            pos = i * s - p + tap * d
            pos = pos[(pos >= 0) & (pos < n_in)]
            np.add.at(out, pos, 1)
        return out

    def fanout_map(self) -> np.ndarray:
        """Synapses leaving each input neuron: (x, y) for conv (the same for every input
        channel), (n,) for dense and input layers."""
        if self.kind == "conv":
            fx, fy = self.axis_fanout(0), self.axis_fanout(1)
            return np.outer(fx, fy) * (self.out_shape[2] // self.groups)
        if self.kind == "dense":
            return np.full(self.in_shape, self.neurons, dtype=np.int64)
        return np.ones(self.in_shape, dtype=np.int64)

    def received(self, in_count_xy: np.ndarray) -> np.ndarray:
        """Input events arriving at each output position, summed over a conv window.

        ``in_count_xy`` (x, y): input events per position summed over the channels feeding one
        group (for groups = 1, over all channels). Returns (x', y'): each output neuron at that
        position (any channel of the group) performs that many synaptic ops.
        """
        if self.kind != "conv":
            raise ValueError("received() is for conv layers")
        xo, yo = self.out_shape[0], self.out_shape[1]
        out = np.zeros((xo, yo), dtype=np.result_type(in_count_xy.dtype, np.int64))
        xi, yi = self.in_shape[0], self.in_shape[1]
        for kx in range(self.kernel[0]):
            ix = np.arange(xo) * self.stride[0] - self.padding[0] + kx * self.dilation[0]
            okx = (ix >= 0) & (ix < xi)
            for ky in range(self.kernel[1]):
                iy = np.arange(yo) * self.stride[1] - self.padding[1] + ky * self.dilation[1]
                oky = (iy >= 0) & (iy < yi)
                out[np.ix_(okx, oky)] += in_count_xy[np.ix_(ix[okx], iy[oky])]
        return out

    def footprint(self, out_positions: np.ndarray) -> np.ndarray:
        """Input positions (x, y) that feed any of the output positions marked in
        ``out_positions`` (x', y') bool: the spikes a core holding them must receive."""
        if self.kind != "conv":
            return np.ones(self.in_shape[:2] if len(self.in_shape) == 3 else self.in_shape, bool)
        xi, yi = self.in_shape[0], self.in_shape[1]
        xo, yo = self.out_shape[0], self.out_shape[1]
        out = np.zeros((xi, yi), dtype=bool)
        for kx in range(self.kernel[0]):
            ix = np.arange(xo) * self.stride[0] - self.padding[0] + kx * self.dilation[0]
            okx = (ix >= 0) & (ix < xi)
            for ky in range(self.kernel[1]):
                iy = np.arange(yo) * self.stride[1] - self.padding[1] + ky * self.dilation[1]
                oky = (iy >= 0) & (iy < yi)
                out[np.ix_(ix[okx], iy[oky])] |= out_positions[np.ix_(okx, oky)]
        return out


def _pair(value, name: str, where: str) -> tuple[int, int]:
    arr = np.asarray(value).reshape(-1)
    if arr.size == 1:
        return int(arr[0]), int(arr[0])
    if arr.size != 2:
        raise UserError(f"{where}: '{name}' must be a scalar or a pair, got {arr.tolist()}")
    return int(arr[1]), int(arr[0])  # stored (y, x)


def _text(ds) -> str:
    value = ds[()]
    if isinstance(value, np.ndarray):
        value = value.reshape(-1)[0]
    return value.decode("ascii") if isinstance(value, bytes) else str(value)


def _message_bits(group, where: str) -> int:
    if "neuron" not in group:
        return 0
    neuron = group["neuron"]
    if "messageBits" in neuron:
        return int(np.asarray(neuron["messageBits"][()]).reshape(-1)[0])
    kind = _text(neuron["type"]) if "type" in neuron else "CUBA"
    if kind == "SDNN":
        return 16  # netx's default for sigma-delta neurons
    return 0


def read_netx_layers(
    path: str | os.PathLike,
    input_shape: tuple[int, ...] | None = None,
    input_message_bits: int = 0,
) -> list[LayerGeometry]:
    """The layers of ``Network(net_config=path, input_shape=..., input_message_bits=...)``."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise UserError(f"netx file not found: {path}")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise UserError(f"{path}: not an HDF5 netx file ({exc})") from None
    with f:
        if "layer" not in f:
            raise UserError(f"{path}: no 'layer' group, not a netx network")
        cfg = f["layer"]
        keys = sorted((k for k in cfg.keys() if k.isdigit()), key=int)
        shape = tuple(int(v) for v in input_shape) if input_shape is not None else None
        bits = int(input_message_bits)
        layers: list[LayerGeometry] = []
        for key in keys:
            g = cfg[key]
            where = f"{path}: layer {key}"
            if "type" not in g:
                raise UserError(f"{where}: no 'type'")
            kind = _text(g["type"])
            name = f"layer{key}"
            if kind == "input":
                own = tuple(int(v) for v in np.asarray(g["shape"][()]).reshape(-1)[::-1])
                if "neuron" in g:
                    out_bits = _message_bits(g, where)
                    layers.append(
                        LayerGeometry(
                            len(layers),
                            name,
                            "input",
                            own,
                            own,
                            in_message_bits=bits,
                            out_message_bits=out_bits,
                        )  # fmt: skip
                    )
                    bits = out_bits
                shape = own
            elif kind == "conv":
                if shape is None:
                    raise UserError(
                        f"{where}: conv layer without an input shape; give input_shape (x, y, c)"
                    )
                w = g["weight"]
                if len(w.shape) < 4:
                    raise UserError(f"{where}: conv weight must be (out, in, ky, kx)")
                out = tuple(int(v) for v in np.asarray(g["shape"][()]).reshape(-1)[::-1])
                groups = int(np.asarray(g["groups"][()]).reshape(-1)[0]) if "groups" in g else 1
                out_bits = _message_bits(g, where)
                try:
                    layer = LayerGeometry(
                        index=len(layers),
                        name=name,
                        kind="conv",
                        in_shape=shape,
                        out_shape=out,
                        kernel=(int(w.shape[3]), int(w.shape[2])),
                        stride=_pair(g["stride"][()], "stride", where) if "stride" in g else (1, 1),
                        padding=_pair(g["padding"][()], "padding", where)
                        if "padding" in g
                        else (0, 0),
                        dilation=_pair(g["dilation"][()], "dilation", where)
                        if "dilation" in g
                        else (1, 1),
                        groups=groups,
                        in_message_bits=bits,
                        out_message_bits=out_bits,
                    )
                except ValueError as exc:
                    raise UserError(f"{where}: {exc}") from None
                layers.append(layer)
                shape, bits = out, out_bits
            elif kind in ("dense", "dense_rec"):
                n_out = int(np.prod(np.asarray(g["shape"][()])))
                n_in = int(np.prod(shape)) if shape is not None else int(g["weight"].shape[-1])
                out_bits = _message_bits(g, where)
                layers.append(
                    LayerGeometry(
                        len(layers),
                        name,
                        "dense",
                        (n_in,),
                        (n_out,),
                        in_message_bits=bits,
                        out_message_bits=out_bits,
                    )  # fmt: skip
                )
                shape, bits = (n_out,), out_bits
            elif kind == "flatten":
                continue  # a reshape: the dense layer after it counts every input anyway
            else:
                raise UserError(f"{where}: layer type '{kind}' is not supported by netx")
        if not layers:
            raise UserError(f"{path}: the network has no layers")
        return layers
