"""Fused CPU kernels in C for the emulator's two hot loops, built with the system C compiler.

- ``lif_step``: one pass over a layer's neurons doing Lava's fixed-point LIF step exactly as
  :func:`snn_deploy.emulator.cuba.cuba_step` (int32 state, int64 products, every wrap), from
  this step's ``a_in`` (int32 or exact float32, optionally still to be wrapped to 24 bits as
  Lava's Conv does), writing the spikes as float32 0/1 (the next convolution's input).
- ``sparse_conv``: the event-driven convolution: every output pixel adds the weight rows of the
  nonzero inputs under its kernel only (found through per-pixel bit masks of the active
  channels); int32 accumulation, exact while every sum stays in int32.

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

/* Bit c % 64 of word c / 64 of row r: whether x[r][c] is nonzero (what sparse_conv skips by). */
static void spike_masks(int64_t rows, int64_t channels, const float *restrict x,
                        uint64_t *restrict masks) {
    const int64_t words = (channels + 63) / 64;
    for (int64_t r = 0; r < rows; r++) {
        const float *restrict xr = x + r * channels;
        for (int64_t w = 0; w < words; w++) {
            uint64_t m = 0;
            const int64_t hi = (w + 1) * 64 < channels ? (w + 1) * 64 : channels;
            for (int64_t c = w * 64; c < hi; c++) m |= (uint64_t)(xr[c] != 0.0f) << (c - w * 64);
            masks[r * words + w] = m;
        }
    }
}

/* Lava's LIF step of one neuron from its input ain (an int32 value). */
#define LIF_BODY(AIN)                                                                          \
    {                                                                                          \
        int32_t ain = (AIN);                                                                   \
        ain = do_wrap24 ? wrap24(ain) : ain;                                                   \
        int32_t act = (int32_t)((uint32_t)ain << 6);                                           \
        int32_t x = add32(decay(u[i], keep_u[c]), act);                                        \
        int32_t un = x > 0x800000 ? x - 0x1000000 : (x <= -0x800000 ? x + 0x1000000 : x);     \
        int32_t y = add32(add32(decay(v[i], keep_v[c]), un), b[c]);                            \
        y = y > 0x7FFFFF ? 0x7FFFFF : (y < -0x7FFFFF ? -0x7FFFFF : y);                        \
        int32_t s = y > vth;                                                                   \
        u[i] = un;                                                                             \
        v[i] = s ? 0 : y;                                                                      \
        spikes[i] = (float)s;                                                                  \
    }

#define LIF_LOOP(AIN)                                                                          \
    _Pragma("omp parallel for num_threads(nthreads) if(rows * channels > 65536 && nthreads > 1)") \
    for (int64_t r = 0; r < rows; r++) {                                                       \
        const int64_t base = r * channels;                                                     \
        const int32_t *restrict b = bias + (base % bias_len);                                  \
        for (int64_t c = 0; c < channels; c++) {                                               \
            const int64_t i = base + c;                                                        \
            LIF_BODY(AIN)                                                                      \
        }                                                                                      \
    }

/* One LIF step of n = rows * channels neurons (channels: the fastest axis, Lava's last).
   a_kind: 0 no input, 1 int32, 2 float32 (exact integers). keep_u[c] = (4096 - (du + 1)) / 4096
   and keep_v[c] = (4096 - dv) / 4096 as doubles; bias: Lava's effective bias (int16 << 6), one
   or more frames of bias_len values (a multiple of channels), repeated over the rows. A reset
   (u = v = 0 first) is done by the caller. */
void lif_step(int64_t rows, int64_t channels, int a_kind, const void *a, int do_wrap24,
              int32_t *restrict u, int32_t *restrict v,
              const double *restrict keep_u, const double *restrict keep_v,
              const int32_t *restrict bias, int64_t bias_len, int32_t vth,
              float *restrict spikes, uint64_t *restrict masks, int nthreads) {
    const int32_t *restrict ai = (const int32_t *)a;
    const float *restrict af = (const float *)a;
    if (a_kind == 1) {
        LIF_LOOP(ai[i])
    } else if (a_kind == 2) {
        LIF_LOOP((int32_t)af[i])
    } else {
        LIF_LOOP(0)
    }
    if (masks) spike_masks(rows, channels, spikes, masks);
}

/* Event-driven conv, channels-last, output-stationary. in [frames][pixels_in][c_in] float32
   (exact integers); src[pixels_out][taps] the input pixel under each tap of each output pixel,
   or -1; table[c_in][taps][c_out] int32; out [frames][pixels_out][c_out] int32 (overwritten).
   masks: the nonzero channels of every input pixel in 64-bit words (computed first unless
   masks_ready), so the work per output pixel is proportional to the events under its kernel
   (the SynOps). */
void sparse_conv(int64_t frames, int64_t pixels_in, int64_t c_in, const float *restrict in,
                 int64_t pixels_out, int64_t taps, const int32_t *restrict src,
                 const int32_t *restrict table, int64_t c_out, int32_t *restrict out,
                 uint64_t *restrict masks, int masks_ready, int nthreads) {
    const int64_t words = (c_in + 63) / 64;
    if (!masks_ready) spike_masks(frames * pixels_in, c_in, in, masks);
    const int64_t n_out = frames * pixels_out;
    #pragma omp parallel for num_threads(nthreads) if(n_out * c_out > 65536 && nthreads > 1)
    for (int64_t q = 0; q < n_out; q++) {
        const int64_t b = q / pixels_out, qo = q - b * pixels_out;
        int32_t *restrict acc = out + q * c_out;
        for (int64_t k = 0; k < c_out; k++) acc[k] = 0;
        for (int64_t t = 0; t < taps; t++) {
            const int32_t p = src[qo * taps + t];
            if (p < 0) continue;
            const int64_t pin = b * pixels_in + p;
            for (int64_t w = 0; w < words; w++) {
                uint64_t m = masks[pin * words + w];
                while (m) {
                    const int64_t c = w * 64 + __builtin_ctzll(m);
                    m &= m - 1;
                    const int32_t s = (int32_t)in[pin * c_in + c];
                    const int32_t *restrict wt = table + (c * taps + t) * c_out;
                    if (s == 1) {
                        for (int64_t k = 0; k < c_out; k++) acc[k] += wt[k];
                    } else {
                        for (int64_t k = 0; k < c_out; k++) acc[k] += s * wt[k];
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
                                ctypes.c_int32, f32p, ctypes.c_void_p, ctypes.c_int]  # fmt: skip
    handle.sparse_conv.restype = None
    handle.sparse_conv.argtypes = [i64, i64, i64, f32p, i64, i64, i32p, i32p, i64, i32p,
                                   ctypes.c_void_p, ctypes.c_int, ctypes.c_int]  # fmt: skip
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
    masks: torch.Tensor | None = None,
) -> None:
    """In place on ``u``, ``v`` (int32) and ``spikes`` (float32), all dense in the same memory
    order, and, if given, ``masks`` (int64, ceil(channels / 64) words per row: the spiking
    channels, for :func:`sparse_conv`). ``keep_u`` / ``keep_v``: float64 decay factors
    (``keep / 4096``) per index of the fastest axis of that order (Lava's last axis); ``bias``:
    int32 effective bias of one frame or of all frames, in that order too; ``vth_eff``:
    ``vth << 6``."""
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
    if reset:  # LIFReset: u = v = 0 before the dynamics
        u.zero_()
        v.zero_()
    library().lif_step(n // channels, channels, kind, _ptr(a_in), int(wrap24), u.data_ptr(),
                       v.data_ptr(), keep_u.data_ptr(), keep_v.data_ptr(), bias.data_ptr(),
                       bias.numel(), vth, spikes.data_ptr(), _ptr(masks),
                       torch.get_num_threads())  # fmt: skip


def mask_words(channels: int) -> int:
    return (channels + 63) // 64


def sparse_conv(
    x: torch.Tensor,
    src: torch.Tensor,
    table: torch.Tensor,
    out: torch.Tensor,
    masks: torch.Tensor | None = None,
) -> None:
    """``out`` (frames, pixels_out, c_out) int32 = the convolution of the float32 inputs ``x``
    (frames, pixels_in, c_in), adding only the weights of nonzero inputs; ``src``
    (pixels_out, taps) int32 input pixel of each tap or -1, ``table`` (c_in, taps, c_out) int32.
    ``masks``: the input's spike masks from :func:`lif_step`, if it made them. Exact while every
    sum stays within int32."""
    frames, pixels_in, c_in = x.shape
    pixels_out, taps = src.shape
    c_out = table.shape[2]
    for t, dtype in (
        (x, torch.float32),
        (src, torch.int32),
        (table, torch.int32),
        (out, torch.int32),
    ):
        if t.dtype != dtype or not t.is_contiguous():
            raise ValueError("native sparse_conv: contiguous float32 input and int32 tables")
    ready = masks is not None
    if masks is None:
        masks = torch.empty(frames * pixels_in * mask_words(c_in), dtype=torch.int64)
    elif masks.numel() != frames * pixels_in * mask_words(c_in):
        raise ValueError("native sparse_conv: masks do not match the input")
    library().sparse_conv(frames, pixels_in, c_in, x.data_ptr(), pixels_out, taps,
                          src.data_ptr(), table.data_ptr(), c_out, out.data_ptr(),
                          masks.data_ptr(), int(ready), torch.get_num_threads())  # fmt: skip
