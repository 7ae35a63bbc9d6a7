"""The one reader of lava-dl netx HDF5 files: what ``netx.hdf5.Network`` builds, as typed records.

``read_netx(path, ...)`` walks ``layer/0, layer/1, ...`` exactly as
``lava.lib.dl.netx.hdf5.Network._create`` does (lava-dl 0.6) and returns a :class:`NetxNetwork`
whose ``layers[i]`` is ``Network(...).layers[i]``: an ``input`` entry without a neuron only sets
the input shape, ``flatten`` marks the next dense layer's input as flattened in (f, y, x) order,
``messageBits`` of a layer's neuron is the next layer's input width. Layer ``i`` is named
``layeri`` everywhere (:func:`layer_name`); an error about a block of the file names its HDF5
group (:func:`group_path`, ``layer/7``). It is netx-strict: a file
netx would not build (a missing ``stride``/``padding``/``dilation``/``groups``, a type netx does
not implement, a conv first layer without an input shape, shapes that do not chain) is a
``UserError`` naming the file, layer and field. Geometry is always read; the integer parameters
(weights, biases, CUBA neuron variables as Lava's process models hold them) only with
``params=True``. Only h5py and numpy: reading a file never imports Lava.

CUBA/LOIHI neurons as netx maps them: ``vth = vThMant``, ``du = iDecay - 1``, ``dv = vDecay``,
``bias_exp = 6``; a dense layer without a neuron gets netx's non-leaky default; the bias is
broadcast per neuron and stored in Lava's int16 Var. With ``reset_interval``, layer ``i`` (input
layer included) resets at steps ``t`` (1-based) where ``t % R == (reset_offset + 1 + i) % R``.

SDNN neurons as netx maps them (:class:`SigmaDeltaParams`): an input layer is Lava's ``Delta``, a
neuron with ``sigma_output`` a ``Sigma`` (no threshold, no bias), any other a ``SigmaDelta``
(ReLU); ``vth = vThMant``, ``spike_exp = state_exp = 6``, the bias truncated to integers and
broadcast as for CUBA but kept int32. netx ignores ``reset_interval`` for them. A dense layer's
``delay`` becomes ``(out, in)`` per-synapse delays as netx expands it (clipped to 0..62).
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from snn_deploy.errors import UserError
from snn_deploy.netx import format as fmt
from snn_deploy.netx.geometry import LayerGeometry
from snn_deploy.wording import plural


def layer_name(index: int) -> str:
    """The one name of a layer everywhere (partition, energy, emulate's npz keys, verify, errors):
    ``layerN`` is ``netx.hdf5.Network(...).layers[N]``, the N-th block netx builds. The HDF5
    group number is not used: it also counts blocks that build no layer (``flatten``, an input
    block that only sets a shape), so it has gaps, and it would not be the index a Lava user
    writes. For a compiled ``backbone.net`` the two coincide."""
    return f"layer{index}"


def group_path(block: int) -> str:
    """An HDF5 block of the file, as errors about the file's contents name it (``layer/7``):
    the group a user opens with h5py, not the layer name (:func:`layer_name`)."""
    return f"{fmt.LAYER_GROUP}/{block}"


@dataclass(frozen=True)
class NeuronParams:
    """Lava LIF variables of one CUBA layer (Lava axis order).

    ``du`` / ``dv``: int or per-channel arrays (broadcast along the last axis); the current keeps
    ``(4096 - (du + 1)) / 4096`` of itself per step, the voltage ``(4096 - dv) / 4096``.
    ``bias_mant``: int16 values in the layer's Lava shape; ``bias_exp`` 6 (netx's constant).
    ``vth``: threshold mantissa (spike when ``v > vth << 6``). ``message_bits``: the neuron's
    ``messageBits`` (0 = binary spikes). ``reset_offset``: phase of the LIFReset, or None.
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
        lo, hi = fmt.decay_range()
        if np.any(self.du < lo - 1) or np.any(self.du > hi - 1):
            bounds = f"[{lo - 1}, {hi - 1}] ({fmt.DECAY_SHIFT}-bit decay)"
            raise ValueError(f"du = iDecay - 1 must be in {bounds}, got {self.du}")
        if np.any(self.dv < lo) or np.any(self.dv > hi):
            raise ValueError(
                f"dv = vDecay must be in [{lo}, {hi}] ({fmt.DECAY_SHIFT}-bit decay), got {self.dv}"
            )
        if self.bias_mant.dtype != np.int16:
            raise ValueError("bias_mant must be int16, as Lava stores it")
        if (self.reset_interval is None) != (self.reset_offset is None):
            raise ValueError("reset_interval and reset_offset go together")


SDNN_PROCESSES = ("delta", "sigma", "sigma_delta")
SDNN_EXP = 6  # netx's spike_exp default and its fixed state_exp


@dataclass(frozen=True)
class SigmaDeltaParams:
    """Lava sigma-delta variables of one SDNN layer, as netx builds them (Lava axis order).

    ``process``: "delta" (Lava ``Delta``, an input layer), "sigma" (``Sigma``, a neuron with
    ``sigma_output``) or "sigma_delta" (``SigmaDelta`` with ReLU). ``vth``: ``vThMant`` (Lava
    compares ``|delta| >= vth << (spike_exp + state_exp)``); ``bias``: int32 in the layer's shape
    (Lava scales it by ``1 << (spike_exp + state_exp)``); ``message_bits``: the neuron's
    ``messageBits`` (netx's default 16)."""

    process: str
    vth: int
    bias: np.ndarray
    message_bits: int
    spike_exp: int = SDNN_EXP
    state_exp: int = SDNN_EXP

    def __post_init__(self) -> None:
        if self.process not in SDNN_PROCESSES:
            raise ValueError(f"unknown sigma-delta process {self.process!r}")
        if self.bias.dtype != np.int32:
            raise ValueError("bias must be int32, as Lava stores it")


@dataclass(frozen=True)
class NetxLayer:
    """One block of ``Network.layers``: ``kind`` 'input' | 'conv' | 'dense'.

    ``shape``: the block's Lava shape; ``input_shape``: what its synapse receives (Lava order;
    None for an input layer); ``input_message_bits`` / ``message_bits``: payload bits of the
    spikes arriving / leaving (0 = binary). Conv: ``kernel``, ``stride``, ``padding``,
    ``dilation`` in (x, y) order (Lava's), ``groups``; ``weight`` (out, in/groups, ky, kx) int64 as
    stored. Dense: ``weight`` (out, in) int64 as stored, ``flatten_input`` when the input is a 3-D
    layer flattened in (f, y, x) order, ``recurrent`` for ``dense_rec`` (``weight_rec``),
    ``has_delay`` for synaptic delays. ``weight``, ``weight_rec``, ``delay`` ((out, in) int64 as
    netx expands it), ``neuron`` (CUBA) and ``sdnn`` (SDNN) are None unless the file was read
    with ``params=True``. ``weight_span``: (min, max) of the stored weights (``weight`` and
    ``weight_rec``), always read: a target's weight bits are checked against it.
    """

    index: int
    group: str
    kind: str
    shape: tuple[int, ...]
    input_shape: tuple[int, ...] | None
    input_message_bits: int
    message_bits: int
    neuron_type: str
    kernel: tuple[int, int] = (1, 1)
    stride: tuple[int, int] = (1, 1)
    padding: tuple[int, int] = (0, 0)
    dilation: tuple[int, int] = (1, 1)
    groups: int = 1
    flatten_input: bool = False
    recurrent: bool = False
    has_delay: bool = False
    weight: np.ndarray | None = None
    weight_rec: np.ndarray | None = None
    neuron: NeuronParams | None = None
    delay: np.ndarray | None = None
    sdnn: SigmaDeltaParams | None = None
    weight_span: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("input", "conv", "dense"):
            raise ValueError(f"unknown layer kind {self.kind!r}")

    @property
    def name(self) -> str:
        """The layer's one name (:func:`layer_name`)."""
        return layer_name(self.index)

    @property
    def num_neurons(self) -> int:
        return math.prod(self.shape)  # Python ints: no numpy call (the emulator asks per run)

    @property
    def geometry(self) -> LayerGeometry:
        in_shape = self.shape if self.kind == "input" else self.input_shape
        if self.kind == "dense":
            in_shape = (int(np.prod(in_shape)),)
        return LayerGeometry(
            index=self.index,
            name=layer_name(self.index),
            kind=self.kind,
            in_shape=tuple(in_shape),
            out_shape=tuple(self.shape),
            kernel=self.kernel,
            stride=self.stride,
            padding=self.padding,
            dilation=self.dilation,
            groups=self.groups,
            in_message_bits=self.input_message_bits,
            out_message_bits=self.message_bits,
            recurrent=self.recurrent,
        )


@dataclass(frozen=True)
class NetxNetwork:
    """A netx file as ``netx.hdf5.Network`` builds it, with the keywords it was read with."""

    path: Path
    layers: tuple[NetxLayer, ...]
    input_shape: tuple[int, ...] | None
    input_message_bits: int
    reset_interval: int | None
    reset_offset: int
    has_params: bool
    num_layers: int | None = None

    @property
    def geometry(self) -> list[LayerGeometry]:
        return [layer.geometry for layer in self.layers]

    def __len__(self) -> int:
        return len(self.layers)


def _need(group, key: str, where: str):
    if key not in group:
        raise UserError(f"{where}: no '{key}' (netx needs it)")
    return group[key]


# ---- every number of a layer, checked where it enters (vectorised: one pass per test) ------------
# Lava holds weights, biases and thresholds in int32 Vars; its fixed_pt LIF decays are fractions
# of 4096 and its graded spikes have at most 24 bits (s_out precision=24); lava/proc/lif/models.py.
INT32 = (-(2**31), 2**31 - 1)
MAX_MESSAGE_BITS = 24
_NEURON_RANGES = {
    "iDecay": fmt.decay_range(),
    "vDecay": fmt.decay_range(),
    "vThMant": (0, INT32[1]),
    "messageBits": (0, MAX_MESSAGE_BITS),
}
_GEOMETRY_RANGES = {
    fmt.SHAPE: (1, INT32[1]),
    fmt.STRIDE: (1, INT32[1]),
    fmt.PADDING: (0, INT32[1]),
    fmt.DILATION: (1, INT32[1]),
    fmt.GROUPS: (1, INT32[1]),
}
_WEIGHTS = (fmt.WEIGHT, fmt.WEIGHT_REC)


def checked_values(value, key: str, where: str, lo: int = INT32[0], hi: int = INT32[1],
                   integer: bool = True) -> np.ndarray:  # fmt: skip
    """``value`` as int64 when it is numeric, finite, within ``[lo, hi]`` and (with ``integer``)
    integral, as a float array holding integers may be; else a UserError naming ``key``."""
    a = np.asarray(value)
    _check(a, key, where, lo, hi, integer)
    return a.astype(np.int64)


def _check(a: np.ndarray, key: str, where: str, lo: int, hi: int, integer: bool = True):
    """The checks of :func:`checked_values`; returns (min, max), None for an empty array. One
    pass each for min, max and (float data) integrality: NaN and inf show in min and max."""
    if a.dtype.kind not in "iuf":
        raise UserError(f"{where}: '{key}' must be numeric, found {a.dtype} data")
    if not a.size:
        return None
    n, mn, mx = a.size, a.min(), a.max()
    if a.dtype.kind == "f" and not (np.isfinite(mn) and np.isfinite(mx)):
        bad = int(np.count_nonzero(~np.isfinite(a)))
        raise UserError(f"{where}: '{key}' holds {plural(bad, 'NaN or infinite value')} of {n}")
    if mn < lo or mx > hi:
        found = mn if mn == mx else f"values from {mn} to {mx}"
        raise UserError(f"{where}: '{key}' must be in [{lo}, {hi}], found {found}")
    if integer and a.dtype.kind == "f" and not np.array_equal(np.floor(a), a):
        frac = int(np.count_nonzero(np.floor(a) != a))
        raise UserError(f"{where}: '{key}' must hold integers, {frac} of {n} are fractional")
    return int(mn), int(mx)


def _dataset(group, key: str, where: str):
    import h5py

    obj = group.get(key)
    if not isinstance(obj, h5py.Dataset):
        raise UserError(f"{where}: '{key}' is not a dataset")
    return obj[()]


def _check_layer_values(group, where: str) -> dict:
    """Every number of a layer group (geometry, weights, bias, neuron) checked before use. Returns
    the weights and bias as read (by key; weights still to be cast to int) and, under "span", the
    weights' (min, max) or None."""
    out: dict = {}
    for key, (lo, hi) in _GEOMETRY_RANGES.items():
        if key in group:
            checked_values(_dataset(group, key, where), key, where, lo, hi)
    spans = []
    for key in _WEIGHTS:
        if key in group:
            out[key] = np.asarray(_dataset(group, key, where))
            spans.append(_check(out[key], key, where, *INT32))
    spans = [s for s in spans if s is not None]
    out["span"] = (min(s[0] for s in spans), max(s[1] for s in spans)) if spans else None
    if fmt.BIAS in group:  # netx truncates a fractional bias to int, as Lava's int Var does
        out[fmt.BIAS] = np.asarray(_dataset(group, fmt.BIAS, where))
        _check(out[fmt.BIAS], fmt.BIAS, where, *INT32, integer=False)
    if fmt.NEURON in group:
        neuron, nwhere = group[fmt.NEURON], f"{where}: neuron"
        for key, (lo, hi) in _NEURON_RANGES.items():
            if key in neuron:
                checked_values(_dataset(neuron, key, nwhere), key, nwhere, lo, hi)
    return out


def _int_array(group, key: str, where: str) -> np.ndarray:
    return checked_values(_need(group, key, where)[()], key, where)


def _shape(group, where: str) -> tuple[int, ...]:
    shape = fmt.lava_shape(_int_array(group, fmt.SHAPE, where))
    if not shape or min(shape) < 1:
        raise UserError(f"{where}: 'shape' must be positive, found {shape}")
    return shape


def _xy(group, key: str, where: str) -> tuple[int, int]:
    try:
        return fmt.xy_pair(_int_array(group, key, where))
    except ValueError as exc:
        raise UserError(f"{where}: '{key}': {exc}") from None


def _type(group, where: str) -> str:
    try:
        return fmt.decode_str(_need(group, fmt.TYPE, where)[()])
    except UnicodeDecodeError:
        raise UserError(f"{where}: 'type' is not an ASCII string") from None


def _message_bits(neuron_group, neuron_type: str, where: str) -> int:
    if neuron_group is not None and "messageBits" in neuron_group:
        return int(_int_array(neuron_group, "messageBits", where).reshape(-1)[0])
    return fmt.SDNN_MESSAGE_BITS if neuron_type == "SDNN" else 0


def _neuron_type(neuron_group, where: str) -> str:
    """The neuron's ``type``: one netx builds (``get_neuron_params`` knows no other and would
    build the layer with no neuron)."""
    if neuron_group is None:
        return fmt.DEFAULT_DENSE_NEURON["type"]
    ntype = _type(neuron_group, f"{where}: neuron")
    if ntype not in fmt.NEURON_TYPES:
        raise UserError(
            f"{where}: neuron type '{ntype}' is not one netx builds ({', '.join(fmt.NEURON_TYPES)})"
        )
    return ntype


def _conv_weight_shape(wds, where: str) -> tuple[int, ...]:
    """A conv weight's (out, in, ky, kx); netx drops trailing axes of size 1 (slayer writes a
    time axis) and cannot build any other shape."""
    shape = tuple(int(n) for n in wds.shape)
    if len(shape) < 4 or any(n != 1 for n in shape[4:]):
        raise UserError(f"{where}: conv weight must be (out, in, ky, kx), got {shape}")
    return shape[:4]


def _cuba_params(neuron_group, shape, bias, where: str, reset) -> NeuronParams:
    reset_interval, reset_offset = reset
    if neuron_group is None:
        cfg = fmt.DEFAULT_DENSE_NEURON
        i_decay, v_decay, vth = (
            np.asarray(cfg[k], np.int64) for k in ("iDecay", "vDecay", "vThMant")
        )
    else:
        i_decay, v_decay, vth = (
            _int_array(neuron_group, k, f"{where}: neuron") for k in ("iDecay", "vDecay", "vThMant")
        )
    if vth.size != 1:
        raise UserError(f"{where}: neuron/vThMant must be one value, found shape {vth.shape}")
    for name, value in (("iDecay", i_decay), ("vDecay", v_decay)):
        if value.size not in (1, shape[-1]):
            raise UserError(
                f"{where}: neuron/{name} has {value.size} values for {shape[-1]} channels"
            )
    try:
        return NeuronParams(
            du=(i_decay - 1).reshape(-1) if i_decay.size > 1 else (i_decay - 1).reshape(()),
            dv=v_decay.reshape(-1) if v_decay.size > 1 else v_decay.reshape(()),
            vth=int(vth.reshape(-1)[0]),
            bias_mant=_bias(bias, shape, where).astype(np.int16),
            bias_exp=6,
            message_bits=_message_bits(neuron_group, "CUBA", where),
            reset_interval=reset_interval,
            reset_offset=None if reset_interval is None else reset_offset % reset_interval,
        )
    except ValueError as exc:
        raise UserError(f"{where}: {exc}") from None


def _bias(bias, shape: tuple[int, ...], where: str) -> np.ndarray:
    """netx's AbstractBlock bias broadcast and its int32 cast (a CUBA Var then keeps int16)."""
    if bias is None:
        return np.zeros(shape, np.int32)
    bias = np.asarray(bias).astype(int)
    if len(shape) == 1:
        if bias.size not in (1, shape[0]):
            raise UserError(f"{where}: bias of shape {bias.shape} does not fit {shape}")
        full = np.broadcast_to(bias.reshape(-1), shape)
    elif list(bias.shape) == list(shape):
        full = bias
    elif bias.ndim >= 1 and shape[-1] == bias.shape[0]:
        full = np.zeros(shape, int)
        full[:, :] = bias
    else:
        raise UserError(f"{where}: bias of shape {bias.shape} cannot be broadcast to {shape}")
    return np.asarray(full).astype(np.int32)


def _sdnn_params(neuron_group, shape, bias, where: str, is_input: bool) -> SigmaDeltaParams:
    """What netx's ``get_neuron_params`` and ``AbstractBlock._neuron`` give an SDNN layer."""
    where_n = f"{where}: neuron"
    if is_input:
        process = "delta"  # netx gives an input layer no bias
        bias = None
    elif "sigma_output" in neuron_group:
        process = "sigma"
        if bias is not None:
            raise UserError(f"{where}: a sigma_output neuron with a bias (netx cannot build it)")
    else:
        process = "sigma_delta"
    vth = 0
    if process != "sigma":
        value = _int_array(neuron_group, "vThMant", where_n)
        if value.size != 1:
            raise UserError(f"{where_n}/vThMant must be one value, found shape {value.shape}")
        vth = int(value.reshape(-1)[0])
    return SigmaDeltaParams(
        process=process,
        vth=vth,
        bias=_bias(bias, shape, where),
        message_bits=_message_bits(neuron_group, "SDNN", where),
    )


MAX_NETX_DELAY = 62  # netx clips larger delays (its DelayDense has max_delay 62)


def _delays(group, n_out: int, n_in: int, where: str) -> np.ndarray:
    """netx's ``create_dense`` delay expansion: clipped to 0..62 when larger than 62, a scalar
    for every synapse, a 1-D array per output neuron (checked first) or per input, as int."""
    delay = np.asarray(group[fmt.DELAY][()])
    if not np.issubdtype(delay.dtype, np.number) or not np.all(np.isfinite(delay)):
        raise UserError(f"{where}: 'delay' must be finite numbers")
    if delay.size and delay.max() > MAX_NETX_DELAY:
        delay = np.clip(delay, 0, MAX_NETX_DELAY)
    if delay.ndim == 0:
        delay = np.full((n_out, n_in), delay)
    elif delay.ndim == 1:
        if delay.size == n_out:
            delay = np.repeat(delay.reshape(-1, 1), n_in, axis=1)
        elif delay.size == n_in:
            delay = np.repeat(delay.reshape(1, -1), n_out, axis=0)
        else:
            raise UserError(f"{where}: delay of shape {delay.shape} fits neither {n_out} outputs "
                            f"nor {n_in} inputs")  # fmt: skip
    if delay.shape != (n_out, n_in):
        raise UserError(f"{where}: delay of shape {delay.shape}, the weight is {(n_out, n_in)}")
    delay = delay.astype(int)
    if delay.min() < 0:
        raise UserError(f"{where}: negative delay {int(delay.min())} (Lava's DelayDense refuses)")
    return delay.astype(np.int64)


def _check_conv(layer: NetxLayer, c_per_group: int, where: str) -> None:
    x_in, y_in, c_in = layer.input_shape
    out = layer.shape[2]
    if c_in % layer.groups or out % layer.groups or c_per_group * layer.groups != c_in:
        raise UserError(
            f"{where}: weight of {c_per_group} input channels per group with groups "
            f"{layer.groups} does not fit {c_in} input channels"
        )
    sizes = tuple(
        fmt.conv_output_size(n, k, s, p, d)
        for n, k, s, p, d in zip(
            (x_in, y_in), layer.kernel, layer.stride, layer.padding, layer.dilation, strict=True
        )
    )
    if sizes + (out,) != layer.shape:
        raise UserError(
            f"{where}: conv output would be {sizes + (out,)} but the layer shape is {layer.shape}"
        )


def _open(path: Path):
    import h5py

    if not path.is_file():
        raise UserError(f"{path}: no such netx file")
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise UserError(f"{path}: not a readable netx HDF5 file ({exc})") from None


@contextmanager
def _damaged(path: Path):
    """h5py's errors on a damaged file (an object that cannot be opened, a soft link loop, a
    corrupt heap) as one UserError naming the file."""
    try:
        yield
    except (KeyError, OSError, RuntimeError, RecursionError) as exc:
        raise UserError(f"{path}: damaged netx file ({type(exc).__name__}: {exc})") from None


def _layer_groups(handle, path: Path):
    if fmt.LAYER_GROUP not in handle:
        raise UserError(f"{path}: no '{fmt.LAYER_GROUP}' group; not a netx network file")
    groups = handle[fmt.LAYER_GROUP]
    for i in range(len(groups)):
        if str(i) not in groups:
            raise UserError(f"{path}: layer groups are not numbered 0..{len(groups) - 1}")
    return groups


def read_netx(
    path: str | Path,
    input_shape: tuple[int, ...] | None = None,
    input_message_bits: int = 0,
    reset_interval: int | None = None,
    reset_offset: int = 0,
    params: bool = False,
    num_layers: int | None = None,
) -> NetxNetwork:
    """The layers ``netx.hdf5.Network(path, input_shape=..., input_message_bits=...,
    reset_interval=..., reset_offset=..., num_layers=...)`` builds (see the module docstring);
    ``num_layers``: read only the first N blocks (HDF5 groups ``layer/0`` .. ``layer/N-1``), as
    netx does, so a file whose later blocks netx cannot build (lava-dl's ntidigits ends with an
    ``average``) runs up to them."""
    path = Path(path)
    _check_keywords(path, input_shape, input_message_bits, reset_interval)
    if num_layers is not None and not 1 <= int(num_layers) <= INT32[1]:
        raise UserError(f"num_layers must be in [1, {INT32[1]}], got {num_layers}")
    with _damaged(path), _open(path) as handle:
        return _read(path, _layer_groups(handle, path), input_shape, input_message_bits,
                     reset_interval, reset_offset, params, num_layers)  # fmt: skip


def _check_keywords(path: Path, input_shape, input_message_bits: int, reset_interval) -> None:
    """The keywords netx is built with, bounded like the file's own numbers."""
    if reset_interval is not None and not 1 <= reset_interval <= INT32[1]:
        raise UserError(f"reset_interval must be in [1, {INT32[1]}], got {reset_interval}")
    if input_shape is not None and (
        len(input_shape) == 0 or not all(1 <= int(v) <= INT32[1] for v in input_shape)
    ):
        raise UserError(
            f"{path}: input shape must be positive (at most {INT32[1]}), got {tuple(input_shape)}"
        )
    if not 0 <= int(input_message_bits) <= MAX_MESSAGE_BITS:
        bits = input_message_bits
        raise UserError(
            f"{path}: input message bits must be in [0, {MAX_MESSAGE_BITS}], got {bits}"
        )


def _read(path, groups, input_shape, input_message_bits, reset_interval, reset_offset, params,
          num_layers=None):  # fmt: skip
    layers: list[NetxLayer] = []
    bits = int(input_message_bits)
    shape_in = tuple(int(n) for n in input_shape) if input_shape is not None else None
    first_input = shape_in
    flatten_next = False
    offset = reset_offset + 1  # hardware time starts at 1
    blocks = len(groups) if num_layers is None else min(len(groups), int(num_layers))
    for i in range(blocks):
        g = groups[str(i)]
        where = f"{path}: {group_path(i)}"
        kind = _type(g, where)
        reset = (reset_interval, offset)
        if kind in fmt.UNBUILT_TYPES:
            raise UserError(f"{where}: layer type '{kind}' is not implemented by netx")
        if kind not in fmt.BUILT_TYPES:
            raise UserError(f"{where}: unknown layer type '{kind}'")
        if kind == "flatten":
            flatten_next = True
            continue
        values = _check_layer_values(g, where)
        if kind == "input":
            if fmt.NEURON not in g:
                if fmt.SHAPE in g:
                    shape_in = _shape(g, where)
                    first_input = shape_in
                continue
            shape = _shape(g, where)
            ntype = _neuron_type(g[fmt.NEURON], where)
            out_bits = _message_bits(g[fmt.NEURON], ntype, where)
            neuron = sdnn = None
            if params and ntype in fmt.CUBA_TYPES:
                neuron = _cuba_params(g[fmt.NEURON], shape, None, where, reset)
            elif params and ntype == "SDNN":
                sdnn = _sdnn_params(g[fmt.NEURON], shape, None, where, is_input=True)
            layer = NetxLayer(len(layers), str(i), "input", shape, None, bits, out_bits, ntype,
                              neuron=neuron, sdnn=sdnn)  # fmt: skip
        elif kind == "conv":
            for key in fmt.CONV_REQUIRED:
                _need(g, key, where)
            if layers:
                shape_in = layers[-1].shape
            elif shape_in is None:
                raise UserError(
                    f"{where}: a conv first layer needs an input shape (x, y, f), as netx does "
                    "(give input_shape, or add an input layer to the file)"
                )
            if len(shape_in) != 3:
                raise UserError(f"{where}: conv input must be 3-D (x, y, f), got {shape_in}")
            shape = _shape(g, where)
            if len(shape) != 3:
                raise UserError(f"{where}: conv shape must be 3-D (f, y, x), got {shape[::-1]}")
            wds = g[fmt.WEIGHT]
            wshape = _conv_weight_shape(wds, where)
            ntype = _neuron_type(g[fmt.NEURON], where)
            weight = neuron = sdnn = None
            if params:
                weight = values[fmt.WEIGHT].astype(np.int64).reshape(wshape)
                bias = values.get(fmt.BIAS)
                if ntype in fmt.CUBA_TYPES:
                    neuron = _cuba_params(g[fmt.NEURON], shape, bias, where, reset)
                elif ntype == "SDNN":
                    sdnn = _sdnn_params(g[fmt.NEURON], shape, bias, where, is_input=False)
            layer = NetxLayer(
                len(layers), str(i), "conv", shape, tuple(shape_in), bits,
                _message_bits(g[fmt.NEURON], ntype, where), ntype,
                kernel=(wshape[3], wshape[2]),
                stride=_xy(g, fmt.STRIDE, where),
                padding=_xy(g, fmt.PADDING, where),
                dilation=_xy(g, fmt.DILATION, where),
                groups=int(_int_array(g, fmt.GROUPS, where).reshape(-1)[0]),
                weight=weight, neuron=neuron, sdnn=sdnn, weight_span=values["span"],
            )  # fmt: skip
            if layer.groups < 1 or min(layer.stride) < 1 or min(layer.dilation) < 1:
                raise UserError(f"{where}: stride, dilation and groups must be >= 1")
            _check_conv(layer, wshape[1], where)
        else:  # dense, dense_rec
            recurrent = kind == "dense_rec"
            n_out = int(np.prod(_shape(g, where)))
            wds = _need(g, fmt.WEIGHT, where)
            if len(wds.shape) not in (1, 2):  # netx reshapes a 1-D weight, Dense takes 2-D
                raise UserError(f"{where}: dense weight must be (out, in), got {wds.shape}")
            n_in_w = int(wds.shape[-1]) if len(wds.shape) == 2 else int(np.prod(wds.shape)) // n_out
            if int(np.prod(wds.shape)) != n_out * n_in_w:
                raise UserError(f"{where}: dense weight {wds.shape} does not have {n_out} rows "
                                "(the layer's shape)")  # fmt: skip
            # a first dense layer takes (n,) input, whatever shape was given (netx ignores it)
            prev = layers[-1].shape if layers else (n_in_w,)
            if not layers and first_input is not None and int(np.prod(first_input)) != n_in_w:
                raise UserError(
                    f"{where}: dense weight takes {n_in_w} inputs, the input shape "
                    f"{tuple(first_input)} has {int(np.prod(first_input))}"
                )
            if int(np.prod(prev)) != n_in_w or (len(prev) > 1 and not flatten_next):
                raise UserError(
                    f"{where}: dense weight takes {n_in_w} inputs but the previous layer has "
                    f"shape {prev}{'' if flatten_next or len(prev) == 1 else ' (no flatten block)'}"
                )
            if recurrent:
                rds = _need(g, fmt.WEIGHT_REC, where)
                if int(np.prod(rds.shape)) != n_out * n_out:
                    raise UserError(f"{where}: weight_rec must be {n_out}x{n_out}, got {rds.shape}")
            ngroup = g[fmt.NEURON] if fmt.NEURON in g else None
            ntype = _neuron_type(ngroup, where)
            weight = weight_rec = neuron = sdnn = delay = None
            if params:
                weight = values[fmt.WEIGHT].astype(np.int64).reshape(n_out, -1)
                if recurrent:
                    weight_rec = values[fmt.WEIGHT_REC].astype(np.int64).reshape(n_out, -1)
                bias = values.get(fmt.BIAS)
                if ntype in fmt.CUBA_TYPES:
                    neuron = _cuba_params(ngroup, (n_out,), bias, where, reset)
                elif ntype == "SDNN":
                    sdnn = _sdnn_params(ngroup, (n_out,), bias, where, is_input=False)
                if fmt.DELAY in g:
                    delay = _delays(g, n_out, weight.shape[1], where)
            layer = NetxLayer(
                len(layers), str(i), "dense", (n_out,), tuple(prev), bits,
                _message_bits(ngroup, ntype, where), ntype,
                flatten_input=len(prev) > 1, recurrent=recurrent, has_delay=fmt.DELAY in g,
                weight=weight, weight_rec=weight_rec, neuron=neuron, sdnn=sdnn, delay=delay,
                weight_span=values["span"],
            )  # fmt: skip
            flatten_next = False
        layers.append(layer)
        bits = layer.message_bits
        offset += 1
    if not layers:
        raise UserError(f"{path}: the network has no layers")
    return NetxNetwork(
        path=path,
        layers=tuple(layers),
        input_shape=first_input,
        input_message_bits=int(input_message_bits),
        reset_interval=reset_interval,
        reset_offset=reset_offset,
        has_params=params,
        num_layers=num_layers,
    )


def infer_input_shape(path: str | Path) -> tuple[tuple[int, ...], str] | None:
    """For a file whose first layer is a conv with no input layer: the smallest (x, y, f) input
    that yields its output shape, and a note saying so. None when the file sets its own input."""
    path = Path(path)
    with _damaged(path), _open(path) as handle:
        groups = _layer_groups(handle, path)
        if not len(groups):
            return None
        g, where = groups["0"], f"{path}: {group_path(0)}"
        if _type(g, where) != "conv":  # an input layer sets the shape; dense layers need none
            return None
        for key in fmt.CONV_REQUIRED:
            _need(g, key, where)
        wshape = _conv_weight_shape(g[fmt.WEIGHT], where)
        out = _shape(g, where)
        kernel = (wshape[3], wshape[2])
        stride, padding = _xy(g, fmt.STRIDE, where), _xy(g, fmt.PADDING, where)
        dilation = _xy(g, fmt.DILATION, where)
        groups_n = int(_int_array(g, fmt.GROUPS, where).reshape(-1)[0])
        xy = tuple(
            fmt.smallest_conv_input(o, k, st, p, d)
            for o, k, st, p, d in zip(out[:2], kernel, stride, padding, dilation, strict=True)
        )
        if min(xy) < 1:
            raise UserError(f"{where}: no input size yields the output shape {out}")
        shape = xy + (wshape[1] * groups_n,)
        return shape, f"input shape {shape} inferred from layer 0 (the smallest that fits)"
