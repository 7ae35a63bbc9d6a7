"""What a user's ``.npy`` input means for a netx file: the one interpretation ``emulate``,
``verify NET`` and ``energy NET`` share.

- bool and integer arrays are spikes as they are; float arrays must hold integers.
- The network's first layer decides the shape: an SDNN input layer (Lava's ``Delta``) takes
  graded values of its own shape + (T,); a CUBA input layer is driven by its bias, an array of
  exactly its shape (``--steps`` says how long); a first conv/dense layer takes spikes of its input
  shape + (T,) (a conv-first file without an input layer takes that shape from the array). A
  wrong shape is an error listing the shapes the file accepts.
- The message width: an SDNN input layer's comes from the file (netx ignores
  ``input_message_bits`` there). Otherwise it is the caller's ``input_message_bits``; given none,
  0/1 input is binary and graded values (any other integer) are refused, as they are under an
  explicit 0, naming ``--input-message-bits``: Lava would count every nonzero value as one spike.
- A train shorter than ``num_steps`` repeats, as Lava's ``RingBuffer`` does.
- The file is a regular ``.npy`` file, or an ``.npz`` holding exactly one array (its key is
  named in the input's ``kind``); an ``.npz`` of several arrays is refused, listing them. A FIFO
  or device is refused before it is opened (``fsutil.check_input_file``), so nothing blocks.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from snn_deploy.emulator.network import Emulator
from snn_deploy.errors import UserError
from snn_deploy.fsutil import check_input_file
from snn_deploy.netx import NetxNetwork, infer_input_shape, read_netx


@dataclass(frozen=True)
class NetxInput:
    """An input file read for a netx network.

    ``network``: read with ``params=True`` and ``input_shape`` / ``input_message_bits`` (the
    netx keywords Lava must get too); ``spikes`` ((*shape, T) int64) or ``bias`` (a CUBA input
    layer's ``bias_mant``); ``num_steps``; ``kind``: "graded input" (into an SDNN input layer),
    "input spikes", "graded input spikes" or "input-layer bias"."""

    path: Path
    network: NetxNetwork
    spikes: np.ndarray | None
    bias: np.ndarray | None
    num_steps: int
    input_shape: tuple[int, ...] | None
    input_message_bits: int
    kind: str

    @property
    def netx_kwargs(self) -> dict:
        """The netx keywords the network was read with (Lava gets the same)."""
        net = self.network
        return {"input_shape": self.input_shape, "input_message_bits": self.input_message_bits,
                "reset_interval": net.reset_interval, "reset_offset": net.reset_offset,
                "num_layers": net.num_layers}  # fmt: skip


def _load(path: Path) -> tuple[np.ndarray, str | None]:
    """The array of a regular ``.npy`` file or of a one-array ``.npz`` (with its key)."""
    check_input_file(path, "numpy file")  # a FIFO or device: refused, never opened to block
    try:
        loaded = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:  # EOFError: an empty file
        raise UserError(f"{path}: not a readable .npy array ({exc})") from None
    if not isinstance(loaded, np.lib.npyio.NpzFile):
        return loaded, None
    with loaded:
        keys = list(loaded.files)
        if len(keys) != 1:
            raise UserError(
                f"{path}: an .npz input must hold exactly one array, this one holds "
                f"{len(keys)} ({', '.join(map(repr, keys)) or 'none'}); save the one to run "
                "alone (np.save, or np.savez with one array)"
            )
        try:
            return loaded[keys[0]], keys[0]
        except (OSError, ValueError, EOFError) as exc:  # also a damaged zip member
            raise UserError(f"{path}: array {keys[0]!r} is not readable ({exc})") from None


def read_array(path: str | Path) -> tuple[np.ndarray, str | None]:
    """``path`` as an int64 array (bool and integers as they are, floats only if integral),
    with the ``.npz`` key it was read from (None for a ``.npy``)."""
    path = Path(path)
    arr, key = _load(path)
    return _integers(path, arr), key


def _integers(path: Path, arr: np.ndarray) -> np.ndarray:
    if arr.dtype == np.bool_:
        return arr.astype(np.int64)
    if np.issubdtype(arr.dtype, np.integer):
        if arr.size and (arr.min() < -(2**31) or arr.max() >= 2**31):
            raise UserError(f"{path}: values must fit int32, as Lava's ports carry them")
        return arr.astype(np.int64)
    if np.issubdtype(arr.dtype, np.floating):
        if not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
            raise UserError(f"{path}: dtype {arr.dtype} with non-integer values; spikes and "
                            "graded messages are integers")  # fmt: skip
        if arr.size and (arr.min() < -(2**31) or arr.max() >= 2**31):
            raise UserError(f"{path}: values must fit int32, as Lava's ports carry them")
        return arr.astype(np.int64)
    raise UserError(f"{path}: dtype {arr.dtype} is not numeric (give bool, integer or "
                    "integral float spikes)")  # fmt: skip


def load_netx_input(
    net: str | Path,
    input_npy: str | Path,
    num_steps: int | None = None,
    input_message_bits: int | None = None,
    reset_interval: int | None = None,
    reset_offset: int = 0,
    num_layers: int | None = None,
    input_shape: tuple[int, ...] | None = None,
) -> NetxInput:
    """Read ``input_npy`` for the netx file ``net`` (see the module docstring); ``reset_interval``
    / ``reset_offset`` / ``num_layers``: netx's keywords (the resets for CUBA layers; netx
    ignores them for SDNN ones); ``input_shape``: netx's, for a conv-first file (a DEPLOY's
    ``backbone.net`` takes its manifest's; without it the array's shape is used)."""
    netx_kw = {"reset_interval": reset_interval, "reset_offset": reset_offset,
               "num_layers": num_layers}  # fmt: skip
    path = Path(input_npy)
    arr, key = read_array(path)
    inp = _interpret(net, path, arr, num_steps, input_message_bits, netx_kw, input_shape)
    if key is not None:
        inp = replace(inp, kind=f"{inp.kind} (array {key!r} of {path.name})")
    return inp


def _interpret(net, path: Path, arr: np.ndarray, num_steps, input_message_bits, netx_kw,
               input_shape=None):  # fmt: skip
    """The array ``arr`` of ``path`` as the input of ``net`` (the module docstring's rules);
    ``netx_kw``: the netx keywords every read of ``net`` gets."""
    probe = _probe(net, arr, netx_kw["num_layers"], input_shape)
    first = probe.layers[0]
    if num_steps is not None and num_steps < 1:
        raise UserError(f"--steps must be >= 1, got {num_steps}")
    if first.kind == "input" and first.neuron_type == "SDNN":
        want = first.shape
        _check_train(path, arr, want, "layer0 is an SDNN input layer taking graded values")
        bits = 0 if input_message_bits is None else int(input_message_bits)
        network = read_netx(net, input_message_bits=bits, params=True, **netx_kw)
        steps = num_steps or arr.shape[-1]
        return NetxInput(path, network, arr, None, steps, None, bits, "graded input")
    if first.kind == "input":
        if tuple(arr.shape) != first.shape:
            raise UserError(
                f"{path}: array of shape {arr.shape}; layer0 of {net} is a {first.neuron_type} "
                f"input layer driven by its bias: give its bias_mant, of shape {first.shape} "
                "(Lava drops spikes sent to an input layer), and --steps"
            )
        if num_steps is None:
            raise UserError(
                f"{path}: a bias drives the input layer for --steps steps: give --steps"
            )
        bits = 0 if input_message_bits is None else int(input_message_bits)
        network = read_netx(net, input_message_bits=bits, params=True, **netx_kw)
        return NetxInput(path, network, None, arr, num_steps, None, bits, "input-layer bias")
    want = first.input_shape
    what = f"layer0 ({first.kind}) takes input spikes"
    if first.kind == "dense" and arr.ndim >= 2 and int(np.prod(arr.shape[:-1])) == want[0]:
        arr = arr.reshape(*want, arr.shape[-1])  # a first dense layer takes its n inputs flat
    _check_train(path, arr, want, what)
    graded = bool(arr.size) and bool(np.any((arr != 0) & (arr != 1)))
    if graded and not input_message_bits:
        lo, hi = int(arr.min()), int(arr.max())
        bits = max(abs(lo), abs(hi)).bit_length() + (1 if lo < 0 else 0)
        raise UserError(
            f"{path}: graded values from {lo} to {hi}, which binary input spikes would count as "
            f"plain spikes; give --input-message-bits {bits} (or more) for graded input, or 0/1 "
            "spikes"
        )
    bits = int(input_message_bits or 0)
    network = read_netx(net, input_shape=probe.input_shape, input_message_bits=bits, params=True,
                        **netx_kw)  # fmt: skip
    steps = num_steps or arr.shape[-1]
    kind = "graded input spikes" if bits else "input spikes"
    return NetxInput(path, network, arr, None, steps, probe.input_shape, bits, kind)


def _probe(net, arr: np.ndarray, num_layers: int | None = None, input_shape=None) -> NetxNetwork:
    """``net``'s geometry; a conv-first file without an input layer takes ``input_shape``, else
    the array's shape (less its time axis), as netx's ``input_shape``."""
    try:
        return read_netx(net, input_shape=input_shape, num_layers=num_layers)
    except UserError as exc:
        if "input shape" not in str(exc):
            raise
    smallest, _ = infer_input_shape(net)  # the channels exactly; x, y the least that fit
    channels = smallest[2]
    expected = (
        f"{net}: layer0 is a conv of {channels} input channel(s) and the file sets no input "
        f"shape: the input must be (x, y, {channels}, T) spikes whose x, y give the conv's "
        f"output shape, e.g. {(*smallest, 1)}; got shape {arr.shape}"
    )
    if arr.ndim != 4 or arr.shape[2] != channels:
        raise UserError(expected)
    try:
        return read_netx(net, input_shape=tuple(arr.shape[:-1]), num_layers=num_layers)
    except UserError as exc:
        if "conv output would be" in str(exc):
            raise UserError(expected) from None
        raise


def _check_train(path: Path, arr: np.ndarray, want: tuple[int, ...], what: str) -> None:
    if arr.ndim != len(want) + 1 or tuple(arr.shape[:-1]) != tuple(want) or arr.shape[-1] < 1:
        raise UserError(f"{path}: array of shape {arr.shape}; {what} of shape {tuple(want)} + "
                        f"(T,), e.g. {tuple(want) + (1,)} for one step repeated")  # fmt: skip


def run_input(inp: NetxInput, record=("s",), mode: str = "dense", device: str = "cpu"):
    """``inp.network`` on the emulator for ``inp.num_steps`` steps: its ``Trace`` (``record``
    where each layer has the variable)."""
    emu = Emulator.from_network(inp.network, device=device, mode=mode)
    return emu.run(inp.num_steps, input_spikes=inp.spikes, input_bias=inp.bias, record=record)
