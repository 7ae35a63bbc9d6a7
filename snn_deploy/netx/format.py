"""The lava-dl netx HDF5 layout: key names, string decoding and axis rules, defined once.

A netx file holds groups ``layer/0``, ``layer/1``, ... (read in that numeric order by
``lava.lib.dl.netx.hdf5.Network``). Each group has a ``type`` string and, by type:

- ``input``: ``shape``; with a ``neuron`` group it is a layer of neurons driven by its bias.
- ``conv``: ``shape``, ``weight`` (out, in/groups, ky, kx[, 1]), ``stride``, ``padding``,
  ``dilation``, ``groups``, ``neuron``, optional ``bias``.
- ``dense`` / ``dense_rec``: ``shape``, ``weight`` (out, in) (``dense_rec`` also ``weight_rec``),
  optional ``neuron``, ``bias``, ``delay``.
- ``flatten``: the next dense layer reads the previous 3-D layer flattened in (f, y, x) order.

Shapes are stored reversed (netx turns ``(f, y, x)`` into Lava's ``(x, y, f)``); ``stride``,
``padding`` and ``dilation`` are stored ``(y, x)`` or as one scalar for both axes. Strings are
fixed-length ``S`` arrays of one element or variable-length scalars; netx reads both.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

LAYER_GROUP = "layer"
TYPE = "type"
SHAPE = "shape"
WEIGHT = "weight"
WEIGHT_REC = "weight_rec"
BIAS = "bias"
NEURON = "neuron"
DELAY = "delay"
STRIDE, PADDING, DILATION, GROUPS = "stride", "padding", "dilation", "groups"
CONV_REQUIRED = (SHAPE, WEIGHT, STRIDE, PADDING, DILATION, GROUPS, NEURON)

# layer types netx's Network builds, and the ones it names but raises NotImplementedError for
BUILT_TYPES = ("input", "conv", "dense", "dense_rec", "flatten")
UNBUILT_TYPES = ("pool", "convT", "unpool", "average", "concat", "dense_comp")

CUBA_TYPES = ("LOIHI", "CUBA")
NEURON_TYPES = (*CUBA_TYPES, "SDNN")  # what netx's get_neuron_params builds
# Lava's fixed_pt LIF (lava/proc/lif/models.py), the semantics of every CUBA netx neuron: decays
# are fractions of 2**12 (``iDecay``, ``vDecay`` in [0, 4096]), the synaptic input is added to
# ``u`` as ``a_in << 6`` and ``v`` is compared with ``vThMant << 6``.
DECAY_SHIFT = 12
DECAY_UNITY = 1 << DECAY_SHIFT  # 4096
ACT_SHIFT = 6  # synaptic input is MSB-aligned by 6 bits
VTH_SHIFT = 6  # threshold mantissa is MSB-aligned by 6 bits
SDNN_MESSAGE_BITS = 16  # netx's default messageBits for sigma-delta neurons
# netx's neuron for a dense layer without a ``neuron`` group (a non-leaky integrator).
# ``1 << 18 - 1`` in netx is ``1 << 17`` (Python precedence).
DEFAULT_DENSE_NEURON = {"type": "CUBA", "iDecay": 0, "vDecay": 4096, "vThMant": 1 << 17}


def decode_str(value) -> str:
    """A netx string dataset's value (``S`` array of one element, bytes, or str) as str."""
    if isinstance(value, np.ndarray):
        value = value.reshape(-1)[0] if value.size else b""
    if isinstance(value, bytes | np.bytes_):
        return bytes(value).decode("ascii")
    return str(value)


def lava_shape(stored) -> tuple[int, ...]:
    """Stored ``shape`` (reversed) -> Lava's axis order, e.g. (f, y, x) -> (x, y, f)."""
    return tuple(int(v) for v in np.atleast_1d(np.asarray(stored)).reshape(-1)[::-1])


def stored_shape(lava: Sequence[int]) -> np.ndarray:
    """Lava's axis order -> the stored (reversed) ``shape``."""
    return np.asarray([int(v) for v in lava][::-1], dtype=np.int64)


def xy_pair(stored) -> tuple[int, int]:
    """netx's ``expand``: a scalar stands for both axes, a stored (y, x) pair becomes (x, y)."""
    arr = np.asarray(stored).reshape(-1)
    if arr.size == 1:
        return int(arr[0]), int(arr[0])
    if arr.size != 2:
        raise ValueError(f"expected a scalar or a (y, x) pair, got {arr.tolist()}")
    return int(arr[1]), int(arr[0])


def yx_pair(xy: Sequence[int]) -> np.ndarray:
    """An (x, y) pair as stored: (y, x)."""
    x, y = (int(v) for v in xy)
    return np.asarray([y, x], dtype=np.int64)


def decay_range(bits: int = DECAY_SHIFT) -> tuple[int, int]:
    """The inclusive range of a stored ``iDecay`` / ``vDecay`` of ``bits`` bits (a target's
    ``bits.decay``; Lava's 12 by default): 0 keeps everything, ``2**bits`` forgets everything.
    Lava's ``du = iDecay - 1`` spans the range shifted down by one."""
    return 0, 1 << bits


def conv_output_size(n: int, kernel: int, stride: int, padding: int, dilation: int) -> int:
    """Lava's conv output length along one axis: ``(n + 2p - d(k - 1) - 1) // s + 1``."""
    return (n + 2 * padding - dilation * (kernel - 1) - 1) // stride + 1


def smallest_conv_input(n_out: int, kernel: int, stride: int, padding: int, dilation: int) -> int:
    """The smallest input length whose conv output has ``n_out`` elements."""
    return (n_out - 1) * stride - 2 * padding + dilation * (kernel - 1) + 1
