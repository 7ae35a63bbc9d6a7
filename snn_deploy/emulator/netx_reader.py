"""Read a lava-dl netx HDF5 file into typed layer records, the way ``netx.hdf5.Network`` does.

Only h5py and numpy: building an emulator never imports Lava. The records keep Lava's own axis
order ((x, y, f) for conv and input layers, (n,) for dense ones) and the values that Lava's process
models end up holding, so :mod:`snn_deploy.emulator.network` has nothing left to interpret.

What netx does and this reader reproduces (lava-dl 0.6, ``lava/lib/dl/netx/hdf5.py``):

- layers are the groups ``layer/0``, ``layer/1``, ... in numeric order; ``input`` layers with a
  ``neuron`` become an LIF layer driven only by its bias; an ``input`` layer without one only sets
  the input shape; ``flatten`` marks the next dense layer's input as flattened in (f, y, x) order.
- CUBA/LOIHI neurons: ``vth = vThMant``, ``du = iDecay - 1``, ``dv = vDecay``, ``bias_exp = 6``;
  ``refDelay``, ``biasExp``, ``wgtExp``, ``gradedSpike`` are not read by netx, so not here either.
  A dense layer without a neuron group gets netx's default (``iDecay 0``, ``vDecay 4096``,
  ``vThMant 1 << 17``).
- ``messageBits`` of a layer's neuron is the next layer's input message bits.
- conv: ``weight`` (out, in, ky, kx[, 1]) as stored, cast to int like netx; ``stride``,
  ``padding``, ``dilation`` stored in (y, x) order; ``groups``. Dense weights are kept as stored;
  their netx/Lava re-quantisation is :func:`snn_deploy.emulator.synapse.netx_dense_weights`.
- ``bias``: per neuron (Lava shape) or per channel; Lava keeps it in an int16 Var.
- reset: with ``reset_interval``, layer ``i`` of the list (input layer included) resets ``u`` and
  ``v`` at steps ``t`` (1-based) with ``t % reset_interval == (reset_offset + 1 + i) %
  reset_interval``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from snn_deploy.errors import UserError

CUBA_TYPES = ("LOIHI", "CUBA")
DEFAULT_DENSE_NEURON = {"type": "CUBA", "iDecay": 0, "vDecay": 4096, "vThMant": 1 << 17}


@dataclass(frozen=True)
class NeuronSpec:
    """Lava LIF variables of one layer (Lava axis order).

    ``du`` / ``dv``: int or per-channel arrays (broadcast along the last axis); the current keeps
    ``(4096 - (du + 1)) / 4096`` of itself per step, the voltage ``(4096 - dv) / 4096``.
    ``bias_mant``: int16 values in the layer's Lava shape; ``bias_exp`` 6 (netx's constant).
    ``vth``: threshold mantissa (spike when ``v > vth << 6``). ``message_bits``: the neuron's
    ``messageBits`` (0 = binary spikes), read by the next layer. ``reset_offset``: phase of the
    LIFReset, or None without reset.
    """

    du: np.ndarray
    dv: np.ndarray
    vth: int
    bias_mant: np.ndarray
    bias_exp: int
    message_bits: int
    reset_interval: int | None
    reset_offset: int | None

    def __post_init__(self) -> None:
        if np.any(self.du < -1) or np.any(self.du > 4095):
            raise ValueError(f"du = iDecay - 1 must be in [-1, 4095] (12-bit decay), got {self.du}")
        if np.any(self.dv < 0) or np.any(self.dv > 4096):
            raise ValueError(f"dv = vDecay must be in [0, 4096] (12-bit decay), got {self.dv}")
        if self.bias_mant.dtype != np.int16:
            raise ValueError("bias_mant must be int16, as Lava stores it")
        if (self.reset_interval is None) != (self.reset_offset is None):
            raise ValueError("reset_interval and reset_offset go together")


@dataclass(frozen=True)
class LayerSpec:
    """One netx block: ``kind`` 'input' | 'conv' | 'dense'.

    ``shape``: the block's Lava shape; ``input_shape``: what its synapse receives (Lava order;
    None for an input layer); ``input_message_bits``: 0 for binary input spikes, else graded.
    Conv: ``weight`` (out, in/groups, ky, kx) int64 as stored, ``stride``/``padding``/``dilation``
    in (x, y) order (Lava's), ``groups``. Dense: ``weight`` (out, in) int64 as stored,
    ``flatten_input`` True when the input is a 3-D layer flattened in netx's (f, y, x) order.
    """

    index: int
    kind: str
    shape: tuple[int, ...]
    input_shape: tuple[int, ...] | None
    input_message_bits: int
    neuron: NeuronSpec
    weight: np.ndarray | None = None
    stride: tuple[int, int] = (1, 1)
    padding: tuple[int, int] = (0, 0)
    dilation: tuple[int, int] = (1, 1)
    groups: int = 1
    flatten_input: bool = False

    def __post_init__(self) -> None:
        if self.kind not in ("input", "conv", "dense"):
            raise ValueError(f"unknown layer kind {self.kind!r}")
        if self.kind != "input" and self.weight is None:
            raise ValueError(f"{self.kind} layer {self.index} needs a weight")

    @property
    def num_neurons(self) -> int:
        return int(np.prod(self.shape))


def _str(ds) -> str:
    value = ds[0] if len(ds.shape) > 0 else ds[()]
    return value.decode("ascii") if isinstance(value, bytes) else str(value)


def _int_param(group, key: str, where: str):
    value = np.asarray(group[key][()])
    if not np.issubdtype(value.dtype, np.integer):
        if np.all(np.mod(value, 1) == 0):
            value = value.astype(np.int64)
        else:
            raise UserError(f"{where}: neuron/{key} must be an integer, found {value!r}")
    return value.astype(np.int64)


def _pair(value) -> tuple[int, int]:
    # netx's expand(): a scalar is used for both axes; an (y, x) pair is reversed to (x, y)
    value = np.asarray(value)
    if value.ndim == 0:
        return int(value), int(value)
    return int(value[::-1][0]), int(value[::-1][1])


def _neuron(
    group,
    shape: tuple[int, ...],
    bias,
    where: str,
    reset_interval: int | None,
    reset_offset: int | None,
) -> NeuronSpec:
    config = group if group is not None else DEFAULT_DENSE_NEURON
    ntype = _str(config["type"]) if group is not None else config["type"]
    if ntype not in CUBA_TYPES:
        raise UserError(f"{where}: neuron type {ntype!r} is not supported (only CUBA/LOIHI)")
    if group is None:
        i_decay, v_decay, vth = (
            np.asarray(config[k], np.int64) for k in ("iDecay", "vDecay", "vThMant")
        )
        message_bits = 0
    else:
        i_decay = _int_param(group, "iDecay", where)
        v_decay = _int_param(group, "vDecay", where)
        vth = _int_param(group, "vThMant", where)
        message_bits = int(np.asarray(group["messageBits"][()])) if "messageBits" in group else 0
    if vth.size != 1:
        raise UserError(f"{where}: neuron/vThMant must be one value, found shape {vth.shape}")
    for name, value in (("iDecay", i_decay), ("vDecay", v_decay)):
        if value.size not in (1, shape[-1]):
            raise UserError(
                f"{where}: neuron/{name} has {value.size} values for {shape[-1]} channels"
            )
    bias_mant = _bias(bias, shape, where)
    try:
        return NeuronSpec(
            du=(i_decay - 1).reshape(-1) if i_decay.size > 1 else (i_decay - 1).reshape(()),
            dv=v_decay.reshape(-1) if v_decay.size > 1 else v_decay.reshape(()),
            vth=int(vth.reshape(-1)[0]),
            bias_mant=bias_mant,
            bias_exp=6,
            message_bits=message_bits,
            reset_interval=reset_interval,
            reset_offset=None if reset_interval is None else reset_offset % reset_interval,
        )
    except ValueError as exc:
        raise UserError(f"{where}: {exc}") from exc


def _bias(bias, shape: tuple[int, ...], where: str) -> np.ndarray:
    """netx's AbstractBlock._neuron bias broadcast, then Lava's int32 then int16 Var storage."""
    if bias is None:
        return np.zeros(shape, np.int16)
    bias = np.asarray(bias).astype(int)
    if len(shape) == 1:
        full = np.broadcast_to(bias, shape) if bias.size in (1, shape[0]) else None
        if full is None:
            raise UserError(f"{where}: bias of shape {bias.shape} does not fit {shape}")
    elif list(bias.shape) == list(shape):
        full = bias
    elif bias.ndim >= 1 and shape[-1] == bias.shape[0]:
        full = np.zeros(shape, int)
        full[:, :] = bias
    else:
        raise UserError(f"{where}: bias of shape {bias.shape} cannot be broadcast to {shape}")
    return np.asarray(full).astype(np.int32).astype(np.int16)


def read_netx(
    path: str | Path,
    input_shape: tuple[int, ...] | None = None,
    reset_interval: int | None = None,
    reset_offset: int = 0,
    input_message_bits: int = 0,
) -> list[LayerSpec]:
    """The layers that ``netx.hdf5.Network(path, input_shape=..., reset_interval=...,
    reset_offset=..., input_message_bits=...)`` builds, as :class:`LayerSpec` records in the same
    order (the index of ``Network.layers``). Unsupported blocks are a UserError naming them."""
    import h5py

    path = Path(path)
    if reset_interval is not None and reset_interval < 1:
        raise UserError(f"reset_interval must be >= 1, got {reset_interval}")
    try:
        handle = h5py.File(path, "r")
    except OSError as exc:
        raise UserError(f"{path}: not a readable netx HDF5 file ({exc})") from exc
    with handle:
        if "layer" not in handle:
            raise UserError(f"{path}: no 'layer' group; not a netx file")
        groups = handle["layer"]
        layers: list[LayerSpec] = []
        message_bits = input_message_bits
        shape_in = tuple(int(n) for n in input_shape) if input_shape is not None else None
        flatten_next = False
        offset = reset_offset + 1  # hardware time starts at 1
        for i in range(len(groups)):
            if str(i) not in groups:
                raise UserError(f"{path}: layer groups are not numbered 0..{len(groups) - 1}")
            g = groups[str(i)]
            where = f"{path}: layer {i}"
            kind = _str(g["type"])
            reset = (reset_interval, offset) if reset_interval is not None else (None, None)
            if kind == "input":
                if "neuron" not in g:
                    if "shape" in g:
                        shape_in = tuple(int(n) for n in g["shape"][()][::-1])
                    continue
                shape = tuple(int(n) for n in g["shape"][()][::-1])
                neuron = _neuron(g["neuron"], shape, None, where, *reset)
                layers.append(LayerSpec(len(layers), "input", shape, None, 0, neuron))
            elif kind == "conv":
                if layers:
                    shape_in = layers[-1].shape
                elif shape_in is None:
                    raise UserError(
                        f"{where}: a conv first layer needs input_shape (x, y, f), as netx does"
                    )
                if len(shape_in) != 3:
                    raise UserError(f"{where}: conv input must be 3-D (x, y, f), got {shape_in}")
                shape = tuple(int(n) for n in g["shape"][()][::-1])
                weight = np.asarray(g["weight"][()]).astype(int)
                weight = weight.reshape(weight.shape[:4])
                groups_n = int(np.asarray(g["groups"][()]))
                spec = LayerSpec(
                    len(layers),
                    "conv",
                    shape,
                    tuple(shape_in),
                    message_bits,
                    _neuron(g["neuron"], shape, _opt(g, "bias"), where, *reset),
                    weight=weight,
                    stride=_pair(g["stride"][()]),
                    padding=_pair(g["padding"][()]),
                    dilation=_pair(g["dilation"][()]),
                    groups=groups_n,
                )
                _check_conv(spec, where)
                layers.append(spec)
            elif kind == "flatten":
                flatten_next = True
                continue
            elif kind == "dense":
                n_out = int(np.prod(g["shape"][()]))
                weight = np.asarray(g["weight"][()]).astype(int)
                if weight.ndim == 1:
                    weight = weight.reshape(n_out, -1)
                if "delay" in g:
                    raise UserError(f"{where}: dense synaptic delays are not supported")
                prev = layers[-1].shape if layers else (weight.shape[1],)
                if int(np.prod(prev)) != weight.shape[1] or (len(prev) > 1 and not flatten_next):
                    raise UserError(
                        f"{where}: dense weight takes {weight.shape[1]} inputs but the previous "
                        f"layer has shape {prev}{'' if flatten_next else ' (no flatten block)'}"
                    )
                neuron_group = g["neuron"] if "neuron" in g else None
                spec = LayerSpec(
                    len(layers),
                    "dense",
                    (n_out,),
                    tuple(prev),
                    message_bits,
                    _neuron(neuron_group, (n_out,), _opt(g, "bias"), where, *reset),
                    weight=weight,
                    flatten_input=len(prev) > 1,
                )
                flatten_next = False
                layers.append(spec)
            else:
                raise UserError(f"{where}: block type {kind!r} is not supported by the emulator")
            message_bits = layers[-1].neuron.message_bits
            offset += 1
    if not layers:
        raise UserError(f"{path}: no layers")
    return layers


def _opt(group, key: str):
    return group[key][()] if key in group else None


def _check_conv(spec: LayerSpec, where: str) -> None:
    x_in, y_in, c_in = spec.input_shape
    out, per_group, ky, kx = spec.weight.shape
    if c_in % spec.groups or out % spec.groups or per_group * spec.groups != c_in:
        raise UserError(
            f"{where}: weight {spec.weight.shape} with groups {spec.groups} does not fit "
            f"{c_in} input channels"
        )
    sizes = []
    for n, k, s, p, d in zip((x_in, y_in), (kx, ky), spec.stride, spec.padding, spec.dilation):
        sizes.append((n + 2 * p - d * (k - 1) - 1) // s + 1)
    if tuple(sizes) + (out,) != spec.shape:
        raise UserError(
            f"{where}: conv output would be {tuple(sizes) + (out,)} but the layer shape is "
            f"{spec.shape}"
        )
