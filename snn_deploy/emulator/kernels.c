#include "kernels.h"

#include <stdlib.h>
#include <string.h>
#if defined(__AVX2__) || defined(__SSE2__)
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

/* Lava's LIF step of one neuron (PyLifModelBitAcc, see docs/emulator.md) from a_in, the decayed
   current udec, v, its keep_v kv and bias: returns the spike and leaves u, v in *un_out,
   *vn_out. wrap: a_in still to be wrapped to 24 bits (Lava's Conv does, its Dense does not);
   small: |a_in| < 2^17 and u forgets, so that no wrap of a_in or u can fire (u = 64 a_in);
   kv_low: keep_v has low bits (else trunc(v kv / 4096) = trunc(v (kv >> 6) / 64), one
   multiply). The flags are constants where it is inlined: the branches fold, loops vectorise. */
static inline int32_t lif_neuron(int32_t ain, int32_t udec, int32_t vi, int32_t kv, int32_t bias,
                                 int32_t vth, int wrap, int small, int kv_low,
                                 int32_t *un_out, int32_t *vn_out) {
    int32_t un;
    if (small) {
        un = ain * 64;
    } else {
        const int32_t act = (int32_t)((uint32_t)(wrap ? wrap24(ain) : ain) << 6);
        const int32_t x = add32(udec, act);
        un = x > 0x800000 ? x - 0x1000000 : (x <= -0x800000 ? x + 0x1000000 : x);
    }
    int32_t q;
    if (kv_low) {
        q = decay_v(vi, kv);
    } else {
        const int32_t p = vi * (kv >> 6); /* |p| < 2^29; >> of a negative: arithmetic */
        q = (p + ((p >> 31) & 63)) >> 6;
    }
    int32_t y = add32(add32(q, un), bias);
    y = y > 0x7FFFFF ? 0x7FFFFF : (y < -0x7FFFFF ? -0x7FFFFF : y);
    const int32_t s = y > vth;
    *un_out = un;
    *vn_out = s ? 0 : y;
    return s;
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
   decayed current, BIAS its bias. */
#define LIF_BODY_B(AIN, UDEC, BIAS)                                                            \
    {                                                                                          \
        int32_t un, vn;                                                                        \
        const int32_t s = lif_neuron((AIN), (UDEC), v[i], keep_v[c], (BIAS), vth, do_wrap24,   \
                                     0, 1, &un, &vn);                                          \
        u[i] = un;                                                                             \
        v[i] = vn;                                                                             \
        spikes[i] = (float)s;                                                                  \
    }
#define LIF_BODY(AIN, UDEC) LIF_BODY_B(AIN, UDEC, b[c])      /* b: the row's bias */
#define LIF_BODY_FLAT(AIN, UDEC) LIF_BODY_B(AIN, UDEC, b[i]) /* b: offset to the frame */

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

/* ---- layer-major runs: one conv layer with its neurons over T steps ------------------------

   Lava's one-step delay makes a layer's spikes at every step a function of the previous
   layer's spikes only, so a whole run can go layer by layer, each layer over all T steps. Here
   the output is cut into tiles of whole rows; for each (frame, tile) the T steps run back to
   back with the tile's u, v and input sum in cache. The event-driven conv gathers: for every
   output pixel and tap, the spikes of the input pixel under it (its bit mask) add their weight
   rows. Work per step: the SynOps plus a look at one mask word per output pixel and tap. */

/* Bit c of word c / 64: whether byte c of sb (0 or -1) is set; n <= 64 * words. */
static inline void pack_bits(const int8_t *restrict sb, int64_t n, uint64_t *restrict out) {
#ifdef __SSE2__
    if (n == 16) { /* the common width: one movemask */
        out[0] = (uint16_t)_mm_movemask_epi8(_mm_loadu_si128((const __m128i *)sb));
        return;
    }
#endif
    for (int64_t w = 0; w * 64 < n; w++) {
        const int64_t lo = w * 64, hi = lo + 64 < n ? lo + 64 : n;
        uint64_t m = 0;
        int64_t c = lo;
#ifdef __SSE2__
        for (; c + 16 <= hi; c += 16)
            m |= (uint64_t)(uint16_t)_mm_movemask_epi8(_mm_loadu_si128((const __m128i *)(sb + c)))
                 << (c - lo);
#endif
        for (; c < hi; c++) m |= (uint64_t)(sb[c] & 1) << (c - lo);
        out[w] = m;
    }
}

/* Masks [frames][T][pixels][words] of a time-last byte array x [frames][pixels][channels][T]
   (nonzero = spike): the layout of Lava-order input spikes (x, y, f, T). */
void masks_time_last(int64_t f0, int64_t f1, int64_t pixels, int64_t channels, int64_t T,
                     const uint8_t *restrict x, uint64_t *restrict masks) {
    const int64_t words = (channels + 63) / 64;
    for (int64_t f = f0; f < f1; f++) {
        uint64_t *restrict mf = masks + f * T * pixels * words;
        memset(mf, 0, sizeof(uint64_t) * T * pixels * words);
        for (int64_t p = 0; p < pixels; p++) {
            const uint8_t *restrict xp = x + (f * pixels + p) * channels * T;
            for (int64_t c = 0; c < channels; c++) {
                const uint8_t *restrict xc = xp + c * T;
                const uint64_t bit = (uint64_t)1 << (c & 63);
                uint64_t *restrict dst = mf + p * words + (c >> 6);
                int64_t t0 = 0;
#ifdef __SSE2__
                /* 16 steps at a time: a movemask of the nonzero bytes, then only the spikes */
                const __m128i zero = _mm_setzero_si128();
                for (; t0 + 16 <= T; t0 += 16) {
                    const __m128i b = _mm_loadu_si128((const __m128i *)(xc + t0));
                    uint32_t m = ~(uint32_t)_mm_movemask_epi8(_mm_cmpeq_epi8(b, zero)) & 0xFFFFu;
                    while (m) {
                        const int64_t t = t0 + __builtin_ctz(m);
                        m &= m - 1;
                        dst[t * pixels * words] |= bit;
                    }
                }
#endif
                for (int64_t t = t0; t < T; t++)
                    if (xc[t]) dst[t * pixels * words] |= bit;
            }
        }
    }
}

/* masks_time_last for graded int32 input, which also transposes the values: x [frames][pixels]
   [channels][T] -> masks [frames][T][pixels][words] and vals [frames][T][pixels][channels]
   (the layer-major schedule's layouts), one pass over x, writes only where x is nonzero. */
void values_time_last(int64_t p0, int64_t p1, int64_t frames, int64_t pixels,
                      int64_t channels, int64_t T, const int32_t *restrict x,
                      uint64_t *restrict masks, int32_t *restrict vals) {
    const int64_t words = (channels + 63) / 64;
    for (int64_t f = 0; f < frames; f++) {
        uint64_t *restrict mf = masks + f * T * pixels * words;
        int32_t *restrict vf = vals + f * T * pixels * channels;
        for (int64_t t = 0; t < T; t++) { /* this thread's pixels of every step */
            memset(mf + (t * pixels + p0) * words, 0, sizeof(uint64_t) * (p1 - p0) * words);
            memset(vf + (t * pixels + p0) * channels, 0, sizeof(int32_t) * (p1 - p0) * channels);
        }
        for (int64_t p = p0; p < p1; p++) {
            const int32_t *restrict xp = x + (f * pixels + p) * channels * T;
            for (int64_t c = 0; c < channels; c++) {
                const int32_t *restrict xc = xp + c * T;
                int32_t any = 0; /* a loop without an exit: it vectorises */
                for (int64_t t = 0; t < T; t++) any |= xc[t];
                if (!any) continue;
                const uint64_t bit = (uint64_t)1 << (c & 63);
                for (int64_t t = 0; t < T; t++)
                    if (xc[t]) {
                        mf[(t * pixels + p) * words + (c >> 6)] |= bit;
                        vf[(t * pixels + p) * channels + c] = xc[t];
                    }
            }
        }
    }
}

/* The inverse of the masks: out[r][c] = bit c of row r's words (0 / 1 bytes). */
void masks_unpack(int64_t rows, int64_t channels, const uint64_t *restrict masks,
                  uint8_t *restrict out) {
    const int64_t words = (channels + 63) / 64;
    for (int64_t r = 0; r < rows; r++)
        for (int64_t c = 0; c < channels; c++)
            out[r * channels + c] = (uint8_t)((masks[r * words + (c >> 6)] >> (c & 63)) & 1);
}

/* Masks of a channels-last int32 array x [rows][channels] (the graded input). */
void masks_i32(int64_t r0, int64_t r1, int64_t channels, const int32_t *restrict x,
               uint64_t *restrict masks) {
    const int64_t words = (channels + 63) / 64;
    for (int64_t r = r0; r < r1; r++) {
        for (int64_t w = 0; w < words; w++) masks[r * words + w] = 0;
        for (int64_t c = 0; c < channels; c++)
            if (x[r * channels + c]) masks[r * words + (c >> 6)] |= (uint64_t)1 << (c & 63);
    }
}

int64_t snn_conv_lif_args_size(void) { return (int64_t)sizeof(conv_lif_args); }

/* acc[(r - p0) * c_out + k] += s * W[c][tap][k] for every input event (pixel q in [q0, q1),
   channel c, value s) whose tap lands on an output pixel r in [p0, p1) (input-stationary: one
   mask word per input pixel). K: c_out, constant where specialised; ACC: the accumulator and
   weight type (int16 where every sum fits, halving the vector work). */
#define SCATTER_EVENT(K, ACC, VEC, QQ, C)                                                     \
    {                                                                                          \
        const int32_t *restrict rq = a->rows + (QQ) * taps;                                    \
        const ACC *restrict wc = table + (C) * taps * c_out;                                   \
        const int32_t s = vals ? vals[(QQ) * a->c_in + (C)] : 1;                               \
        for (int64_t t = 0; t < taps; t++) {                                                   \
            const uint32_t r = (uint32_t)(rq[t] - (int32_t)p0);                               \
            if (r >= span) continue; /* also the -1 of a missing tap */                       \
            ACC *restrict dst = acc + (int64_t)r * c_out;                                      \
            const ACC *restrict wt = wc + t * c_out;                                           \
            if (vals) {                                                                        \
                for (int64_t k = 0; k < (K); k++) dst[k] += s * wt[k];                         \
            } else if (sizeof(VEC) > sizeof(ACC)) { /* whole vectors */                        \
                for (int64_t j = 0; j < (K) / (int64_t)(sizeof(VEC) / sizeof(ACC)); j++)       \
                    ((VEC *)dst)[j] += ((const VEC *)wt)[j];                                   \
            } else {                                                                           \
                for (int64_t k = 0; k < (K); k++) dst[k] += wt[k];                             \
            }                                                                                  \
        }                                                                                      \
    }

/* acc[(r - p0) * c_out + k] += s * W[c][tap][k] for every input event (pixel q in [q0, q1),
   channel c, value s) whose tap lands on an output pixel r in [p0, p1) (input-stationary).
   Where c_in is a power of two up to 32, the masks of 64 / c_in neighbouring pixels are
   visited as one word: the loop over its events then ends (a mispredicted branch) once per
   word rather than once per pixel. K: c_out, constant where specialised; ACC: the accumulator
   and weight type (int16 where every sum fits, halving the vector work). */
#define SCATTER_TILE(NAME, K, ACC, VEC)                                                        \
    static void NAME(const conv_lif_args *a, const ACC *restrict table,                       \
                     const uint64_t *restrict masks, const int32_t *restrict vals,            \
                     int64_t p0, int64_t p1, int64_t q0, int64_t q1, ACC *restrict acc) {     \
        const int64_t taps = a->taps, c_out = a->c_out, words = a->words_in, c_in = a->c_in;  \
        const uint32_t span = (uint32_t)(p1 - p0);                                            \
        memset(acc, 0, sizeof(ACC) * (p1 - p0) * c_out);                                      \
        if (words == 1 && c_in <= 32 && (c_in & (c_in - 1)) == 0) {                            \
            const int lg = __builtin_ctzll((uint64_t)c_in);                                    \
            const int64_t group = 64 >> lg;                                                    \
            for (int64_t q = q0; q < q1; q += group) {                                         \
                const int64_t gn = q1 - q < group ? q1 - q : group;                            \
                uint64_t m = 0;                                                                \
                for (int64_t g = 0; g < gn; g++) m |= masks[q + g] << (g << lg);               \
                while (m) {                                                                    \
                    const int64_t bit = __builtin_ctzll(m);                                    \
                    m &= m - 1;                                                                \
                    const int64_t qq = q + (bit >> lg), c = bit & (c_in - 1);                  \
                    SCATTER_EVENT(K, ACC, VEC, qq, c)                                          \
                }                                                                              \
            }                                                                                  \
            return;                                                                            \
        }                                                                                      \
        for (int64_t q = q0; q < q1; q++) {                                                    \
            for (int64_t w = 0; w < words; w++) {                                              \
                uint64_t m = masks[q * words + w];                                             \
                while (m) {                                                                    \
                    const int64_t c = w * 64 + __builtin_ctzll(m);                             \
                    m &= m - 1;                                                                \
                    SCATTER_EVENT(K, ACC, VEC, q, c)                                           \
                }                                                                              \
            }                                                                                  \
        }                                                                                      \
    }

/* 16-byte vectors of int32 / int16 (unaligned), and a one-lane stand-in for a runtime K */
typedef int32_t v4i_u __attribute__((vector_size(16), aligned(4)));
typedef int16_t v8h_u __attribute__((vector_size(16), aligned(2)));

SCATTER_TILE(scatter8_i32, 8, int32_t, v4i_u)
SCATTER_TILE(scatter16_i32, 16, int32_t, v4i_u)
SCATTER_TILE(scatter32_i32, 32, int32_t, v4i_u)
SCATTER_TILE(scatter64_i32, 64, int32_t, v4i_u)
SCATTER_TILE(scattern_i32, c_out, int32_t, int32_t)
SCATTER_TILE(scatter8_i16, 8, int16_t, v8h_u)
SCATTER_TILE(scatter16_i16, 16, int16_t, v8h_u)
SCATTER_TILE(scatter32_i16, 32, int16_t, v8h_u)
SCATTER_TILE(scatter64_i16, 64, int16_t, v8h_u)
SCATTER_TILE(scattern_i16, c_out, int16_t, int16_t)

/* Lava's LIF step of n neurons in a flat loop (lif_neuron), the spikes as bytes 0 / -1 in sb.
   AIN: a_in of neuron i, UDEC its decayed current; KV, KU: its decay factors (constants when
   all channels share them); KV_LOW, SMALL: see lif_neuron; STORE_U: whether u is written;
   BIAS: whether there is a bias to add. */
#define LIF_FLAT(AIN, UDEC, KV, KV_LOW, SMALL, STORE_U, BIAS)                                  \
    for (int64_t i = 0; i < n; i++) {                                                          \
        int32_t un, vn;                                                                        \
        const int32_t s = lif_neuron((AIN), (UDEC), v[i], (KV), (BIAS) ? bias[i] : 0, vth, 1,  \
                                     (SMALL), (KV_LOW), &un, &vn);                             \
        if (STORE_U) u[i] = un;                                                                \
        v[i] = vn;                                                                             \
        sb[i] = (int8_t)-s;                                                                    \
    }

/* small (u forgets, no wraps) is the common fast case: there u need only be stored when it is
   read (the last step, a record) and a zero bias need not be loaded */
#define LIF_FLAT_U(AIN, KV, KV_LOW, KU)                                                        \
    if (small && !store_u && !bias) {                                                          \
        LIF_FLAT(AIN, 0, KV, KV_LOW, 1, 0, 0)                                                  \
    } else if (small && !bias) {                                                               \
        LIF_FLAT(AIN, 0, KV, KV_LOW, 1, 1, 0)                                                  \
    } else if (small) {                                                                        \
        LIF_FLAT(AIN, 0, KV, KV_LOW, 1, 1, 1)                                                  \
    } else if (u_mode == 1) {                                                                  \
        LIF_FLAT(AIN, 0, KV, KV_LOW, 0, 1, 1)                                                  \
    } else if (u_mode == 2) {                                                                  \
        LIF_FLAT(AIN, u[i], KV, KV_LOW, 0, 1, 1)                                               \
    } else {                                                                                   \
        LIF_FLAT(AIN, decay_double(u[i], (KU)), KV, KV_LOW, 0, 1, 1)                           \
    }

#define LIF_FLAT_KV(AIN)                                                                       \
    if (kv_t) {                                                                                \
        LIF_FLAT_U(AIN, kv_t[i], 1, ku_t[i])                                                   \
    } else if (kv & 63) {                                                                      \
        LIF_FLAT_U(AIN, kv, 1, ku)                                                             \
    } else {                                                                                   \
        LIF_FLAT_U(AIN, kv, 0, ku)                                                             \
    }

/* One step of a tile's n neurons (channel i % c_out) from a_in in acc32 or acc16. kv_t, ku_t:
   the per-neuron decays of the tile (NULL when every channel shares kv, ku); small: see
   LIF_FLAT (only with u_mode 1); store_u: whether u must be written in the small case; bias
   NULL: all zero (only in the small case, else a zero array). */
static void lif_tile(int64_t n, int u_mode, int small, int store_u, int32_t kv, double ku,
                     const int32_t *restrict kv_t, const double *restrict ku_t, int32_t vth,
                     const int32_t *restrict acc32, const int16_t *restrict acc16,
                     int32_t *restrict u, int32_t *restrict v, const int32_t *restrict bias,
                     int8_t *restrict sb) {
    small = small && u_mode == 1;
    if (acc16) {
        LIF_FLAT_KV(acc16[i])
    } else {
        LIF_FLAT_KV(acc32[i])
    }
}

typedef void (*scatter_i32_fn)(const conv_lif_args *, const int32_t *, const uint64_t *,
                               const int32_t *, int64_t, int64_t, int64_t, int64_t, int32_t *);
typedef void (*scatter_i16_fn)(const conv_lif_args *, const int16_t *, const uint64_t *,
                               const int32_t *, int64_t, int64_t, int64_t, int64_t, int16_t *);

/* Work items [i0, i1) of frame * n_tiles + tile. Scratch of the largest tile's neurons: acc
   (int32), sb, kv_t, ku_t. The caller may run disjoint item ranges in parallel threads. */
void conv_lif_run(const conv_lif_args *a, int64_t i0, int64_t i1, int32_t *restrict acc,
                  int8_t *restrict sb, int32_t *restrict kv_t, double *restrict ku_t) {
    const int64_t c_out = a->c_out, T = a->T, words = a->words_out;
    const int64_t n_out = a->pixels_out * c_out, in_step = a->pixels_in * a->words_in;
    const int64_t val_step = a->pixels_in * a->c_in;
    scatter_i32_fn s32 = c_out == 8    ? scatter8_i32
                         : c_out == 16 ? scatter16_i32
                         : c_out == 32 ? scatter32_i32
                         : c_out == 64 ? scatter64_i32
                                       : scattern_i32;
    scatter_i16_fn s16 = c_out == 8    ? scatter8_i16
                         : c_out == 16 ? scatter16_i16
                         : c_out == 32 ? scatter32_i16
                         : c_out == 64 ? scatter64_i16
                                       : scattern_i16;
    const int use16 = a->table16 && !a->in_vals;
    int16_t *restrict acc16 = (int16_t *)acc; /* the same scratch, half of it */
    const int small = a->small && a->u_mode == 1, bias_zero = a->bias_zero;
    int uniform = 1;
    for (int64_t c = 1; c < c_out; c++)
        uniform &= a->keep_v[c] == a->keep_v[0] && a->keep_u[c] == a->keep_u[0];
    int64_t largest = 0;
    for (int64_t t = 0; t < a->n_tiles; t++)
        if (a->tiles[4 * t + 1] - a->tiles[4 * t] > largest)
            largest = a->tiles[4 * t + 1] - a->tiles[4 * t];
    if (!uniform) /* every tile starts at a pixel boundary: one table of the tile's decays */
        for (int64_t i = 0; i < largest * c_out; i++) {
            kv_t[i] = a->keep_v[i % c_out];
            ku_t[i] = a->keep_u[i % c_out];
        }
    for (int64_t item = i0; item < i1; item++) {
        const int64_t f = item / a->n_tiles, tile = item % a->n_tiles;
        const int64_t *tl = a->tiles + 4 * tile;
        const int64_t p0 = tl[0], p1 = tl[1], q0 = tl[2], q1 = tl[3];
        const int64_t n = (p1 - p0) * c_out, o = f * n_out + p0 * c_out;
        int32_t *restrict u = a->u + o, *restrict v = a->v + o;
        const int32_t *restrict bias = a->bias + (a->bias_frames > 1 ? o : p0 * c_out);
        for (int64_t k = 0; k < T; k++) {
            /* a_in of step k + 1: the conv of the input at step k (a0 at the first step) */
            const int64_t step = f * T + k - 1;
            const int32_t *vals = a->in_vals && k > 0 ? a->in_vals + step * val_step : 0;
            int in16 = 0;
            if (k == 0) {
                if (a->a0) memcpy(acc, a->a0 + o, sizeof(int32_t) * n);
                else memset(acc, 0, sizeof(int32_t) * n);
            } else if (use16) {
                s16(a, a->table16, a->in_masks + step * in_step, 0, p0, p1, q0, q1, acc16);
                in16 = 1;
            } else {
                s32(a, a->table, a->in_masks + step * in_step, vals, p0, p1, q0, q1, acc);
            }
            if (a->resets[k]) {
                memset(u, 0, sizeof(int32_t) * n);
                memset(v, 0, sizeof(int32_t) * n);
            }
            /* in the small case u is only read after the chunk (or from a record) */
            const int store_u = k == T - 1 || a->rec_u;
            lif_tile(n, a->u_mode, small, store_u, a->keep_v[0], a->keep_u[0],
                     uniform ? 0 : kv_t, uniform ? 0 : ku_t, a->vth, in16 ? 0 : acc,
                     in16 ? acc16 : 0, u, v, bias_zero && small ? 0 : bias, sb);
            const int64_t r = (f * T + k) * n_out + p0 * c_out;
            if (a->out_masks) {
                uint64_t *restrict om = a->out_masks + (f * T + k) * a->pixels_out * words;
                for (int64_t p = p0; p < p1; p++)
                    pack_bits(sb + (p - p0) * c_out, c_out, om + p * words);
            }
            if (a->rec_s)
                for (int64_t i = 0; i < n; i++) a->rec_s[r + i] = (int8_t)(sb[i] & 1);
            if (a->rec_u) memcpy(a->rec_u + r, u, sizeof(int32_t) * n);
            if (a->rec_v) memcpy(a->rec_v + r, v, sizeof(int32_t) * n);
        }
        if (a->a_next) { /* the conv of the input at step T: the synapse's buffer afterwards */
            const int64_t step = f * T + T - 1;
            s32(a, a->table, a->in_masks + step * in_step,
                a->in_vals ? a->in_vals + step * val_step : 0, p0, p1, q0, q1, a->a_next + o);
        }
    }
}

/* ---- conv_lif_run with the untouched neurons as one trajectory per channel ----------------

   A neuron whose a_in has been 0 at every step since its state was last zero (the run's start,
   or a LIFReset) holds the state of a neuron of its channel driven by its bias alone: all such
   neurons of a channel share one trajectory (the channel's "background", stepped once per
   channel and step, with the same arithmetic). Only the pixels that an input event has reached
   ("touched", flag 1) are stepped neuron by neuron; an untouched pixel's spikes are the
   background's (0 unless a bias alone crosses the threshold; then they are sent like any
   other). At the end the untouched pixels' u, v are written from the background, so the state
   is the full state the plain kernel leaves. Exact: the same integers, not an approximation. */
static inline void touch(int64_t r, int64_t c_out, uint8_t *restrict flags,
                         int32_t *restrict list, int64_t *n_list, int32_t *restrict u,
                         int32_t *restrict v, const int32_t *restrict bu,
                         const int32_t *restrict bv) {
    if (flags[r]) return;
    flags[r] = 1;
    list[(*n_list)++] = (int32_t)r;
    memcpy(u + r * c_out, bu, sizeof(int32_t) * c_out);
    memcpy(v + r * c_out, bv, sizeof(int32_t) * c_out);
}

/* Work items [i0, i1) of frame * n_tiles + part (a->tiles: parts of whole output rows, as for
   conv_lif_run). acc_all [frames][pixels_out][c_out]: zero on entry, left zero; flags_all
   [frames][pixels_out]: the touched pixels (kept between chunks); bg_in, bg_out
   [frames][2][c_out]: the background's u and v before and after the chunk (bg_out written by
   part 0 of each frame). The bias must be the same at every pixel of a channel (the caller
   checks). */
void conv_lif_tracked(const conv_lif_args *a, int64_t i0, int64_t i1, int32_t *restrict acc_all,
                      uint8_t *restrict flags_all, const int32_t *restrict bg_in,
                      int32_t *restrict bg_out) {
    const int64_t c_out = a->c_out, T = a->T, words = a->words_out, taps = a->taps;
    const int64_t n_out = a->pixels_out * c_out, in_step = a->pixels_in * a->words_in;
    const int64_t val_step = a->pixels_in * a->c_in, words_in = a->words_in;
    const int small = a->small && a->u_mode == 1;
    int uniform = 1;
    for (int64_t c = 1; c < c_out; c++)
        uniform &= a->keep_v[c] == a->keep_v[0] && a->keep_u[c] == a->keep_u[0];
    int64_t largest = 1;
    for (int64_t t = 0; t < a->n_tiles; t++)
        if (a->tiles[4 * t + 1] - a->tiles[4 * t] > largest)
            largest = a->tiles[4 * t + 1] - a->tiles[4 * t];
    int32_t *list = malloc(sizeof(int32_t) * largest);
    int32_t *bu = malloc(sizeof(int32_t) * 2 * c_out), *bv = bu + c_out;
    int8_t *sb = malloc(c_out), *bs = malloc(c_out);
    uint64_t *bmask = calloc(words, sizeof(uint64_t));
    for (int64_t item = i0; item < i1; item++) {
        const int64_t f = item / a->n_tiles, part = item % a->n_tiles;
        const int64_t *tl = a->tiles + 4 * part;
        const int64_t p0 = tl[0], p1 = tl[1], q0 = tl[2], q1 = tl[3];
        int32_t *restrict u = a->u + f * n_out, *restrict v = a->v + f * n_out;
        int32_t *restrict acc = acc_all + f * n_out;
        uint8_t *restrict flags = flags_all + f * a->pixels_out;
        const int32_t *restrict bias = a->bias + (a->bias_frames > 1 ? f * n_out : 0);
        const int32_t *restrict b0 = bias + p0 * c_out; /* a channel's bias, every pixel */
        memcpy(bu, bg_in + f * 2 * c_out, sizeof(int32_t) * 2 * c_out);
        int64_t n_list = 0;
        for (int64_t p = p0; p < p1; p++)
            if (flags[p]) list[n_list++] = (int32_t)p;
        for (int64_t k = 0; k < T; k++) {
            if (a->resets[k]) { /* every neuron's state is zero again: the background's */
                for (int64_t i = 0; i < n_list; i++) flags[list[i]] = 0;
                n_list = 0;
                memset(bu, 0, sizeof(int32_t) * 2 * c_out);
            }
            /* a_in of step k + 1 into acc: a0 at the first step, else the conv of step k's
               input; a pixel it reaches is touched first (from the background's state) */
            if (k == 0) {
                if (a->a0) {
                    const int32_t *restrict a0 = a->a0 + f * n_out;
                    for (int64_t p = p0; p < p1; p++) {
                        int any = 0;
                        for (int64_t c = 0; c < c_out; c++) any |= a0[p * c_out + c] != 0;
                        if (!any) continue;
                        touch(p, c_out, flags, list, &n_list, u, v, bu, bv);
                        memcpy(acc + p * c_out, a0 + p * c_out, sizeof(int32_t) * c_out);
                    }
                }
            } else {
                const int64_t step = f * T + k - 1;
                const uint64_t *restrict masks = a->in_masks + step * in_step;
                const int32_t *restrict vals = a->in_vals ? a->in_vals + step * val_step : 0;
                for (int64_t q = q0; q < q1; q++) {
                    for (int64_t w = 0; w < words_in; w++) {
                        uint64_t m = masks[q * words_in + w];
                        while (m) {
                            const int64_t c = w * 64 + __builtin_ctzll(m);
                            m &= m - 1;
                            const uint32_t s = vals ? (uint32_t)vals[q * a->c_in + c] : 1u;
                            const int32_t *restrict rq = a->rows + q * taps;
                            const int32_t *restrict wc = a->table + c * taps * c_out;
                            for (int64_t t = 0; t < taps; t++) {
                                const int64_t r = rq[t];
                                if (r < p0 || r >= p1) continue; /* also a missing tap's -1 */
                                touch(r, c_out, flags, list, &n_list, u, v, bu, bv);
                                int32_t *restrict dst = acc + r * c_out;
                                const int32_t *restrict wt = wc + t * c_out;
                                for (int64_t j = 0; j < c_out; j++)
                                    dst[j] = (int32_t)((uint32_t)dst[j] + s * (uint32_t)wt[j]);
                            }
                        }
                    }
                }
            }
            /* the background's step: a_in 0, the general arithmetic of lif_neuron */
            int any_bs = 0;
            for (int64_t c = 0; c < c_out; c++) {
                const int32_t udec = a->u_mode == 1   ? 0
                                     : a->u_mode == 2 ? bu[c]
                                                      : decay_double(bu[c], a->keep_u[c]);
                int32_t un, vn;
                const int32_t sp = lif_neuron(0, udec, bv[c], a->keep_v[c], b0[c], a->vth, 1, 0,
                                              1, &un, &vn);
                bu[c] = un;
                bv[c] = vn;
                bs[c] = (int8_t)-sp;
                any_bs |= sp;
            }
            const int64_t r0 = (f * T + k) * n_out;
            uint64_t *restrict om =
                a->out_masks ? a->out_masks + (f * T + k) * a->pixels_out * words : 0;
            if (om) { /* every pixel sends the background's spikes, the touched ones below */
                if (any_bs) {
                    pack_bits(bs, c_out, bmask);
                    for (int64_t p = p0; p < p1; p++)
                        memcpy(om + p * words, bmask, sizeof(uint64_t) * words);
                } else {
                    memset(om + p0 * words, 0, sizeof(uint64_t) * words * (p1 - p0));
                }
            }
            if (a->rec_s || a->rec_u || a->rec_v)
                for (int64_t p = p0; p < p1; p++) {
                    if (flags[p]) continue;
                    for (int64_t c = 0; c < c_out; c++) {
                        if (a->rec_s) a->rec_s[r0 + p * c_out + c] = (int8_t)(bs[c] & 1);
                        if (a->rec_u) a->rec_u[r0 + p * c_out + c] = bu[c];
                        if (a->rec_v) a->rec_v[r0 + p * c_out + c] = bv[c];
                    }
                }
            for (int64_t i = 0; i < n_list; i++) {
                const int64_t p = list[i], o = p * c_out;
                lif_tile(c_out, a->u_mode, small, 1, a->keep_v[0], a->keep_u[0],
                         uniform ? 0 : a->keep_v, uniform ? 0 : a->keep_u, a->vth, acc + o, 0,
                         u + o, v + o, bias + o, sb);
                memset(acc + o, 0, sizeof(int32_t) * c_out);
                if (om) pack_bits(sb, c_out, om + p * words);
                if (a->rec_s)
                    for (int64_t c = 0; c < c_out; c++) a->rec_s[r0 + o + c] = (int8_t)(sb[c] & 1);
                if (a->rec_u) memcpy(a->rec_u + r0 + o, u + o, sizeof(int32_t) * c_out);
                if (a->rec_v) memcpy(a->rec_v + r0 + o, v + o, sizeof(int32_t) * c_out);
            }
        }
        if (a->a_next) { /* the conv of the input at step T: the synapse's buffer afterwards */
            const int64_t step = f * T + T - 1;
            int32_t *restrict an = a->a_next + f * n_out;
            memset(an + p0 * c_out, 0, sizeof(int32_t) * (p1 - p0) * c_out);
            const uint64_t *restrict masks = a->in_masks + step * in_step;
            const int32_t *restrict vals = a->in_vals ? a->in_vals + step * val_step : 0;
            for (int64_t q = q0; q < q1; q++)
                for (int64_t w = 0; w < words_in; w++) {
                    uint64_t m = masks[q * words_in + w];
                    while (m) {
                        const int64_t c = w * 64 + __builtin_ctzll(m);
                        m &= m - 1;
                        const uint32_t s = vals ? (uint32_t)vals[q * a->c_in + c] : 1u;
                        const int32_t *restrict rq = a->rows + q * taps;
                        const int32_t *restrict wc = a->table + c * taps * c_out;
                        for (int64_t t = 0; t < taps; t++) {
                            const int64_t r = rq[t];
                            if (r < p0 || r >= p1) continue;
                            int32_t *restrict dst = an + r * c_out;
                            const int32_t *restrict wt = wc + t * c_out;
                            for (int64_t j = 0; j < c_out; j++)
                                dst[j] = (int32_t)((uint32_t)dst[j] + s * (uint32_t)wt[j]);
                        }
                    }
                }
        }
        for (int64_t p = p0; p < p1; p++) /* the untouched pixels' state: the background's */
            if (!flags[p]) {
                memcpy(u + p * c_out, bu, sizeof(int32_t) * c_out);
                memcpy(v + p * c_out, bv, sizeof(int32_t) * c_out);
            }
        if (part == 0) memcpy(bg_out + f * 2 * c_out, bu, sizeof(int32_t) * 2 * c_out);
    }
    free(list);
    free(bu);
    free(sb);
    free(bs);
    free(bmask);
}

/* ---- sigma-delta neurons and their graded synapses ----------------------------------------

   Lava's fixed-point SDN models (PyDeltaModelFixed, PySigmaModelFixed, PySigmaDeltaModelFixed)
   hold every variable in int32 numpy arrays: each sum wraps to 32 bits, which uint32 arithmetic
   gives here (see snn_deploy/emulator/sigma_delta.py for the equations). */
static inline int32_t sub32(int32_t a, int32_t b) { return (int32_t)((uint32_t)a - (uint32_t)b); }

/* One frame of n neurons over steps [0, T): step k reads a_in from ak(k) (NULL: zeros), writes
   s_out + k * stride; min / max of every message in *lo, *hi. PROC: 0 Delta, 1 Sigma,
   2 SigmaDelta (ReLU). */
#define SDNN_FRAME(PROC)                                                                       \
    for (int64_t k = 0; k < T; k++) {                                                          \
        const int32_t *restrict ak = k == 0 ? a0 : (a_rest ? a_rest + (k - 1) * stride : 0);  \
        int32_t *restrict so = s_out + k * stride;                                             \
        int32_t mn = *lo, mx = *hi;                                                            \
        for (int64_t j = 0; j < n; j++) {                                                      \
            const int32_t ain = ak ? ak[j] : 0;                                                \
            int32_t av;                                                                        \
            if ((PROC) == 0) {                                                                 \
                av = (int32_t)((uint32_t)ain << e);                                            \
            } else {                                                                           \
                const int32_t sg = add32(sigma[j], ain);                                       \
                sigma[j] = sg;                                                                 \
                if ((PROC) == 1) {                                                             \
                    so[j] = sg;                                                                \
                    mn = sg < mn ? sg : mn;                                                    \
                    mx = sg > mx ? sg : mx;                                                    \
                    continue;                                                                  \
                }                                                                              \
                const int32_t y = add32(sg, b[j]);                                             \
                av = y > 0 ? y : 0;                                                            \
            }                                                                                  \
            const int32_t delta = add32(sub32(av, act[j]), residue[j]);                        \
            /* numpy's abs of int32's minimum stays negative */                                \
            const int32_t ad = (int32_t)(delta < 0 ? 0u - (uint32_t)delta : (uint32_t)delta); \
            const int32_t d = ad >= vth ? delta : 0;                                           \
            residue[j] = sub32(delta, d);                                                      \
            act[j] = av;                                                                       \
            const int32_t s = d >> state_exp; /* arithmetic: numpy's right_shift */            \
            so[j] = s;                                                                         \
            mn = s < mn ? s : mn;                                                              \
            mx = s > mx ? s : mx;                                                              \
        }                                                                                      \
        *lo = mn;                                                                              \
        *hi = mx;                                                                              \
        if (rec_sigma) memcpy(rec_sigma + k * stride, sigma, sizeof(int32_t) * n);             \
        if (rec_act) memcpy(rec_act + k * stride, act, sizeof(int32_t) * n);                   \
        if (rec_residue) memcpy(rec_residue + k * stride, residue, sizeof(int32_t) * n);       \
    }

static void sdnn_frame(int process, int64_t T, int64_t n, int64_t stride, int e, int state_exp,
                       const int32_t *a0, const int32_t *a_rest, int32_t *restrict sigma,
                       int32_t *restrict act, int32_t *restrict residue,
                       const int32_t *restrict b, int32_t vth, int32_t *s_out,
                       int32_t *rec_sigma, int32_t *rec_act, int32_t *rec_residue, int32_t *lo,
                       int32_t *hi) {
    if (process == 0) {
        SDNN_FRAME(0)
    } else if (process == 1) {
        SDNN_FRAME(1)
    } else {
        SDNN_FRAME(2)
    }
}

/* Frames [f0, f1) of a sigma-delta layer over T steps; see kernels.h. */
void sdnn_run(int64_t f0, int64_t f1, int64_t T, int64_t frames, int64_t n, int process, int e,
              int state_exp, const int32_t *a0, const int32_t *a_rest, int32_t *sigma,
              int32_t *act, int32_t *residue, const int32_t *bias, int64_t bias_frames,
              int32_t vth, int32_t *s_out, int32_t *rec_sigma, int32_t *rec_act,
              int32_t *rec_residue, int32_t *minmax) {
    const int64_t stride = frames * n;
    int32_t lo = 0, hi = 0;
    for (int64_t f = f0; f < f1; f++) {
        const int64_t o = f * n;
        sdnn_frame(process, T, n, stride, e, state_exp, a0 ? a0 + o : 0,
                   a_rest ? a_rest + o : 0, sigma + o, act + o, residue + o,
                   bias + (bias_frames > 1 ? o : 0), vth, s_out + o,
                   rec_sigma ? rec_sigma + o : 0, rec_act ? rec_act + o : 0,
                   rec_residue ? rec_residue + o : 0, &lo, &hi);
    }
    minmax[0] = lo;
    minmax[1] = hi;
}

/* The synapse's post-processing of an exact int32 sum (see kernels.h). */
static inline int32_t post_sum(int32_t acc, int post, int weight_exp) {
    if (post == 1) return wrap24(acc);
    if (post == 2) {
        if (weight_exp > 0) return weight_exp < 32 ? (int32_t)((uint32_t)acc << weight_exp) : 0;
        if (weight_exp < 0) return -weight_exp < 32 ? acc >> -weight_exp : (acc < 0 ? -1 : 0);
    }
    return acc;
}

/* Bit c of word w of the nonzero channels of one input pixel (c_in values). */
static inline uint64_t nonzero_word(const int32_t *restrict x, int64_t c_in, int64_t w) {
    const int64_t lo = w * 64, hi = lo + 64 < c_in ? lo + 64 : c_in;
    uint64_t m = 0;
    int64_t c = lo;
#ifdef __AVX2__
    const __m256i zero = _mm256_setzero_si256();
    for (; c + 8 <= hi; c += 8) {
        const __m256i z = _mm256_cmpeq_epi32(_mm256_loadu_si256((const __m256i *)(x + c)), zero);
        m |= (uint64_t)(uint8_t)~_mm256_movemask_ps(_mm256_castsi256_ps(z)) << (c - lo);
    }
#endif
    for (; c < hi; c++) m |= (uint64_t)(x[c] != 0) << (c - lo);
    return m;
}

/* The frame's inputs are scanned as one flat array, 64 values a word (one vector compare per
   8 values), so that a pixel with few channels (an input layer's 3) costs no loop of its own;
   each event's pixel and channel come from its flat index, and its pixel's taps that land
   from a compact list (no test per missing tap: stride 2 misses three in four). */
#define SCATTER_I32(NAME, K)                                                                   \
    static void NAME(int64_t f0, int64_t f1, int64_t pixels_in, int64_t c_in,                  \
                     const int32_t *restrict in, int64_t pixels_out, int64_t taps,             \
                     const int32_t *restrict starts, const int32_t *restrict pairs,            \
                     const int32_t *restrict table, int64_t c_out, int32_t *restrict out,      \
                     int binary) {                                                             \
        const int64_t size = pixels_in * c_in, words = (size + 63) / 64;                       \
        const uint32_t cin = (uint32_t)c_in;                                                   \
        for (int64_t f = f0; f < f1; f++) {                                                    \
            int32_t *restrict o = out + f * pixels_out * c_out;                                \
            memset(o, 0, sizeof(int32_t) * pixels_out * c_out);                                \
            const int32_t *restrict xf = in + f * size;                                        \
            for (int64_t w = 0; w < words; w++) {                                              \
                uint64_t m = nonzero_word(xf, size, w);                                        \
                while (m) {                                                                    \
                    const uint32_t idx = (uint32_t)(w * 64 + __builtin_ctzll(m));              \
                    m &= m - 1;                                                                \
                    const uint32_t p = idx / cin, c = idx - p * cin;                           \
                    const uint32_t s = binary ? 1u : (uint32_t)xf[idx];                        \
                    const int32_t *restrict wc = table + (int64_t)c * taps * c_out;            \
                    for (int32_t i = starts[p]; i < starts[p + 1]; i++) {                      \
                        int32_t *restrict dst = o + pairs[2 * i];                              \
                        const int32_t *restrict wt = wc + pairs[2 * i + 1];                    \
                        for (int64_t k = 0; k < (K); k++)                                      \
                            dst[k] = (int32_t)((uint32_t)dst[k] + s * (uint32_t)wt[k]);        \
                    }                                                                          \
                }                                                                              \
            }                                                                                  \
        }                                                                                      \
    }

SCATTER_I32(scatter_i24, 24)
SCATTER_I32(scatter_i32c, 32)
SCATTER_I32(scatter_i36, 36)
SCATTER_I32(scatter_i64, 64)
SCATTER_I32(scatter_in, c_out)

#ifdef __AVX2__
/* For each landing output row of pixel p (its `starts`/`pairs` entries), held in K / 8
   registers: acc += MUL(ev_s[e], the K weights at WROW + ev_c[e], WSTEP apart per vector) over
   the pixel's ne events. WROW may use the landing index i. */
#define ADD_EVENTS_TO_LANDING_ROWS(K, WTYPE, WROW, WSTEP, MUL)                                 \
    for (int32_t i = starts[p]; i < starts[p + 1]; i++) {                                      \
        int32_t *restrict dst = o + pairs[2 * i];                                              \
        const WTYPE *restrict w0 = WROW;                                                       \
        __m256i acc[(K) / 8];                                                                  \
        for (int j = 0; j < (K) / 8; j++)                                                      \
            acc[j] = _mm256_loadu_si256((const __m256i *)(dst + 8 * j));                       \
        for (int64_t e = 0; e < ne; e++) {                                                     \
            const __m256i sv = _mm256_set1_epi32(ev_s[e]);                                     \
            const WTYPE *restrict wt = w0 + ev_c[e];                                           \
            for (int j = 0; j < (K) / 8; j++) {                                                \
                const __m256i wv = _mm256_loadu_si256((const __m256i *)(wt + (WSTEP) * j));    \
                acc[j] = _mm256_add_epi32(acc[j], MUL(sv, wv));                                \
            }                                                                                  \
        }                                                                                      \
        for (int j = 0; j < (K) / 8; j++)                                                      \
            _mm256_storeu_si256((__m256i *)(dst + 8 * j), acc[j]);                             \
    }

/* The same sums, pixel by pixel, for wide inputs (many events share a pixel and so its landing
   taps): each landing output row is loaded into registers once, takes the weight rows of all
   the pixel's events, and is stored once (the scatter above loads and stores it per event).
   K: c_out, a multiple of 8 (K / 8 vectors held in registers). */
#define GATHER_PIXEL_I32(NAME, K)                                                              \
    static void NAME(int64_t f0, int64_t f1, int64_t pixels_in, int64_t c_in,                  \
                     const int32_t *restrict in, int64_t pixels_out, int64_t taps,             \
                     const int32_t *restrict starts, const int32_t *restrict pairs,            \
                     const int32_t *restrict table, int64_t c_out, int32_t *restrict out,      \
                     int binary, int32_t *restrict ev_c, int32_t *restrict ev_s) {             \
        const int64_t words = (c_in + 63) / 64, tap_stride = taps * (K);                       \
        (void)c_out;                                                                           \
        for (int64_t f = f0; f < f1; f++) {                                                    \
            int32_t *restrict o = out + f * pixels_out * (K);                                  \
            memset(o, 0, sizeof(int32_t) * pixels_out * (K));                                  \
            for (int64_t p = 0; p < pixels_in; p++) {                                          \
                const int32_t *restrict xp = in + (f * pixels_in + p) * c_in;                  \
                int64_t ne = 0;                                                                \
                for (int64_t w = 0; w < words; w++) {                                          \
                    uint64_t m = nonzero_word(xp, c_in, w);                                    \
                    while (m) {                                                                \
                        const int64_t c = w * 64 + __builtin_ctzll(m);                         \
                        m &= m - 1;                                                            \
                        ev_c[ne] = (int32_t)(c * tap_stride);                                  \
                        ev_s[ne++] = binary ? 1 : xp[c];                                       \
                    }                                                                          \
                }                                                                              \
                if (ne == 0) continue;                                                         \
                ADD_EVENTS_TO_LANDING_ROWS(K, int32_t, table + pairs[2 * i + 1], 8,            \
                                           _mm256_mullo_epi32)                                 \
            }                                                                                  \
        }                                                                                      \
    }

GATHER_PIXEL_I32(gather_i32c, 32)
GATHER_PIXEL_I32(gather_i64, 64)

/* The same with inputs and weights in int16 (|s| < 2^15, |W| < 2^15, the caller checks):
   channels 2j and 2j + 1 of a pixel are one event (either nonzero), and one vpmaddwd adds
   s_2j W_2j + s_2j+1 W_2j+1 for 8 outputs; table16 [c_in / 2][taps][c_out][2]. */
#define GATHER_PAIRS_I16(NAME, K)                                                              \
    static void NAME(int64_t f0, int64_t f1, int64_t pixels_in, int64_t c_in,                  \
                     const int32_t *restrict in, int64_t pixels_out, int64_t taps,             \
                     const int32_t *restrict starts, const int32_t *restrict pairs,            \
                     const int16_t *restrict table16, int32_t *restrict out, int binary,       \
                     int32_t *restrict ev_c, int32_t *restrict ev_s) {                         \
        const int64_t words = (c_in + 63) / 64, pair_stride = taps * (K) * 2;                  \
        for (int64_t f = f0; f < f1; f++) {                                                    \
            int32_t *restrict o = out + f * pixels_out * (K);                                  \
            memset(o, 0, sizeof(int32_t) * pixels_out * (K));                                  \
            for (int64_t p = 0; p < pixels_in; p++) {                                          \
                const int32_t *restrict xp = in + (f * pixels_in + p) * c_in;                  \
                int64_t ne = 0;                                                                \
                for (int64_t w = 0; w < words; w++) {                                          \
                    uint64_t m = nonzero_word(xp, c_in, w);                                    \
                    m = (m | (m >> 1)) & 0x5555555555555555ull; /* even bit: the pair's */     \
                    while (m) {                                                                \
                        const int64_t c = w * 64 + __builtin_ctzll(m);                         \
                        m &= m - 1;                                                            \
                        const int32_t v0 = binary ? xp[c] != 0 : xp[c];                        \
                        const int32_t v1 = binary ? xp[c + 1] != 0 : xp[c + 1];                \
                        ev_c[ne] = (int32_t)((c >> 1) * pair_stride);                          \
                        ev_s[ne++] = (int32_t)((uint32_t)(uint16_t)v0 | ((uint32_t)v1 << 16)); \
                    }                                                                          \
                }                                                                              \
                if (ne == 0) continue;                                                         \
                ADD_EVENTS_TO_LANDING_ROWS(K, int16_t, table16 + 2 * (int64_t)pairs[2 * i + 1], \
                                           16, _mm256_madd_epi16)                              \
            }                                                                                  \
        }                                                                                      \
    }

GATHER_PAIRS_I16(pairs_i32c, 32)
GATHER_PAIRS_I16(pairs_i64, 64)
#endif

/* Frames [f0, f1) of an event-driven conv (or dense: one pixel, one tap) of int32 input
   values; see kernels.h. */
void sparse_conv_i32(int64_t f0, int64_t f1, int64_t pixels_in, int64_t c_in,
                     const int32_t *restrict in, int64_t pixels_out, int64_t taps,
                     const int32_t *restrict starts, const int32_t *restrict pairs,
                     const int32_t *restrict table, const int16_t *restrict table16,
                     int64_t c_out, int32_t *restrict out, int binary, int post,
                     int weight_exp) {
#define SCATTER_ARGS \
    f0, f1, pixels_in, c_in, in, pixels_out, taps, starts, pairs, table, c_out, out, binary
#ifdef __AVX2__
    if (c_in >= 16 && (c_out == 32 || c_out == 64)) {
        int32_t *ev = (int32_t *)malloc(sizeof(int32_t) * 2 * c_in);
        if (ev) {
            const int pairs16 = table16 && c_in % 2 == 0;
#define PAIRS_ARGS f0, f1, pixels_in, c_in, in, pixels_out, taps, starts, pairs, table16, out, binary
            if (pairs16 && c_out == 32)
                pairs_i32c(PAIRS_ARGS, ev, ev + c_in);
            else if (pairs16)
                pairs_i64(PAIRS_ARGS, ev, ev + c_in);
            else if (c_out == 32)
                gather_i32c(SCATTER_ARGS, ev, ev + c_in);
            else
                gather_i64(SCATTER_ARGS, ev, ev + c_in);
#undef PAIRS_ARGS
            free(ev);
            goto post;
        }
    }
#endif
    if (c_out == 24)
        scatter_i24(SCATTER_ARGS);
    else if (c_out == 32)
        scatter_i32c(SCATTER_ARGS);
    else if (c_out == 36)
        scatter_i36(SCATTER_ARGS);
    else if (c_out == 64)
        scatter_i64(SCATTER_ARGS);
    else
        scatter_in(SCATTER_ARGS);
#ifdef __AVX2__
post:
#endif
#undef SCATTER_ARGS
    if (post == 0 || (post == 2 && weight_exp == 0)) return;
    int32_t *restrict o = out + f0 * pixels_out * c_out;
    const int64_t count = (f1 - f0) * pixels_out * c_out;
    for (int64_t i = 0; i < count; i++) o[i] = post_sum(o[i], post, weight_exp);
}

/* Frames [f0, f1) of one step of Lava's DelayDense where every output neuron has one delay for
   all its synapses; see kernels.h. */
void delay_dense_step(int64_t f0, int64_t f1, int64_t n_in, int64_t n_out, int64_t slots,
                      const int32_t *restrict x, int binary, const int32_t *restrict wt,
                      const int64_t *restrict row_delay, int64_t p, int weight_exp,
                      int32_t *restrict buffer, int32_t *restrict sent, int64_t *restrict acc) {
    const int64_t words = (n_in + 63) / 64;
    const int64_t next = (p + 1) % slots;
    for (int64_t f = f0; f < f1; f++) {
        int32_t *restrict buf = buffer + f * n_out * slots;
        int32_t *restrict sf = sent + f * n_out;
        for (int64_t i = 0; i < n_out; i++) {
            sf[i] = buf[i * slots + p];
            buf[i * slots + p] = 0;
        }
        memset(acc, 0, sizeof(int64_t) * n_out);
        const int32_t *restrict xf = x + f * n_in;
        for (int64_t w = 0; w < words; w++) {
            uint64_t m = nonzero_word(xf, n_in, w);
            while (m) {
                const int64_t j = w * 64 + __builtin_ctzll(m);
                m &= m - 1;
                const uint32_t s = binary ? 1u : (uint32_t)xf[j];
                const int32_t *restrict wj = wt + j * n_out;
                /* Lava: every product wraps to int32, the sum over synapses is int64 */
                for (int64_t i = 0; i < n_out; i++) acc[i] += (int32_t)(s * (uint32_t)wj[i]);
            }
        }
        for (int64_t i = 0; i < n_out; i++) {
            int64_t c = acc[i];
            if (weight_exp > 0) c = (int64_t)((uint64_t)c << weight_exp);
            else if (weight_exp < 0) c >>= -weight_exp;
            const int64_t slot = (row_delay[i] + next) % slots;
            int32_t *restrict cell = buf + i * slots + slot;
            *cell = (int32_t)((uint32_t)*cell + (uint32_t)(uint64_t)c);
        }
    }
}
