"""Fused CPU kernels in C for the emulator's two hot loops, built with the system C compiler.

- ``lif_step``: one pass over a layer's neurons doing Lava's fixed-point LIF step exactly as
  :func:`snn_deploy.emulator.cuba.cuba_step` (int32 state, int64 products, every wrap), from
  this step's ``a_in`` (int32 or exact float32, optionally still to be wrapped to 24 bits as
  Lava's Conv does), writing the spikes as float32 0/1 (the next convolution's input).
- ``sparse_conv``: the event-driven convolution: every nonzero input (found through per-pixel
  bit masks of the active channels, which ``lif_step`` can leave for the next layer) adds its
  weight rows to the outputs under its kernel; int32 accumulation, exact while every sum stays
  in int32.

The C source below is compiled once per process into a temporary directory (``cc -O3
-march=native``) and loaded with ctypes; no Python headers or torch headers are needed. Batched
steps are split over ``torch.get_num_threads()`` Python threads (ctypes releases the GIL).
Without a working compiler ``available()`` is False and the emulator uses its pure torch paths,
which give the same integers (the tests hold them to each other).
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor

import torch

PARALLEL_MIN_WORK = 1 << 18  # neurons / input elements below which one thread does the step

SOURCE = r"""
#include <stdint.h>
#include <string.h>
#ifdef __AVX2__
#include <immintrin.h>
#endif

/* Lava's numpy int32 arithmetic wraps: do it in uint32, which C defines modulo 2^32. */
static inline int32_t add32(int32_t a, int32_t b) { return (int32_t)((uint32_t)a + (uint32_t)b); }
/* Lava's decay sign(p) * (|p| >> 12), p = x * keep (keep <= 4096):
   - of u (any int32): exact in double (|p| < 2^44); the result fits int32;
   - of v (|v| < 2^23, Lava clips it): in int32, keep = 64 kh + kl, floor(|v| keep / 4096) =
     (|v| kh + (|v| kl >> 6)) >> 6 (nested floors of nonnegative integers). */
static inline int32_t decay_double(int32_t x, double keep) { return (int32_t)((double)x * keep); }
static inline int32_t decay_v(int32_t x, int32_t keep) {
    int32_t ax = x < 0 ? -x : x;
    int32_t q = (ax * (keep >> 6) + ((ax * (keep & 63)) >> 6)) >> 6;
    return x < 0 ? -q : q;
}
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
            const int64_t lo = w * 64, hi = (w + 1) * 64 < channels ? (w + 1) * 64 : channels;
            int64_t c = lo;
#ifdef __AVX2__
            const __m256 zero = _mm256_setzero_ps();
            for (; c + 8 <= hi; c += 8) {
                const __m256 nz = _mm256_cmp_ps(_mm256_loadu_ps(xr + c), zero, _CMP_NEQ_UQ);
                m |= (uint64_t)(uint32_t)_mm256_movemask_ps(nz) << (c - lo);
            }
#endif
            for (; c < hi; c++) m |= (uint64_t)(xr[c] != 0.0f) << (c - lo);
            masks[r * words + w] = m;
        }
    }
}

/* Lava's LIF step of neuron i (channel c) from its input AIN (an int32 value); UDEC is the
   decayed current. */
#define LIF_BODY(AIN, UDEC)                                                                    \
    {                                                                                          \
        int32_t ain = (AIN);                                                                   \
        ain = do_wrap24 ? wrap24(ain) : ain;                                                   \
        int32_t act = (int32_t)((uint32_t)ain << 6);                                           \
        int32_t x = add32((UDEC), act);                                                        \
        int32_t un = x > 0x800000 ? x - 0x1000000 : (x <= -0x800000 ? x + 0x1000000 : x);     \
        int32_t y = add32(add32(decay_v(v[i], keep_v[c]), un), b[c]);                          \
        y = y > 0x7FFFFF ? 0x7FFFFF : (y < -0x7FFFFF ? -0x7FFFFF : y);                        \
        int32_t s = y > vth;                                                                   \
        u[i] = un;                                                                             \
        v[i] = s ? 0 : y;                                                                      \
        spikes[i] = (float)s;                                                                  \
    }

#define LIF_BODY_FLAT(AIN, UDEC)                                                               \
    {                                                                                          \
        int32_t ain = (AIN);                                                                   \
        ain = do_wrap24 ? wrap24(ain) : ain;                                                   \
        int32_t act = (int32_t)((uint32_t)ain << 6);                                           \
        int32_t x = add32((UDEC), act);                                                        \
        int32_t un = x > 0x800000 ? x - 0x1000000 : (x <= -0x800000 ? x + 0x1000000 : x);     \
        int32_t y = add32(add32(decay_v(v[i], keep_v[c]), un), b[i]);                          \
        y = y > 0x7FFFFF ? 0x7FFFFF : (y < -0x7FFFFF ? -0x7FFFFF : y);                        \
        int32_t s = y > vth;                                                                   \
        u[i] = un;                                                                             \
        v[i] = s ? 0 : y;                                                                      \
        spikes[i] = (float)s;                                                                  \
    }

#define LIF_LOOP(AIN, UDEC)                                                                    \
    if (uniform) { /* one decay pair for all channels: a flat loop over each frame's bias */    \
        const int64_t c = 0;                                                                   \
        for (int64_t f = r0 * channels / bias_len; f * bias_len < r1 * channels; f++) {        \
            const int64_t lo0 = f * bias_len, hi0 = lo0 + bias_len;                            \
            const int64_t lo = lo0 > r0 * channels ? lo0 : r0 * channels;                      \
            const int64_t hi = hi0 < r1 * channels ? hi0 : r1 * channels;                      \
            const int32_t *restrict b = bias - lo0;                                            \
            for (int64_t i = lo; i < hi; i++) {                                                \
                LIF_BODY_FLAT(AIN, UDEC)                                                       \
            }                                                                                  \
        }                                                                                      \
    } else {                                                                                   \
        for (int64_t r = r0; r < r1; r++) {                                                    \
            const int64_t base = r * channels;                                                 \
            const int32_t *restrict b = bias + (base % bias_len);                              \
            for (int64_t c = 0; c < channels; c++) {                                           \
                const int64_t i = base + c;                                                    \
                LIF_BODY(AIN, UDEC)                                                            \
            }                                                                                  \
        }                                                                                      \
    }

#define LIF_LOOPS(AIN)                                                                         \
    if (u_mode == 1) {                                                                         \
        LIF_LOOP(AIN, 0)                                                                       \
    } else if (u_mode == 2) {                                                                  \
        LIF_LOOP(AIN, u[i])                                                                    \
    } else {                                                                                   \
        LIF_LOOP(AIN, decay_double(u[i], keep_u[c]))                                           \
    }

/* Rows [r0, r1) of a LIF step (kept out of the OpenMP region so that it vectorises). */
static void lif_rows(int64_t r0, int64_t r1, int64_t channels, int a_kind, const void *a,
                     int do_wrap24, int32_t *restrict u, int32_t *restrict v, int u_mode,
                     int uniform,
                     const double *restrict keep_u, const int32_t *restrict keep_v,
                     const int32_t *restrict bias, int64_t bias_len, int32_t vth,
                     float *restrict spikes) {
    const int32_t *restrict ai = (const int32_t *)a;
    const float *restrict af = (const float *)a;
    if (a_kind == 1) {
        LIF_LOOPS(ai[i])
    } else if (a_kind == 2) {
        LIF_LOOPS((int32_t)af[i])
    } else {
        LIF_LOOPS(0)
    }
}

/* Rows [r0, r1) of one LIF step (channels: the fastest axis, Lava's last; row r holds neurons
   r * channels .. r * channels + channels - 1). a_kind: 0 no input, 1 int32, 2 float32 (exact
   integers). keep_u[c] = (4096 - (du + 1)) / 4096 as doubles, u_mode 1 where all are 0 (the
   current forgets), 2 where all are 1, else 0; keep_v[c] = 4096 - dv; uniform: all channels
   share keep_u[0] and keep_v[0]; bias: Lava's effective bias (int16 << 6), one or more frames
   of bias_len values (a multiple of channels), repeated over the rows. A reset (u = v = 0
   first) is done by the caller. masks (optional): the spiking channels of every row, for
   sparse_conv. The caller may run disjoint row ranges in parallel threads. */
void lif_step(int64_t r0, int64_t r1, int64_t channels, int a_kind, const void *a,
              int do_wrap24, int32_t *restrict u, int32_t *restrict v, int u_mode, int uniform,
              const double *restrict keep_u, const int32_t *restrict keep_v,
              const int32_t *restrict bias, int64_t bias_len, int32_t vth,
              float *restrict spikes, uint64_t *restrict masks) {
    const int64_t words = (channels + 63) / 64;
    lif_rows(r0, r1, channels, a_kind, a, do_wrap24, u, v, u_mode, uniform, keep_u, keep_v,
             bias, bias_len, vth, spikes);
    if (masks) spike_masks(r1 - r0, channels, spikes + r0 * channels, masks + r0 * words);
}

/* Event-driven conv, channels-last, input-stationary. in [frames][pixels_in][c_in] float32
   (exact integers); masks: the nonzero channels of every input pixel in 64-bit words (computed
   first unless masks_ready); rows[pixels_in][taps] the output pixel each tap of an input pixel
   lands on, or -1; table[c_in][taps][c_out] int32; out [frames][pixels_out][c_out] int32
   (overwritten). Only the events are visited: the work is proportional to the SynOps plus one
   look at every input pixel's mask. BINARY: every nonzero input is 1. K: c_out as a
   compile-time constant for the common widths, or the runtime value. */
#define SCATTER_FRAMES(NAME, K, BINARY)                                                        \
    static void NAME(int64_t f0, int64_t f1, int64_t pixels_in, int64_t c_in,                  \
                     const float *restrict in, int64_t pixels_out, int64_t taps,               \
                     const int32_t *restrict rows, const int32_t *restrict table,              \
                     int64_t c_out, int32_t *restrict out, const uint64_t *restrict masks,     \
                     int64_t words) {                                                          \
        for (int64_t f = f0; f < f1; f++) {                                                    \
            int32_t *restrict o = out + f * pixels_out * c_out;                                \
            memset(o, 0, sizeof(int32_t) * pixels_out * c_out);                                \
            for (int64_t p = 0; p < pixels_in; p++) {                                          \
                const int64_t pin = f * pixels_in + p;                                         \
                const int32_t *restrict rp = rows + p * taps;                                  \
                for (int64_t w = 0; w < words; w++) {                                          \
                    uint64_t m = masks[pin * words + w];                                       \
                    while (m) {                                                                \
                        const int64_t c = w * 64 + __builtin_ctzll(m);                         \
                        m &= m - 1;                                                            \
                        const int32_t s = BINARY ? 1 : (int32_t)in[pin * c_in + c];            \
                        const int32_t *restrict wc = table + c * taps * c_out;                 \
                        for (int64_t t = 0; t < taps; t++) {                                   \
                            const int32_t r = rp[t];                                           \
                            if (r < 0) continue;                                               \
                            int32_t *restrict dst = o + (int64_t)r * c_out;                    \
                            const int32_t *restrict wt = wc + t * c_out;                       \
                            if (BINARY) {                                                      \
                                for (int64_t k = 0; k < (K); k++) dst[k] += wt[k];             \
                            } else {                                                           \
                                for (int64_t k = 0; k < (K); k++) dst[k] += s * wt[k];         \
                            }                                                                  \
                        }                                                                      \
                    }                                                                          \
                }                                                                              \
            }                                                                                  \
        }                                                                                      \
    }

SCATTER_FRAMES(scatter_b8, 8, 1)
SCATTER_FRAMES(scatter_b16, 16, 1)
SCATTER_FRAMES(scatter_b32, 32, 1)
SCATTER_FRAMES(scatter_b64, 64, 1)
SCATTER_FRAMES(scatter_bn, c_out, 1)
SCATTER_FRAMES(scatter_g16, 16, 0)
SCATTER_FRAMES(scatter_gn, c_out, 0)

typedef void (*scatter_fn)(int64_t, int64_t, int64_t, int64_t, const float *, int64_t,
                           int64_t, const int32_t *, const int32_t *, int64_t, int32_t *,
                           const uint64_t *, int64_t);

/* Frames [f0, f1) of an event-driven conv (see above); the caller may run disjoint frame
   ranges in parallel threads. */
void sparse_conv(int64_t f0, int64_t f1, int64_t pixels_in, int64_t c_in,
                 const float *restrict in, int64_t pixels_out, int64_t taps,
                 const int32_t *restrict rows, const int32_t *restrict table, int64_t c_out,
                 int32_t *restrict out, uint64_t *restrict masks, int masks_ready, int binary) {
    const int64_t words = (c_in + 63) / 64;
    if (!masks_ready)
        spike_masks((f1 - f0) * pixels_in, c_in, in + f0 * pixels_in * c_in,
                    masks + f0 * pixels_in * words);
    scatter_fn fn;
    if (binary) {
        fn = c_out == 8    ? scatter_b8
             : c_out == 16 ? scatter_b16
             : c_out == 32 ? scatter_b32
             : c_out == 64 ? scatter_b64
                           : scatter_bn;
    } else {
        fn = c_out == 16 ? scatter_g16 : scatter_gn;
    }
    fn(f0, f1, pixels_in, c_in, in, pixels_out, taps, rows, table, c_out, out, masks, words);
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
        # no OpenMP: a second OpenMP runtime next to torch's bundled one can crash the process;
        # threads come from Python (ctypes releases the GIL during the call)
        for flags in (["-march=native"], []):
            done = subprocess.run(base + flags, capture_output=True)
            if done.returncode == 0:
                break
        else:
            return None
        handle = ctypes.CDLL(lib)  # the mapping outlives the deleted file
    handle.lif_step.restype = None
    handle.lif_step.argtypes = [i64, i64, i64, ctypes.c_int, ctypes.c_void_p, ctypes.c_int,
                                i32p, i32p, ctypes.c_int, ctypes.c_int, ctypes.c_void_p,
                                ctypes.c_void_p, i32p, i64, ctypes.c_int32, f32p,
                                ctypes.c_void_p]  # fmt: skip
    handle.sparse_conv.restype = None
    handle.sparse_conv.argtypes = [i64, i64, i64, i64, f32p, i64, i64, i32p, i32p, i64, i32p,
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


def _parallel(fn, count: int, work: int) -> None:
    """``fn(start, stop)`` over ``range(count)`` in torch.get_num_threads() chunks (threads: the
    kernels run without the GIL), or in one call when the work is small."""
    threads = min(torch.get_num_threads(), count)
    if threads <= 1 or work < PARALLEL_MIN_WORK:
        fn(0, count)
        return
    bounds = [count * j // threads for j in range(threads + 1)]
    with ThreadPoolExecutor(threads) as pool:
        for future in [pool.submit(fn, a, b) for a, b in zip(bounds, bounds[1:])]:
            future.result()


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
