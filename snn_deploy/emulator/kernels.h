/* The native kernels' ABI: prototypes and the argument struct, declared once.

   kernels.c implements them; snn_deploy/emulator/native.py mirrors them with ctypes and checks,
   when it loads the library, that its ConvLifArgs has the size snn_conv_lif_args_size() reports
   (a mismatch falls back to the torch path with a warning). Change both sides together. */
#ifndef SNN_DEPLOY_KERNELS_H
#define SNN_DEPLOY_KERNELS_H

#include <stdint.h>

typedef struct {
    int64_t T, pixels_in, c_in, words_in, taps, pixels_out, c_out, words_out, frames;
    const uint64_t *in_masks; /* [frames][T][pixels_in][words_in]: the input at steps 1..T */
    const int32_t *in_vals;   /* NULL (binary) or [frames][T][pixels_in][c_in] graded values */
    const int32_t *rows;      /* [pixels_in][taps]: output pixel of each tap, or -1 */
    const int32_t *table;     /* [c_in][taps][c_out] */
    const int16_t *table16;   /* NULL, or the table in int16: every sum fits int16 */
    const int64_t *tiles;     /* [n_tiles][4]: output pixels [p0, p1) (whole rows), input
                                 pixels [q0, q1) whose taps can land there */
    int64_t n_tiles;
    const int32_t *a0;        /* NULL or [frames][pixels_out][c_out]: a_in of step 1 */
    int32_t *a_next;          /* NULL or [frames][pixels_out][c_out]: conv of the input at T */
    int32_t *u, *v;           /* [frames][pixels_out][c_out], in and out */
    int u_mode;               /* 1: u forgets, 2: u keeps, 0: per-channel keep_u */
    int small;                /* every |a_in| < 2^17 (see LIF_FLAT) */
    int bias_zero;            /* every bias is 0 */
    const double *keep_u;     /* [c_out] */
    const int32_t *keep_v;    /* [c_out] */
    const int32_t *bias;      /* [bias_frames][pixels_out][c_out], Lava's effective bias */
    int64_t bias_frames;
    int32_t vth;              /* vth << 6 */
    const uint8_t *resets;    /* [T]: LIFReset zeroes u and v before step k + 1 */
    uint64_t *out_masks;      /* NULL or [frames][T][pixels_out][words_out] */
    int8_t *rec_s;            /* NULL or [frames][T][pixels_out][c_out] */
    int32_t *rec_u, *rec_v;   /* NULL or [frames][T][pixels_out][c_out] */
} conv_lif_args;

/* sizeof(conv_lif_args) as this library was compiled. */
int64_t snn_conv_lif_args_size(void);

void lif_step(int64_t r0, int64_t r1, int64_t channels, int a_kind, const void *a,
              int do_wrap24, int32_t *restrict u, int32_t *restrict v, int u_mode, int uniform,
              const double *restrict keep_u, const int32_t *restrict keep_v,
              const int32_t *restrict bias, int64_t bias_len, int32_t vth,
              float *restrict spikes, uint64_t *restrict masks);

void sparse_conv(int64_t f0, int64_t f1, int64_t pixels_in, int64_t c_in,
                 const float *restrict in, int64_t pixels_out, int64_t taps,
                 const int32_t *restrict rows, const int32_t *restrict table, int64_t c_out,
                 int32_t *restrict out, uint64_t *restrict masks, int masks_ready, int binary);

void masks_time_last(int64_t f0, int64_t f1, int64_t pixels, int64_t channels, int64_t T,
                     const uint8_t *restrict x, uint64_t *restrict masks);

/* Pixels [p0, p1) of x [frames][pixels][channels][T] int32 -> masks [frames][T][pixels]
   [words] of its nonzeros and vals [frames][T][pixels][channels], the values transposed. */
void values_time_last(int64_t p0, int64_t p1, int64_t frames, int64_t pixels,
                      int64_t channels, int64_t T, const int32_t *restrict x,
                      uint64_t *restrict masks, int32_t *restrict vals);

void masks_unpack(int64_t rows, int64_t channels, const uint64_t *restrict masks,
                  uint8_t *restrict out);

void masks_i32(int64_t r0, int64_t r1, int64_t channels, const int32_t *restrict x,
               uint64_t *restrict masks);

void conv_lif_run(const conv_lif_args *a, int64_t i0, int64_t i1, int32_t *restrict acc,
                  int8_t *restrict sb, int32_t *restrict kv_t, double *restrict ku_t);

/* conv_lif_run where only the touched pixels are stepped neuron by neuron and the untouched
   ones share their channel's background trajectory (kernels.c); the same integers. a->tiles:
   parts of whole output rows; acc_all [frames][pixels_out][c_out] zero (left zero); flags_all
   [frames][pixels_out] the touched pixels, in and out; bg_in / bg_out [frames][2][c_out] the
   background's u, v before / after. */
void conv_lif_tracked(const conv_lif_args *a, int64_t i0, int64_t i1, int32_t *restrict acc_all,
                      uint8_t *restrict flags_all, const int32_t *restrict bg_in,
                      int32_t *restrict bg_out);

/* Frames [f0, f1) of a sigma-delta layer (frames x n neurons, int32 state sigma / act /
   residue [frames][n], updated in place) over T steps, Lava's fixed-point SDN models exactly:
   process 0 Delta (a = a_in << e), 1 Sigma (s = sigma += a_in), 2 SigmaDelta (ReLU, bias);
   e = spike_exp + state_exp, 0 <= e, state_exp < 32; vth: wrap32(vThMant << e). Step k takes
   a_in from a0 (k == 0) or a_rest + (k - 1) * frames * n (NULL: zero input), [frames][n]
   each; s_out [T][frames][n]; rec_* NULL or [T][frames][n]: the state after each step. bias
   [bias_frames][n] (1 or frames), already scaled. minmax[0], minmax[1]: the least and greatest
   message sent (0 included). */
void sdnn_run(int64_t f0, int64_t f1, int64_t T, int64_t frames, int64_t n, int process, int e,
              int state_exp, const int32_t *a0, const int32_t *a_rest, int32_t *sigma,
              int32_t *act, int32_t *residue, const int32_t *bias, int64_t bias_frames,
              int32_t vth, int32_t *s_out, int32_t *rec_sigma, int32_t *rec_act,
              int32_t *rec_residue, int32_t *minmax);

/* Event-driven conv of int32 values in [frames][pixels_in][c_in] (binary: every nonzero is
   1); table [c_in][taps][c_out] as sparse_conv's; the taps of input pixel p that land are
   pairs[2i], pairs[2i + 1] for i in [starts[p], starts[p + 1]): the output offset r * c_out
   and the table offset tap * c_out. out [frames][pixels_out][c_out] = post(sum), the sum
   exact in int32 (the caller bounds it): post 0 none, 1 Lava Conv's signed 24-bit wrap, 2
   Lava Dense's shift by weight_exp (left, wrapping, where > 0). A dense synapse is one pixel
   with one tap. table16: NULL, or the table as int16 pairs [c_in / 2][taps][c_out][2] of
   channels 2j, 2j + 1, usable when every |input| < 2^15 (the caller's bound). */
void sparse_conv_i32(int64_t f0, int64_t f1, int64_t pixels_in, int64_t c_in,
                     const int32_t *restrict in, int64_t pixels_out, int64_t taps,
                     const int32_t *restrict starts, const int32_t *restrict pairs,
                     const int32_t *restrict table, const int16_t *restrict table16,
                     int64_t c_out, int32_t *restrict out, int binary, int post,
                     int weight_exp);

/* Frames [f0, f1) of one step of Lava's DelayDense (int32 buffer [frames][n_out][slots], in
   place) where output neuron i has one delay row_delay[i] for all its synapses: sends slot p
   into sent [frames][n_out] and clears it, then adds wrap32(sum_j wrap32(W_ij x_j) shifted by
   weight_exp) (an int64 sum) into slot (row_delay[i] + p + 1) % slots. x [frames][n_in]
   (binary: nonzero is 1), wt [n_in][n_out] = W^T; acc: n_out int64 of scratch. */
void delay_dense_step(int64_t f0, int64_t f1, int64_t n_in, int64_t n_out, int64_t slots,
                      const int32_t *restrict x, int binary, const int32_t *restrict wt,
                      const int64_t *restrict row_delay, int64_t p, int weight_exp,
                      int32_t *restrict buffer, int32_t *restrict sent, int64_t *restrict acc);

#endif
