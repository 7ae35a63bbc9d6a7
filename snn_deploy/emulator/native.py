"""Fused CPU kernels in C for the emulator's hot loops, built with the system C compiler.

- ``lif_step``: one pass over a layer's neurons doing Lava's fixed-point LIF step exactly as
  :func:`snn_deploy.emulator.cuba.cuba_step` (int32 state, int64 products, every wrap), from
  this step's ``a_in`` (int32 or exact float32, optionally still to be wrapped to 24 bits as
  Lava's Conv does), writing the spikes as float32 0/1 (the next convolution's input).
- ``sparse_conv``: the event-driven convolution: every nonzero input (found through per-pixel
  bit masks of the active channels, which ``lif_step`` can leave for the next layer) adds its
  weight rows to the outputs under its kernel; int32 accumulation, exact while every sum stays
  in int32.
- ``conv_lif_run``: a conv layer and its neurons over T steps at once (the layer-major
  schedule of :mod:`snn_deploy.emulator.layer_major`), tile by tile with the state in cache.

The C source (``kernels.c`` next to this file, its ABI declared once in ``kernels.h``) is compiled
(``cc -O3 -march=native``) once per source, compiler and CPU into the user's cache directory (a
temporary one where that cannot be written) and loaded with ctypes; no Python or torch headers are
needed. Work is split over ``torch.get_num_threads()`` Python threads (ctypes releases the GIL).
Without a working compiler, with ``SNN_DEPLOY_NO_NATIVE`` set, or where the library's
``conv_lif_args`` size differs from :class:`ConvLifArgs`, ``available()`` is False (``status()``
says why, warned once) and the emulator uses its pure torch paths, which give the same integers
(the tests hold them to each other, and the suite runs once with the kernels disabled).
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import platform
import shutil
import subprocess
import tempfile
import threading
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import torch

PARALLEL_MIN_WORK = 1 << 18  # neurons / input elements below which one thread does the step

SOURCE_PATH = Path(__file__).with_name("kernels.c")
HEADER_PATH = Path(__file__).with_name("kernels.h")
DISABLE_ENV = "SNN_DEPLOY_NO_NATIVE"


_LOCK = threading.Lock()
_LIB: ctypes.CDLL | None = None
_TRIED = False
_REASON: str | None = None  # why the kernels are not in use (None: built and loaded)

i64, i32p, f32p = ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "snn-deploy"


def _cache_key(cc: str) -> str:
    """Hash of what the built library depends on: the source, the compiler (path and version)
    and the CPU (``-march=native``: a library built on another CPU may not run here)."""
    h = hashlib.sha256(SOURCE_PATH.read_bytes() + HEADER_PATH.read_bytes())
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout
    h.update(f"{cc}\n{version}\n{platform.machine()}\n".encode())
    try:
        cpu = [ln for ln in Path("/proc/cpuinfo").read_text().splitlines()
               if ln.startswith(("flags", "model name"))][:2]  # fmt: skip
        h.update("\n".join(cpu).encode())
    except OSError:
        h.update(platform.processor().encode())
    return h.hexdigest()[:20]


class BuildError(OSError):
    """The C compiler failed; the message keeps its stderr."""


def _build(cc: str, lib: str) -> None:
    with tempfile.TemporaryDirectory(prefix="snn-deploy-native-") as tmp:
        src, out = os.path.join(tmp, "kernels.c"), os.path.join(tmp, "kernels.so")
        shutil.copyfile(SOURCE_PATH, src)
        shutil.copyfile(HEADER_PATH, os.path.join(tmp, "kernels.h"))
        base = [cc, "-O3", "-shared", "-fPIC", src, "-o", out]
        # no OpenMP: a second OpenMP runtime next to torch's bundled one can crash the process;
        # threads come from Python (ctypes releases the GIL during the call)
        stderr = ""
        for flags in (["-march=native"], []):
            done = subprocess.run(base + flags, capture_output=True, text=True)
            if done.returncode == 0:
                part = f"{lib}.{os.getpid()}.part"
                shutil.copyfile(out, part)
                os.replace(part, lib)  # atomic: a parallel process sees all or nothing
                return
            stderr = done.stderr.strip()
    raise BuildError(f"{cc} failed: {stderr[-2000:]}")


def _compile() -> ctypes.CDLL | None:
    """Load the kernels, built once per source, compiler and CPU into the user's cache
    (``$XDG_CACHE_HOME/snn-deploy``, else ``~/.cache/snn-deploy``: the build takes about 5 s),
    or into a temporary directory where that cache cannot be written."""
    global _REASON
    if os.environ.get(DISABLE_ENV):
        _REASON = f"disabled by {DISABLE_ENV}"
        return None
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        _REASON = "no C compiler (cc or gcc) on PATH"
        return None
    try:
        try:
            cache = _cache_dir()
            cache.mkdir(parents=True, exist_ok=True)
            lib = str(cache / f"kernels-{_cache_key(cc)}.so")
            if not os.path.exists(lib):
                _build(cc, lib)
            handle = ctypes.CDLL(lib)
        except BuildError:
            raise
        except OSError:  # no writable cache: build where we can and load from there
            with tempfile.TemporaryDirectory(prefix="snn-deploy-native-") as tmp:
                lib = os.path.join(tmp, "kernels.so")
                _build(cc, lib)
                handle = ctypes.CDLL(lib)  # the mapping outlives the deleted file
    except OSError as exc:
        _REASON = f"build failed: {exc}"
        return None
    handle.snn_conv_lif_args_size.restype = ctypes.c_int64
    handle.snn_conv_lif_args_size.argtypes = []
    size = int(handle.snn_conv_lif_args_size())
    if size != ctypes.sizeof(ConvLifArgs):
        _REASON = (
            f"ABI mismatch: the library's conv_lif_args is {size} bytes, ConvLifArgs "
            f"{ctypes.sizeof(ConvLifArgs)} (kernels.h and native.py disagree)"
        )
        return None
    handle.lif_step.restype = None
    handle.lif_step.argtypes = [i64, i64, i64, ctypes.c_int, ctypes.c_void_p, ctypes.c_int,
                                i32p, i32p, ctypes.c_int, ctypes.c_int, ctypes.c_void_p,
                                ctypes.c_void_p, i32p, i64, ctypes.c_int32, f32p,
                                ctypes.c_void_p]  # fmt: skip
    handle.sparse_conv.restype = None
    handle.sparse_conv.argtypes = [i64, i64, i64, i64, f32p, i64, i64, i32p, i32p, i64, i32p,
                                   ctypes.c_void_p, ctypes.c_int, ctypes.c_int]  # fmt: skip
    handle.masks_time_last.restype = None
    handle.masks_time_last.argtypes = [i64, i64, i64, i64, i64, ctypes.c_void_p, ctypes.c_void_p]
    handle.values_time_last.restype = None
    handle.values_time_last.argtypes = [i64, i64, i64, i64, i64, i64, *[ctypes.c_void_p] * 3]
    handle.masks_unpack.restype = None
    handle.masks_unpack.argtypes = [i64, i64, ctypes.c_void_p, ctypes.c_void_p]
    handle.masks_i32.restype = None
    handle.masks_i32.argtypes = [i64, i64, i64, ctypes.c_void_p, ctypes.c_void_p]
    handle.sdnn_run.restype = None
    handle.sdnn_run.argtypes = [i64, i64, i64, i64, i64, ctypes.c_int, ctypes.c_int,
                                ctypes.c_int, *[ctypes.c_void_p] * 6, i64, ctypes.c_int32,
                                *[ctypes.c_void_p] * 4, ctypes.POINTER(ctypes.c_int32)]  # fmt: skip
    handle.sparse_conv_i32.restype = None
    handle.sparse_conv_i32.argtypes = [i64, i64, i64, i64, ctypes.c_void_p, i64, i64,
                                       *[ctypes.c_void_p] * 4, i64, ctypes.c_void_p,
                                       ctypes.c_int, ctypes.c_int, ctypes.c_int]  # fmt: skip
    handle.delay_dense_step.restype = None
    handle.delay_dense_step.argtypes = [i64, i64, i64, i64, i64, ctypes.c_void_p, ctypes.c_int,
                                        ctypes.c_void_p, ctypes.c_void_p, i64, ctypes.c_int,
                                        ctypes.c_void_p, ctypes.c_void_p,
                                        ctypes.c_void_p]  # fmt: skip
    handle.conv_lif_tracked.restype = None
    handle.conv_lif_tracked.argtypes = [ctypes.POINTER(ConvLifArgs), i64, i64,
                                        *[ctypes.c_void_p] * 4]  # fmt: skip
    handle.conv_lif_run.restype = None
    handle.conv_lif_run.argtypes = [
        ctypes.POINTER(ConvLifArgs),
        i64,
        i64,
        ctypes.c_void_p,
        ctypes.c_void_p,
        ctypes.c_void_p,
        ctypes.c_void_p,
    ]
    return handle


class ConvLifArgs(ctypes.Structure):
    """``conv_lif_args`` of kernels.c (field for field; pointers as addresses, 0 = NULL)."""

    _fields_ = [
        *((name, ctypes.c_int64) for name in ("T", "pixels_in", "c_in", "words_in", "taps",
                                              "pixels_out", "c_out", "words_out", "frames")),
        ("in_masks", ctypes.c_void_p), ("in_vals", ctypes.c_void_p), ("rows", ctypes.c_void_p),
        ("table", ctypes.c_void_p), ("table16", ctypes.c_void_p), ("tiles", ctypes.c_void_p),
        ("n_tiles", ctypes.c_int64),
        ("a0", ctypes.c_void_p), ("a_next", ctypes.c_void_p), ("u", ctypes.c_void_p),
        ("v", ctypes.c_void_p), ("u_mode", ctypes.c_int), ("small", ctypes.c_int),
        ("bias_zero", ctypes.c_int),
        ("keep_u", ctypes.c_void_p),
        ("keep_v", ctypes.c_void_p), ("bias", ctypes.c_void_p), ("bias_frames", ctypes.c_int64),
        ("vth", ctypes.c_int32), ("resets", ctypes.c_void_p), ("out_masks", ctypes.c_void_p),
        ("rec_s", ctypes.c_void_p), ("rec_u", ctypes.c_void_p), ("rec_v", ctypes.c_void_p),
    ]  # fmt: skip


def library() -> ctypes.CDLL | None:
    """The compiled kernels, or None (see :func:`status`); compiled on first call. A fallback
    other than the user's own switch is warned once."""
    global _LIB, _TRIED, _REASON
    if _TRIED:  # decided once; no lock on the hot path
        return _LIB
    with _LOCK:
        if not _TRIED:
            _TRIED = True
            try:
                _LIB = _compile()
            except OSError as exc:
                _LIB, _REASON = None, f"could not load: {exc}"
            if _LIB is None and not os.environ.get(DISABLE_ENV):
                warnings.warn(
                    f"snn-deploy native kernels not used ({_REASON}); the emulator runs its "
                    "torch paths (same results, slower)",
                    RuntimeWarning,
                    stacklevel=2,
                )
    return _LIB


def status() -> tuple[str, str | None]:
    """``("built", None)`` or ``("fallback", reason)``."""
    return ("built", None) if library() is not None else ("fallback", _REASON)


def available() -> bool:
    return library() is not None


def _ptr(t: torch.Tensor | None) -> int | None:
    return None if t is None else t.data_ptr()


def _check(t: torch.Tensor, dtype: torch.dtype, n: int, name: str) -> None:
    if t.dtype != dtype or t.device.type != "cpu" or t.numel() != n or not _dense(t):
        raise ValueError(f"native kernel: {name} must be a dense CPU {dtype} tensor of {n}")


def _dense(t: torch.Tensor) -> bool:
    return t.is_contiguous() or t.is_contiguous(memory_format=torch.channels_last)


def current_mode(keep_u: torch.Tensor) -> int:
    """The kernel's current decay: 1 when ``u`` forgets everything (all ``keep_u`` 0), 2 when
    it keeps everything (all 1), 0 otherwise."""
    if not bool(keep_u.any()):
        return 1
    return 2 if bool((keep_u == 1).all()) else 0


def uniform_decays(keep_u: torch.Tensor, keep_v: torch.Tensor) -> bool:
    """Whether every channel has the same decays (the kernel then runs one flat loop)."""
    return bool((keep_u == keep_u[0]).all()) and bool((keep_v == keep_v[0]).all())


def lif_step(
    a_in: torch.Tensor | None,
    wrap24: bool,
    u: torch.Tensor,
    v: torch.Tensor,
    keep_u: torch.Tensor,
    keep_v: torch.Tensor,
    bias: torch.Tensor,
    vth_eff: int,
    reset: bool,
    spikes: torch.Tensor,
    masks: torch.Tensor | None = None,
    u_mode: int | None = None,
    uniform: bool | None = None,
) -> None:
    """In place on ``u``, ``v`` (int32) and ``spikes`` (float32), all dense in the same memory
    order, and, if given, ``masks`` (int64, ceil(channels / 64) words per row: the spiking
    channels, for :func:`sparse_conv`). ``keep_u``: float64 ``(4096 - (du + 1)) / 4096``,
    ``keep_v``: int32 ``4096 - dv``, per index of the fastest axis of that order (Lava's last
    axis); ``bias``: int32 effective bias of one frame or of all frames, in that order too;
    ``vth_eff``: ``vth << 6``; ``u_mode``, ``uniform``: :func:`current_mode` and
    :func:`uniform_decays` (computed when None)."""
    n, channels = u.numel(), keep_u.numel()
    _check(u, torch.int32, n, "u")
    if v.shape != u.shape or v.dtype != torch.int32 or spikes.numel() != n or n % channels:
        raise ValueError("native kernel: v, spikes must match u, in whole rows of channels")
    kind = 0 if a_in is None else {torch.int32: 1, torch.float32: 2}[a_in.dtype]
    if a_in is not None and a_in.numel() != n:
        raise ValueError("native kernel: a_in must match u")
    # v is within 24 bits, so a threshold outside int32 decides every comparison the same way
    vth = max(min(int(vth_eff), 2**31 - 1), -(2**31))
    if reset:  # LIFReset: u = v = 0 before the dynamics
        u.zero_()
        v.zero_()
    if u_mode is None:
        u_mode = current_mode(keep_u)
    if uniform is None:
        uniform = uniform_decays(keep_u, keep_v)
    rows = n // channels
    lib = library()
    ptrs = (u.data_ptr(), v.data_ptr(), keep_u.data_ptr(), keep_v.data_ptr(), bias.data_ptr())

    def rows_range(r0: int, r1: int) -> None:
        lib.lif_step(r0, r1, channels, kind, _ptr(a_in), int(wrap24), ptrs[0], ptrs[1], u_mode,
                     int(uniform), ptrs[2], ptrs[3], ptrs[4], bias.numel(), vth,
                     spikes.data_ptr(), _ptr(masks))  # fmt: skip

    _parallel(rows_range, rows, n)


_POOL: ThreadPoolExecutor | None = None
_POOL_SIZE = 0


def _pool(workers: int) -> ThreadPoolExecutor:
    """One long-lived pool for the kernels' helper threads (starting threads per call cost
    about a third of a short single-stream run)."""
    global _POOL, _POOL_SIZE
    with _LOCK:
        if _POOL is None or _POOL_SIZE != workers:
            if _POOL is not None:
                _POOL.shutdown(wait=False)
            _POOL = ThreadPoolExecutor(workers, thread_name_prefix="snn-kernel")
            _POOL_SIZE = workers
        return _POOL


def _parallel(fn, count: int, work: int) -> None:
    """``fn(start, stop)`` over ``range(count)`` in torch.get_num_threads() chunks (threads: the
    kernels run without the GIL; the calling thread takes the first chunk), or in one call
    when the work is small."""
    threads = min(torch.get_num_threads(), count)
    if threads <= 1 or work < PARALLEL_MIN_WORK:
        fn(0, count)
        return
    bounds = [count * j // threads for j in range(threads + 1)]
    pool = _pool(threads - 1)
    futures = [pool.submit(fn, a, b) for a, b in zip(bounds[1:-1], bounds[2:], strict=True)]
    try:
        fn(bounds[0], bounds[1])
    finally:
        for future in futures:
            future.result()


def zero(t: torch.Tensor) -> None:
    """Zero a dense CPU tensor in this thread (no OpenMP region, see layers.Neurons.reset)."""
    if t.device.type != "cpu" or not _dense(t):
        raise ValueError("native zero: a dense CPU tensor")
    ctypes.memset(t.data_ptr(), 0, t.numel() * t.element_size())


def mask_words(channels: int) -> int:
    return (channels + 63) // 64


def sparse_conv(
    x: torch.Tensor,
    rows: torch.Tensor,
    table: torch.Tensor,
    pixels_out: int,
    out: torch.Tensor,
    masks: torch.Tensor | None = None,
    binary: bool = False,
) -> None:
    """``out`` (frames, pixels_out, c_out) int32 = the convolution of the float32 inputs ``x``
    (frames, pixels_in, c_in), adding the weights of nonzero inputs only; ``rows``
    (pixels_in, taps) int32: the output pixel each tap of an input pixel lands on, or -1;
    ``table`` (c_in, taps, c_out) int32. ``masks``: the input's spike masks from
    :func:`lif_step`, if it made them; ``binary``: every nonzero input is 1 (spikes). Exact
    while every sum stays within int32."""
    frames, pixels_in, c_in = x.shape
    taps, c_out = rows.shape[1], table.shape[2]
    checks = ((x, torch.float32), (rows, torch.int32), (table, torch.int32), (out, torch.int32))
    for t, dtype in checks:
        if t.dtype != dtype or not t.is_contiguous():
            raise ValueError("native sparse_conv: contiguous float32 input and int32 tables")
    if out.numel() != frames * pixels_out * c_out or rows.shape[0] != pixels_in:
        raise ValueError("native sparse_conv: output or row table does not match the input")
    ready = masks is not None
    if masks is None:
        masks = torch.empty(frames * pixels_in * mask_words(c_in), dtype=torch.int64)
    elif masks.numel() != frames * pixels_in * mask_words(c_in):
        raise ValueError("native sparse_conv: masks do not match the input")
    lib = library()

    def frames_range(f0: int, f1: int) -> None:
        lib.sparse_conv(f0, f1, pixels_in, c_in, x.data_ptr(), pixels_out, taps, rows.data_ptr(),
                        table.data_ptr(), c_out, out.data_ptr(), masks.data_ptr(), int(ready),
                        int(binary))  # fmt: skip

    _parallel(frames_range, frames, frames * pixels_in * c_in)


def masks_time_last(x: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
    """Spike masks (frames, T, pixels, words) int64 of a time-last uint8 array x (frames,
    pixels, channels, T) (nonzero = spike): Lava-order input spikes without a transpose.
    ``out``: a buffer of that shape to fill."""
    frames, pixels, channels, steps = x.shape
    if x.dtype != torch.uint8 or not x.is_contiguous():
        raise ValueError("native masks_time_last: a contiguous uint8 array")
    shape = (frames, steps, pixels, mask_words(channels))
    if out is None:
        out = torch.empty(shape, dtype=torch.int64)
    elif tuple(out.shape) != shape or out.dtype != torch.int64 or not out.is_contiguous():
        raise ValueError("native masks_time_last: out does not fit")
    lib = library()

    def frames_range(f0: int, f1: int) -> None:
        lib.masks_time_last(f0, f1, pixels, channels, steps, x.data_ptr(), out.data_ptr())

    _parallel(frames_range, frames, x.numel())
    return out


def values_time_last(x: torch.Tensor, masks: torch.Tensor, values: torch.Tensor) -> None:
    """Fill ``masks`` (frames, T, pixels, words) int64 and ``values`` (frames, T, pixels,
    channels) int32 from a time-last int32 array x (frames, pixels, channels, T): graded
    Lava-order input in the layer-major layouts, in one pass (a torch transpose of a time-last
    array is slow)."""
    frames, pixels, channels, steps = x.shape
    if x.dtype != torch.int32 or not x.is_contiguous() or x.device.type != "cpu":
        raise ValueError("native values_time_last: a contiguous int32 CPU array")
    _check(masks, torch.int64, frames * steps * pixels * mask_words(channels), "masks")
    _check(values, torch.int32, frames * steps * pixels * channels, "values")
    lib = library()

    def pixels_range(p0: int, p1: int) -> None:
        lib.values_time_last(p0, p1, frames, pixels, channels, steps, x.data_ptr(),
                             masks.data_ptr(), values.data_ptr())  # fmt: skip

    _parallel(pixels_range, pixels, x.numel())


def masks_i32(x: torch.Tensor) -> torch.Tensor:
    """Spike masks (..., words) int64 of the nonzero entries of an int32 array (..., channels)."""
    if x.dtype != torch.int32 or not x.is_contiguous():
        raise ValueError("native masks_i32: a contiguous int32 array")
    channels = x.shape[-1]
    rows = x.numel() // max(channels, 1)
    out = torch.empty((*x.shape[:-1], mask_words(channels)), dtype=torch.int64)
    library().masks_i32(0, rows, channels, x.data_ptr(), out.data_ptr())
    return out


def masks_unpack(masks: torch.Tensor, channels: int) -> torch.Tensor:
    """(..., words) int64 spike masks -> (..., channels) bool."""
    if masks.dtype != torch.int64 or not masks.is_contiguous() or masks.device.type != "cpu":
        raise ValueError("native masks_unpack: contiguous int64 CPU masks")
    out = torch.empty((*masks.shape[:-1], channels), dtype=torch.uint8)
    rows = masks.numel() // max(masks.shape[-1], 1)
    library().masks_unpack(rows, channels, masks.data_ptr(), out.data_ptr())
    return out.view(torch.bool)


def conv_lif_run(args: ConvLifArgs, items: int, scratch_neurons: int) -> None:
    """Run ``conv_lif_run`` over its ``items`` (frame, tile) pairs, split over
    torch.get_num_threads() threads, each with its own ``scratch_neurons`` int32 buffer. Every
    tensor the addresses in ``args`` point at must stay alive during the call (the caller's).
    Tiles start at pixel boundaries (kernel's per-neuron decay table)."""
    lib = library()
    ref = ctypes.byref(args)

    def items_range(i0: int, i1: int) -> None:
        n = max(scratch_neurons, 1)
        acc, kv = torch.empty(n, dtype=torch.int32), torch.empty(n, dtype=torch.int32)
        sb, ku = torch.empty(n, dtype=torch.int8), torch.empty(n, dtype=torch.float64)
        lib.conv_lif_run(ref, i0, i1, acc.data_ptr(), sb.data_ptr(), kv.data_ptr(),
                         ku.data_ptr())  # fmt: skip

    _parallel(items_range, items, items * scratch_neurons * max(args.T, 1))


def conv_lif_tracked(
    args: ConvLifArgs,
    items: int,
    acc: torch.Tensor,
    flags: torch.Tensor,
    bg_in: torch.Tensor,
    bg_out: torch.Tensor,
    work: int,
) -> None:
    """Run ``conv_lif_tracked`` over its ``items`` (frame, part) pairs, split over
    torch.get_num_threads() threads (parts own disjoint output rows). ``acc`` int32, zero, one
    per neuron (left zero); ``flags`` uint8, one per output pixel; ``bg_in`` / ``bg_out`` int32
    (frames, 2, c_out). ``work``: the neuron-steps the call may take (for the thread split)."""
    lib = library()
    ref = ctypes.byref(args)
    _check(acc, torch.int32, args.frames * args.pixels_out * args.c_out, "acc")
    _check(flags, torch.uint8, args.frames * args.pixels_out, "flags")
    for t, name in ((bg_in, "bg_in"), (bg_out, "bg_out")):
        _check(t, torch.int32, args.frames * 2 * args.c_out, name)
    ptrs = (acc.data_ptr(), flags.data_ptr(), bg_in.data_ptr(), bg_out.data_ptr())

    def items_range(i0: int, i1: int) -> None:
        lib.conv_lif_tracked(ref, i0, i1, *ptrs)

    _parallel(items_range, items, work)


SDNN_PROCESSES = {"delta": 0, "sigma": 1, "sigma_delta": 2}


def _check_i32(t: torch.Tensor | None, n: int, name: str) -> None:
    if t is not None:
        _check(t, torch.int32, n, name)
        if not t.is_contiguous():
            raise ValueError(f"native kernel: {name} must be C-contiguous")


class SdnnNeurons:
    """kernels.h's ``sdnn_run`` bound to one sigma-delta layer: its state ``(sigma, act,
    residue)`` (frames, *shape) int32 (updated in place by every call), ``bias`` (*shape) or
    (frames, *shape) and ``vth`` as the process scales them, checked once here so that a call
    per step costs little more than the kernel."""

    def __init__(self, process: str, e: int, state_exp: int, state, bias: torch.Tensor,
                 vth: int):  # fmt: skip
        sigma, act, residue = state
        if sigma.dim() < 2:
            raise ValueError("native sdnn_run: state of shape (frames, *shape)")
        self.n_all = n_all = sigma.numel()
        self.frames = sigma.shape[0]
        self.n = math.prod(sigma.shape[1:])
        for t, name in ((sigma, "sigma"), (act, "act"), (residue, "residue")):
            _check_i32(t, n_all, name)
        if bias.numel() not in (self.n, n_all):
            raise ValueError("native sdnn_run: bias of one frame or of every frame")
        _check_i32(bias, bias.numel(), "bias")
        if not (0 <= e < 32 and 0 <= state_exp < 32):
            raise ValueError("native sdnn_run: exponents outside [0, 32)")
        self.state, self.bias = state, bias  # kept alive: the kernel holds their addresses
        self.lib = library()
        self.fixed = (self.frames, self.n, SDNN_PROCESSES[process], e, state_exp)
        self.ptrs = (sigma.data_ptr(), act.data_ptr(), residue.data_ptr(), bias.data_ptr(),
                     bias.numel() // self.n, int(vth))  # fmt: skip

    def __call__(self, a0, a_rest, s_out: torch.Tensor, rec=(None, None, None)) -> int:
        """``T = s_out.shape[0]`` steps; the messages into ``s_out`` (T, frames, *shape) int32;
        ``a0`` (frames, *shape) the input of the first step, ``a_rest`` (>= T - 1, frames,
        *shape) those of the next (None: zero input); ``rec``: None or (T, frames, *shape)
        int32 for each state variable after each step. Returns max |message|."""
        steps, n_all = s_out.shape[0], self.n_all
        for t, count in ((s_out, steps * n_all), (a0, n_all), *((r, steps * n_all) for r in rec)):
            if t is not None and (t.dtype != torch.int32 or t.numel() != count
                                  or not t.is_contiguous()):  # fmt: skip
                raise ValueError("native sdnn_run: a0, s_out, rec must be contiguous int32")
        if a_rest is not None and (a_rest.dtype != torch.int32 or not a_rest.is_contiguous()
                                   or a_rest.numel() < (steps - 1) * n_all):  # fmt: skip
            raise ValueError("native sdnn_run: a_rest must hold T - 1 contiguous int32 steps")
        head = (steps, *self.fixed, _ptr(a0), _ptr(a_rest), *self.ptrs[:3])
        tail = (*self.ptrs[3:], s_out.data_ptr(), *(_ptr(r) for r in rec))
        extremes: list = []  # one (min, max) per call (list.append is atomic)

        def frames_range(f0: int, f1: int) -> None:
            minmax = (ctypes.c_int32 * 2)()
            self.lib.sdnn_run(f0, f1, *head, *tail, minmax)
            extremes.append(minmax)

        _parallel(frames_range, self.frames, steps * n_all)
        return max(max(-m[0], m[1]) for m in extremes)


def compact_taps(rows: torch.Tensor, c_out: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``(starts, pairs)`` of :func:`sparse_conv_i32` from ``rows`` (pixels_in, taps), the
    output pixel of each tap or -1: every input pixel's landing taps as (output offset, table
    offset) pairs."""
    r = rows.long()
    pixel, tap = torch.nonzero(r >= 0, as_tuple=True)  # row-major: by pixel, then tap
    counts = torch.bincount(pixel, minlength=r.shape[0])
    starts = torch.zeros(r.shape[0] + 1, dtype=torch.int64)
    starts[1:] = torch.cumsum(counts, 0)
    pairs = torch.stack((r[pixel, tap] * c_out, tap * c_out), 1)
    if pairs.numel() and int(pairs.max()) >= 2**31:
        raise ValueError("native sparse_conv_i32: a layer too large for int32 offsets")
    return starts.to(torch.int32).contiguous(), pairs.to(torch.int32).contiguous()


def pair_table(table: torch.Tensor) -> torch.Tensor | None:
    """The int16 form of a (c_in, taps, c_out) int32 table for :func:`sparse_conv_i32`
    (channels 2j, 2j + 1 interleaved: (c_in / 2, taps, c_out, 2)), or None where the kernel has
    no use for it (odd or few input channels, c_out not 32 or 64) or a weight leaves int16."""
    c_in, _, c_out = table.shape
    if c_in % 2 or c_in < 16 or c_out not in (32, 64):
        return None
    if table.numel() and int(table.abs().max()) >= 2**15:
        return None
    pairs = table.reshape(c_in // 2, 2, *table.shape[1:]).permute(0, 2, 3, 1)
    return pairs.to(torch.int16).contiguous()


def sparse_conv_i32(
    x: torch.Tensor,
    taps: tuple[torch.Tensor, torch.Tensor],
    table: torch.Tensor,
    pixels_out: int,
    binary: bool,
    post: int,
    weight_exp: int = 0,
    out: torch.Tensor | None = None,
    table16: torch.Tensor | None = None,
) -> torch.Tensor:
    """(frames, pixels_out, c_out) int32: kernels.h's ``sparse_conv_i32`` of the int32 inputs
    ``x`` (frames, pixels_in, c_in); ``taps``: :func:`compact_taps`; ``table`` (c_in, taps,
    c_out) int32; ``post`` 0 none, 1 Lava Conv's 24-bit wrap, 2 Lava Dense's shift by
    ``weight_exp``; ``out``: a buffer to write (its shape); ``table16``: :func:`pair_table`,
    given only where every |input| < 2**15. The caller proves every sum within int32."""
    frames, pixels_in, c_in = x.shape
    starts, pairs = taps
    n_taps, c_out = table.shape[1], table.shape[2]
    for t in (x, starts, pairs, table):
        if t.dtype != torch.int32 or not t.is_contiguous() or t.device.type != "cpu":
            raise ValueError("native sparse_conv_i32: contiguous int32 CPU tensors")
    if starts.numel() != pixels_in + 1 or table.shape[0] != c_in:
        raise ValueError("native sparse_conv_i32: tables do not match the input")
    if pixels_in * c_in >= 2**31 or table.numel() >= 2**31:  # the kernel's int32 offsets
        raise ValueError("native sparse_conv_i32: a layer too large for the kernel")
    if not -32 < weight_exp < 32:
        raise ValueError("native sparse_conv_i32: weight_exp outside (-32, 32)")
    if table16 is not None and (table16.dtype != torch.int16 or not table16.is_contiguous()
                                or table16.numel() != table.numel()):  # fmt: skip
        raise ValueError("native sparse_conv_i32: table16 must be pair_table(table)")
    shape = (frames, pixels_out, c_out)
    if out is None:
        out = torch.empty(shape, dtype=torch.int32)
    elif out.dtype != torch.int32 or out.numel() != frames * pixels_out * c_out:
        raise ValueError("native sparse_conv_i32: out does not fit")
    out = out.view(shape)
    lib = library()

    def frames_range(f0: int, f1: int) -> None:
        lib.sparse_conv_i32(f0, f1, pixels_in, c_in, x.data_ptr(), pixels_out, n_taps,
                            starts.data_ptr(), pairs.data_ptr(), table.data_ptr(),
                            _ptr(table16), c_out, out.data_ptr(), int(binary), post,
                            weight_exp)  # fmt: skip

    _parallel(frames_range, frames, frames * pixels_in * c_in)
    return out


class DelayDense:
    """kernels.h's ``delay_dense_step`` bound to one synapse: ``weight_t`` (n_in, n_out)
    int32, ``row_delay`` (n_out,) int64, ``buffer`` (frames, n_out, slots) int32 (updated in
    place), checked once."""

    def __init__(self, weight_t: torch.Tensor, row_delay: torch.Tensor, weight_exp: int,
                 buffer: torch.Tensor):  # fmt: skip
        self.n_in, self.n_out = weight_t.shape
        self.frames, _, self.slots = buffer.shape
        _check_i32(weight_t, self.n_in * self.n_out, "weight_t")
        _check_i32(buffer, buffer.numel(), "buffer")
        _check(row_delay, torch.int64, self.n_out, "row_delay")
        if buffer.shape[1] != self.n_out or not -32 < weight_exp < 32:
            raise ValueError("native delay_dense_step: shapes or weight_exp do not fit")
        self.keep = (weight_t, row_delay, buffer)  # the kernel holds their addresses
        self.weight_exp = weight_exp
        self.lib = library()

    def __call__(self, x: torch.Tensor, binary: bool, slot: int) -> torch.Tensor:
        """Send slot ``slot`` and take ``x`` (frames, n_in) int32 (``binary``: every nonzero
        is 1); returns the message sent, (frames, n_out) int32."""
        if x.dtype != torch.int32 or x.numel() != self.frames * self.n_in or not x.is_contiguous():
            raise ValueError("native delay_dense_step: x must be contiguous int32 (frames, n_in)")
        weight_t, row_delay, buffer = self.keep
        sent = torch.empty((self.frames, self.n_out), dtype=torch.int32)
        args = (
            self.n_in,
            self.n_out,
            self.slots,
            x.data_ptr(),
            int(binary),
            weight_t.data_ptr(),
            row_delay.data_ptr(),
            slot,
            self.weight_exp,
            buffer.data_ptr(),
            sent.data_ptr(),
        )

        def frames_range(f0: int, f1: int) -> None:
            acc = (ctypes.c_int64 * max(self.n_out, 1))()
            self.lib.delay_dense_step(f0, f1, *args, acc)

        _parallel(frames_range, self.frames, self.frames * self.n_in * self.n_out)
        return sent
