"""Fused CPU kernels in C for the emulator's two hot loops, built with the system C compiler.

- ``lif_step``: one pass over a layer's neurons doing Lava's fixed-point LIF step exactly as
  :func:`snn_deploy.emulator.cuba.cuba_step` (int32 state, int64 products, every wrap), from
  this step's ``a_in`` (int32 or exact float32, optionally still to be wrapped to 24 bits as
  Lava's Conv does), writing the spikes as float32 0/1 (the next convolution's input).
- ``scatter_conv``: the event-driven convolution: for every nonzero input, add its weight rows
  into the channels-last output (int32 accumulation, exact while every sum stays in int32).

The C source below is compiled once per process into a temporary directory (``cc -O3``, with
OpenMP where the compiler has it) and loaded with ctypes; no Python headers or torch headers
are needed. Without a working compiler ``available()`` is False and the emulator uses its pure
torch paths, which give the same integers (the tests hold them to each other).
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import tempfile
import threading

import torch

SOURCE = r"""
#include <stdint.h>
#include <string.h>

/* Lava's numpy int32 arithmetic wraps: do it in uint32, which C defines modulo 2^32. */
static inline int32_t add32(int32_t a, int32_t b) { return (int32_t)((uint32_t)a + (uint32_t)b); }
/* sign(p) * (|p| >> 12) of p = x * keep: exact in double (|p| < 2^44), the result fits int32 */
static inline int32_t decay(int32_t x, double keep) { return (int32_t)((double)x * keep); }
static inline int32_t wrap24(int32_t x) {
    /* Lava's signed_clamp(x, 24) = ((x + 2^23) mod 2^24) - 2^23 */
    return (int32_t)(((uint32_t)x + 0x800000u) & 0xFFFFFFu) - 0x800000;
}

/* One LIF step of n = rows * channels neurons (channels: the fastest axis, Lava's last).
   a_kind: 0 no input, 1 int32, 2 float32 (exact integers). keep_u[c] = (4096 - (du + 1)) / 4096
   and keep_v[c] = (4096 - dv) / 4096 as doubles; bias: Lava's effective bias (int16 << 6), one
   or more frames of bias_len values (a multiple of channels), repeated over the rows. */
void lif_step(int64_t rows, int64_t channels, int a_kind, const void *a, int do_wrap24,
              int32_t *restrict u, int32_t *restrict v,
              const double *restrict keep_u, const double *restrict keep_v,
              const int32_t *restrict bias, int64_t bias_len, int32_t vth,
              int do_reset, float *restrict spikes, int nthreads) {
    const int32_t *ai = (const int32_t *)a;
    const float *af = (const float *)a;
    #pragma omp parallel for num_threads(nthreads) if(rows * channels > 65536 && nthreads > 1)
    for (int64_t r = 0; r < rows; r++) {
        const int64_t base = r * channels;
        const int32_t *restrict b = bias + (base % bias_len);
        for (int64_t c = 0; c < channels; c++) {
            const int64_t i = base + c;
            int32_t ui = do_reset ? 0 : u[i];
            int32_t vi = do_reset ? 0 : v[i];
            int32_t ain = a_kind == 1 ? ai[i] : (a_kind == 2 ? (int32_t)af[i] : 0);
            if (do_wrap24) ain = wrap24(ain);
            int32_t act = (int32_t)((uint32_t)ain << 6);
            int32_t x = add32(decay(ui, keep_u[c]), act);
            int32_t un = x > 0x800000 ? x - 0x1000000 : (x <= -0x800000 ? x + 0x1000000 : x);
            int32_t y = add32(add32(decay(vi, keep_v[c]), un), b[c]);
            y = y > 0x7FFFFF ? 0x7FFFFF : (y < -0x7FFFFF ? -0x7FFFFF : y);
            int s = y > vth;
            u[i] = un;
            v[i] = s ? 0 : y;
            spikes[i] = s ? 1.0f : 0.0f;
        }
    }
}

/* Event-driven conv, channels-last: in [frames][pixels_in][c_in] (float32 exact integers),
   rows[pixels_in][taps] output row of each tap or -1, table[c_in][taps][c_out] int32,
   out [frames][rows_out][c_out] int32 (overwritten). */
void scatter_conv(int64_t frames, int64_t pixels_in, int64_t c_in, const float *restrict in,
                  int64_t taps, const int32_t *restrict rows, const int32_t *restrict table,
                  int64_t c_out, int64_t rows_out, int32_t *restrict out, int nthreads) {
    #pragma omp parallel for num_threads(nthreads) if(frames > 1 && nthreads > 1)
    for (int64_t b = 0; b < frames; b++) {
        int32_t *restrict o = out + b * rows_out * c_out;
        memset(o, 0, sizeof(int32_t) * rows_out * c_out);
        const float *restrict x = in + b * pixels_in * c_in;
        for (int64_t p = 0; p < pixels_in; p++) {
            const int32_t *restrict prow = rows + p * taps;
            for (int64_t c = 0; c < c_in; c++) {
                const float s = x[p * c_in + c];
                if (s == 0.0f) continue;
                const int32_t si = (int32_t)s;
                const int32_t *restrict wc = table + c * taps * c_out;
                for (int64_t t = 0; t < taps; t++) {
                    const int32_t r = prow[t];
                    if (r < 0) continue;
                    int32_t *restrict dst = o + (int64_t)r * c_out;
                    const int32_t *restrict w = wc + t * c_out;
                    if (si == 1) {
                        for (int64_t k = 0; k < c_out; k++) dst[k] += w[k];
                    } else {
                        for (int64_t k = 0; k < c_out; k++) dst[k] += si * w[k];
                    }
                }
            }
        }
    }
}
"""

_LOCK = threading.Lock()
_LIB: ctypes.CDLL | None = None
_TRIED = False

i64, i32p, f32p = ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p


def _compile() -> ctypes.CDLL | None:
    if os.environ.get("SNN_DEPLOY_NO_NATIVE"):
        return None
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        return None
    with tempfile.TemporaryDirectory(prefix="snn-deploy-native-") as tmp:
        src, lib = os.path.join(tmp, "kernels.c"), os.path.join(tmp, "kernels.so")
        with open(src, "w") as fh:
            fh.write(SOURCE)
        base = [cc, "-O3", "-shared", "-fPIC", src, "-o", lib]
        for flags in (["-march=native", "-fopenmp"], ["-fopenmp"], []):
            done = subprocess.run(base + flags, capture_output=True)
            if done.returncode == 0:
                break
        else:
            return None
        handle = ctypes.CDLL(lib)  # the mapping outlives the deleted file
    handle.lif_step.restype = None
    handle.lif_step.argtypes = [i64, i64, ctypes.c_int, ctypes.c_void_p, ctypes.c_int, i32p,
                                i32p, ctypes.c_void_p, ctypes.c_void_p, i32p, i64,
                                ctypes.c_int32, ctypes.c_int, f32p, ctypes.c_int]  # fmt: skip
    handle.scatter_conv.restype = None
    handle.scatter_conv.argtypes = [i64, i64, i64, f32p, i64, i32p, i32p, i64, i64, i32p,
                                    ctypes.c_int]  # fmt: skip
    return handle


def library() -> ctypes.CDLL | None:
    """The compiled kernels, or None where no C compiler works (compiled on first call)."""
    global _LIB, _TRIED
    with _LOCK:
        if not _TRIED:
            _TRIED = True
            try:
                _LIB = _compile()
            except OSError:
                _LIB = None
    return _LIB


def available() -> bool:
    return library() is not None


def _ptr(t: torch.Tensor | None) -> int | None:
    return None if t is None else t.data_ptr()


def _check(t: torch.Tensor, dtype: torch.dtype, n: int, name: str) -> None:
    if t.dtype != dtype or t.device.type != "cpu" or t.numel() != n or not _dense(t):
        raise ValueError(f"native kernel: {name} must be a dense CPU {dtype} tensor of {n}")


def _dense(t: torch.Tensor) -> bool:
    return t.is_contiguous() or t.is_contiguous(memory_format=torch.channels_last)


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
) -> None:
    """In place on ``u``, ``v`` (int32) and ``spikes`` (float32), all dense in the same memory
    order; ``keep_u`` / ``keep_v`` float64 decay factors (``keep / 4096``) per index of the
    fastest axis of that order (Lava's last axis); ``bias`` int32 effective bias of one frame or
    of all frames, in that order too; ``vth_eff`` = ``vth << 6``."""
    n, channels = u.numel(), keep_u.numel()
    _check(u, torch.int32, n, "u")
    _check(v, torch.int32, n, "v")
    _check(spikes, torch.float32, n, "spikes")
    if n % channels or bias.numel() % channels:
        raise ValueError("native kernel: state and bias must hold whole rows of channels")
    if a_in is None:
        kind = 0
    else:
        kind = {torch.int32: 1, torch.float32: 2}[a_in.dtype]
        _check(a_in, a_in.dtype, n, "a_in")
    # v is within 24 bits, so a threshold outside int32 decides every comparison the same way
    vth = max(min(int(vth_eff), 2**31 - 1), -(2**31))
    library().lif_step(n // channels, channels, kind, _ptr(a_in), int(wrap24), u.data_ptr(),
                       v.data_ptr(), keep_u.data_ptr(), keep_v.data_ptr(), bias.data_ptr(),
                       bias.numel(), vth, int(reset), spikes.data_ptr(),
                       torch.get_num_threads())  # fmt: skip


def scatter_conv(
    x: torch.Tensor,
    rows: torch.Tensor,
    table: torch.Tensor,
    rows_out: int,
    out: torch.Tensor,
) -> None:
    """``out`` (frames, rows_out, c_out) int32 = scatter of the nonzero float32 inputs ``x``
    (frames, pixels_in, c_in) through ``rows`` (pixels_in, taps) and ``table`` (c_in, taps,
    c_out); see the C source."""
    lib = library()
    frames, pixels_in, c_in = x.shape
    taps, c_out = rows.shape[1], table.shape[2]
    lib.scatter_conv(frames, pixels_in, c_in, x.data_ptr(), taps, rows.data_ptr(),
                     table.data_ptr(), c_out, rows_out, out.data_ptr(),
                     torch.get_num_threads())  # fmt: skip
