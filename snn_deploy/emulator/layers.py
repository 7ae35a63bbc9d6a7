"""Per-layer runtime of the emulator: a synapse (conv or dense, dense or sparse evaluation) and a
CUBA neuron population, on torch tensors.

Internal layout: a 3-D layer of Lava shape (x, y, f) is held as a logical (B, f, x, y) tensor in
channels-last memory, so its Lava view ``permute(0, 2, 3, 1)`` is contiguous; a 1-D layer as
(B, n). Conv weights are transposed to (out, in, kx, ky) to correlate over (x, y) directly.

Three exact evaluations, chosen per step from interval bounds (never from data values alone):

- fast: the synapse result is ``64 * a_in`` in float32 (the activation shift folded into the
  weights; exact because every partial sum is an integer below 2**24), and the neuron runs in
  float64 (exact: every value is an integer below 2**36). It is used when the bounds prove that
  none of Lava's wraps can fire: the conv sum stays within 2**17 (so neither its 24-bit wrap nor
  ``u``'s wrap at 2**23 happens) and ``|u| < 2**23`` holds by induction over the decay.
- wrapping: ``a_in`` as an exact float (float64 where sums pass 2**24), the conv's 24-bit wrap
  and ``u``'s single wrap at 2**23 applied in float64, while the bounds prove that no int32
  arithmetic of Lava's overflows (``|u| < 2**31 - 2**23 - 2**22``).
- reference: :func:`snn_deploy.emulator.synapse.conv_synapse` / ``dense_synapse`` and
  :func:`snn_deploy.emulator.cuba.cuba_step`, int64 with every wrap, for the rest.

Both give Lava's integers; the tests hold them to each other and to Lava.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from snn_deploy.emulator import cuba, native
from snn_deploy.emulator.messages import internal_from_lava, lava_view
from snn_deploy.emulator.native import current_mode, uniform_decays, zero
from snn_deploy.emulator.sparse import SparseConv, sparse_dense
from snn_deploy.emulator.synapse import (
    FLOAT32_EXACT,
    conv2d_exact,
    conv_output,
    dense_output,
    exact_float_dtype,
    exact_float_ops,
    netx_dense_weights,
)
from snn_deploy.netx import NetxLayer, NeuronParams

FAST_A_LIMIT = 1 << 17  # |a_in| below this: 64 * a_in stays inside u's 24 bits
U_LIMIT = float(cuba.UV_MAX)  # |u| < 2**23: Lava's single wrap of u cannot fire
# |u| below this: v_dec + u + bias (|v| < 2**23, |bias| <= 2**21) cannot overflow int32
U_WRAP_LIMIT = float(2**31 - 2**23 - 2**22)
INT32_LIMIT = float(2**31)
MODES = ("dense", "sparse")


@dataclass
class SynapseOutput:
    """A synapse's output for one step, ``a_in`` of the next, in one of four forms (``kind``):
    "scaled" ``64 * a_in`` as an exact float, "float" ``a_in`` as an exact float, "int" ``a_in``
    as int64, and (native kernels only) "exact32": the exact int32 / float32 sum, still to be
    wrapped to 24 bits where ``wrap24``. ``bound`` >= max |a_in|."""

    value: torch.Tensor
    kind: str
    bound: float
    wrap24: bool = False

    def a_in(self) -> torch.Tensor:
        if self.kind == "scaled":
            return torch.div(self.value.double(), 64).round().long()
        if self.kind == "float":
            return self.value.double().round().long()
        return self.value

    def scaled_value(self) -> torch.Tensor:
        """``64 * a_in`` as a float64 tensor (exact: |a_in| < 2**31)."""
        return self.value if self.kind == "scaled" else self.value.double() * 64


@dataclass
class Tracking:
    """Which pixels of a native conv layer an input event has reached since their state was
    last zero (``flags``, uint8 per frame and pixel), and the state ``bg`` (frames, 2 (u, v),
    channels) int32 that every other neuron of its channel holds (``conv_lif_tracked``)."""

    flags: torch.Tensor
    bg: torch.Tensor


def wrap24_float(x: torch.Tensor) -> torch.Tensor:
    """Signed 24-bit wrap of exact integer floats (what Lava's Conv does to its int32 sums)."""
    return x - torch.floor((x + cuba.UV_MAX) / 2**24) * 2**24


def _param(value: np.ndarray, lava_shape, device) -> torch.Tensor:
    """A per-channel (or scalar) neuron parameter shaped to broadcast in the internal layout."""
    value = np.asarray(value, dtype=np.int64)
    t = torch.as_tensor(value, device=device)
    if value.ndim == 0:
        return t
    return t.reshape(1, -1, 1, 1) if len(lava_shape) == 3 else t.reshape(1, -1)


class Neurons:
    """A CUBA-LIF population with Lava's fixed-point semantics (state ``u``, ``v``)."""

    def __init__(
        self,
        spec: NeuronParams,
        lava_shape: tuple[int, ...],
        device: torch.device,
        native: bool = False,
    ):
        self.spec = spec
        self.native = native
        self.lava_shape = lava_shape
        self.fmt = torch.channels_last if len(lava_shape) == 3 else torch.contiguous_format
        self.internal_shape = (
            (lava_shape[2], lava_shape[0], lava_shape[1]) if len(lava_shape) == 3 else lava_shape
        )
        self.device = device
        self.du = _param(spec.du, lava_shape, device)
        self.dv = _param(spec.dv, lava_shape, device)
        keep_u = cuba.DECAY_UNITY - (np.asarray(spec.du) + 1)
        keep_v = cuba.DECAY_UNITY - np.asarray(spec.dv)
        self.keep_u_max = float(np.max(keep_u)) / cuba.DECAY_UNITY
        self.u_forgets = bool(np.all(keep_u == 0))
        self.keep_u = (_param(keep_u, lava_shape, device).double() / cuba.DECAY_UNITY).to(device)
        self.keep_v = (_param(keep_v, lava_shape, device).double() / cuba.DECAY_UNITY).to(device)
        self.keep_v_is_one = bool(np.all(keep_v == cuba.DECAY_UNITY))
        self.threshold = float(spec.vth << cuba.VTH_SHIFT)
        if native:  # per index of the fastest axis of the state's memory (Lava's last axis)
            channels = lava_shape[-1]
            unity = float(cuba.DECAY_UNITY)
            keep_u_f = np.broadcast_to(keep_u / unity, (channels,)).astype(np.float64)
            keep_v_i = np.broadcast_to(keep_v, (channels,)).astype(np.int32)
            self.keep_u_native = torch.as_tensor(keep_u_f.copy())
            self.keep_v_native = torch.as_tensor(keep_v_i.copy())
            self.u_mode_native = current_mode(self.keep_u_native)
            self.uniform_native = uniform_decays(self.keep_u_native, self.keep_v_native)
        self.set_bias(spec.bias_mant)
        self.u = self.v = None
        self.masks = None
        self.u_bound = 0.0
        self.tracking_buffers: Tracking | None = None  # kept between runs (reset zeroes them)

    def set_bias(self, bias_mant: np.ndarray | torch.Tensor) -> None:
        """Replace ``bias_mant``: Lava order, (*shape) or (B, *shape); int16-wrapped like Lava."""
        bias = torch.as_tensor(np.asarray(bias_mant), dtype=torch.int64)
        batched = bias.dim() == len(self.lava_shape) + 1
        if not batched:
            bias = torch.broadcast_to(bias, self.lava_shape).unsqueeze(0)
        if tuple(bias.shape[1:]) != tuple(self.lava_shape):
            raise ValueError(f"bias of shape {tuple(bias.shape)} does not fit {self.lava_shape}")
        per_channel = len(self.lava_shape) == 3 and (
            np.ndim(bias_mant) <= 1 or torch.equal(bias, bias[:, :1, :1].expand_as(bias))
        )
        if per_channel:  # (B, 1, 1, f): the torch paths broadcast it (a conv layer's 82 M
            bias = bias[:, :1, :1]  # neurons would hold 1.3 GB of copies of f values)
        bias = cuba.wrap_int(bias, 16)
        self.bias_mant = internal_from_lava(bias).to(self.device)
        eff = cuba.effective_bias(self.bias_mant, self.spec.bias_exp)
        self.bias_zero = not bool(eff.any())
        self.bias_eff = eff.double()
        if self.native:  # the kernels read one bias per neuron
            full = lava_view(eff).expand(eff.shape[0], *self.lava_shape)
            self.bias_native = full.to(torch.int32).contiguous().reshape(-1)
        self.tracking = None  # the touched pixels' flags describe a state with the old bias
        self._bias_by_channel = None

    def reset(self, batch: int) -> None:
        shape = (batch, *self.internal_shape)
        if self.native and self.u is not None and tuple(self.u.shape) == shape:
            # the kernels own these and update them in place: zeroing them again spares the
            # page faults of fresh allocations (a large share of short batched runs). memset,
            # not zero_(): torch's parallel fill leaves OpenMP threads spinning on the cores
            # the kernels' threads are about to use
            zero(self.u)
            zero(self.v)
        else:
            dtype = torch.int32 if self.native else torch.float64
            self.u = torch.zeros(shape, dtype=dtype, device=self.device).contiguous(
                memory_format=self.fmt
            )
            self.v = torch.zeros_like(self.u)
        self.u_bound = 0.0
        # every neuron's state is zero: none touched, the background's state zero too
        self.tracking = None
        if self.native and len(self.lava_shape) == 3:
            pixels = batch * self.lava_shape[0] * self.lava_shape[1]
            track = self.tracking_buffers
            if track is None or track.flags.numel() != pixels:
                track = self.tracking_buffers = Tracking(
                    torch.empty(pixels, dtype=torch.uint8),
                    torch.empty((batch, 2, self.lava_shape[2]), dtype=torch.int32),
                )
            zero(track.flags)  # memset, not a torch fill (see above)
            zero(track.bg)
            self.tracking = track
        if self.bias_eff.shape[0] not in (1, batch):
            raise ValueError(f"bias for {self.bias_eff.shape[0]} frames, state for {batch}")

    @property
    def bias_by_channel(self) -> bool:
        """Whether every pixel of a channel has the same bias (native 3-D layers; a conv
        layer's bias is per channel): then its untouched neurons share one trajectory."""
        if self._bias_by_channel is None:
            b = self.bias_native.reshape(-1, int(np.prod(self.lava_shape[:2])), self.lava_shape[2])
            self._bias_by_channel = bool(torch.equal(b, b[:, :1].expand_as(b)))
        return self._bias_by_channel

    def resets_at(self, t: int) -> bool:
        """Whether LIFReset zeroes u and v before the dynamics of (1-based) step ``t``."""
        spec = self.spec
        return spec.reset_interval is not None and t % spec.reset_interval == spec.reset_offset

    def step(self, syn: SynapseOutput | None, t: int, want_masks: bool = False) -> torch.Tensor:
        """Advance one step with this step's synaptic input; returns the spikes (bool, or
        float32 0/1 from the native kernel, which with ``want_masks`` also leaves the spiking
        channels' bit masks in ``self.masks`` for a native sparse convolution)."""
        self.masks = None
        self.tracking = None  # stepped neuron by neuron: the flags no longer describe the state
        if self.native:
            return self._native(syn, t, want_masks)
        if self.resets_at(t):
            self.u.zero_()
            self.v.zero_()
            self.u_bound = 0.0
        a_bound = 0.0 if syn is None else syn.bound
        u_bound = self.u_bound * self.keep_u_max + 64.0 * a_bound
        if syn is None or (syn.kind == "scaled" and u_bound < U_LIMIT):
            s = self._fast(syn)
            self.u_bound = u_bound
        elif syn.kind != "int" and u_bound < U_WRAP_LIMIT:
            s = self._wrapping(syn, wrap_u=u_bound >= U_LIMIT)
            self.u_bound = u_bound
        else:
            s = self._reference(syn)
            self.u_bound = float(self.u.abs().max()) if self.u.numel() else 0.0
        return s

    def _voltage(self) -> torch.Tensor:
        v = self.v if self.keep_v_is_one else torch.mul(self.v, self.keep_v).trunc_()
        v = v + self.u
        if not self.bias_zero:
            v += self.bias_eff
        v.clamp_(-cuba.V_LIMIT, cuba.V_LIMIT)
        s = v > self.threshold
        self.v = v.masked_fill_(s, 0.0)
        return s

    def _fast(self, syn: SynapseOutput | None) -> torch.Tensor:
        if self.u_forgets:
            self.u = syn.value if syn is not None else torch.zeros_like(self.v)
        else:
            u = torch.mul(self.u, self.keep_u).trunc_()
            if syn is not None:
                u += syn.value
            self.u = u
        return self._voltage()

    def _wrapping(self, syn: SynapseOutput, wrap_u: bool) -> torch.Tensor:
        x = syn.scaled_value()
        if not self.u_forgets:
            x = torch.mul(self.u, self.keep_u).trunc_() + x
        if wrap_u:  # Lava: -2**24 above 2**23, then +2**24 at or below -2**23
            x = torch.where(x > cuba.UV_MAX, x - 2 * cuba.UV_MAX, x)
            x = torch.where(x <= -cuba.UV_MAX, x + 2 * cuba.UV_MAX, x)
        self.u = x
        return self._voltage()

    def _native(self, syn: SynapseOutput | None, t: int, want_masks: bool) -> torch.Tensor:
        if syn is None:
            a_in, wrap = None, False
        elif syn.kind == "exact32":
            a_in, wrap = syn.value.contiguous(memory_format=self.fmt), syn.wrap24
        else:
            a_in, wrap = syn.a_in().to(torch.int32).contiguous(memory_format=self.fmt), False
        spikes = torch.empty_like(self.u, dtype=torch.float32)
        if want_masks:
            rows = self.u.numel() // self.lava_shape[-1]
            self.masks = torch.empty(
                rows * native.mask_words(self.lava_shape[-1]), dtype=torch.int64
            )
        native.lif_step(a_in, wrap, self.u, self.v, self.keep_u_native, self.keep_v_native,
                        self.bias_native, self.spec.vth << cuba.VTH_SHIFT, self.resets_at(t),
                        spikes, self.masks, self.u_mode_native, self.uniform_native)  # fmt: skip
        return spikes

    def _reference(self, syn: SynapseOutput | None) -> torch.Tensor:
        a_in = torch.zeros_like(self.v, dtype=torch.int64) if syn is None else syn.a_in()
        u, v, s = cuba.cuba_step(
            self.u.long(),
            self.v.long(),
            a_in,
            self.du,
            self.dv,
            self.bias_mant,
            self.spec.bias_exp,
            self.spec.vth,
        )
        self.u, self.v = u.double(), v.double()
        return s


class ConvSynapse:
    """Lava's fixed-point Conv on the internal (B, C, x, y) layout."""

    def __init__(self, spec: NetxLayer, device: torch.device):
        self.spec = spec
        # HDF5 (out, in, ky, kx) -> (out, in, kx, ky): correlation over the internal (x, y) axes
        w = torch.as_tensor(spec.weight.transpose(0, 1, 3, 2).copy(), dtype=torch.int64)
        self.weight = w.to(device)
        self.unit_bound = float(w.abs().reshape(w.shape[0], -1).sum(1).max()) if w.numel() else 0.0
        self.weight64_f32 = (w * 64).float().contiguous(memory_format=torch.channels_last)
        self.weight64_f32 = self.weight64_f32.to(device)
        self.args = dict(
            stride=spec.stride, padding=spec.padding, dilation=spec.dilation, groups=spec.groups
        )
        self.out_shape = (spec.shape[2], spec.shape[0], spec.shape[1])
        self._sparse = self._native_taps = self._float_in = None
        self._weights: dict[torch.dtype, torch.Tensor] = {}

    def __call__(
        self,
        x: torch.Tensor,
        x_max: float,
        mode: str,
        native: bool = False,
        masks: torch.Tensor | None = None,
    ) -> SynapseOutput:
        bound = self.unit_bound * x_max
        if native and bound < FLOAT32_EXACT and x_max < FLOAT32_EXACT:
            wrap = bound >= cuba.UV_MAX
            a_bound = min(bound, float(cuba.UV_MAX))
            if mode == "sparse":
                return SynapseOutput(self.sparse().native(x, masks), "exact32", a_bound, wrap)
            with exact_float_ops():
                value = self._conv(x.float(), self._weight(torch.float32))
            return SynapseOutput(value, "exact32", a_bound, wrap)
        if bound < FAST_A_LIMIT and not native:
            if mode == "sparse":
                return SynapseOutput(self.sparse().scaled(x), "scaled", bound)
            with exact_float_ops():
                value = self._conv(x.float(), self.weight64_f32)
            return SynapseOutput(value, "scaled", bound)
        dtype = exact_float_dtype(bound)
        if mode == "sparse":
            acc = self.sparse().exact(x, dtype)
        else:
            with exact_float_ops():
                acc = self._conv(x.to(dtype), self._weight(dtype))
        if bound < INT32_LIMIT:  # Lava's int32 cast is exact; its 24-bit wrap, in float
            wrapped = acc if bound < cuba.UV_MAX else wrap24_float(acc.double())
            return SynapseOutput(wrapped, "float", min(bound, float(cuba.UV_MAX)))
        return SynapseOutput(conv_output(acc), "int", float(cuba.UV_MAX))

    def message_i32(self, x: torch.Tensor, x_max: float, graded: bool, mode: str,
                    out: torch.Tensor | None = None):  # fmt: skip
        """What Lava's Conv sends for the int32 input ``x`` (N, *input_shape) in Lava order
        (``x_max`` >= max |x|; not ``graded``: every nonzero is 1), as int32 (N, *shape) in Lava
        order, contiguous (into ``out`` if given: a contiguous int32 buffer of that shape, which
        spares the page faults of a fresh one); None where no exact int32 evaluation is proven
        (the sum bound): the C scatter (sparse mode; int32 sums) or a float32 convolution
        (dense mode; sums below 2**24), then the 24-bit wrap only where the bound passes 2**23."""
        bound = self.unit_bound * (x_max if graded else 1.0)
        wrap = bound >= cuba.UV_MAX
        n, spec = x.shape[0], self.spec
        if mode == "sparse" and bound < INT32_LIMIT and native.available():
            if self._native_taps is None:  # the C scatter's tables, built once
                rows, table = self.sparse().native_tables()
                taps = native.compact_taps(rows, spec.shape[2])
                self._native_taps = (taps, table, native.pair_table(table))
            taps, table, table16 = self._native_taps
            x_in, y_in, c_in = spec.input_shape
            flat = x.reshape(n, x_in * y_in, c_in)
            narrow = not graded or x_max < 2**15  # the inputs fit int16
            out = native.sparse_conv_i32(flat, taps, table, spec.shape[0] * spec.shape[1],
                                         not graded, 1 if wrap else 0, out=out,
                                         table16=table16 if narrow else None)  # fmt: skip
            return out.reshape(n, *spec.shape)
        if mode == "dense" and bound < FLOAT32_EXACT:  # x_max < 2**24 too (integer weights)
            # the float input in a buffer kept between calls (a fresh one costs page faults)
            if self._float_in is None or self._float_in.shape != x.shape:
                self._float_in = torch.empty(x.shape, dtype=torch.float32)
            xf = self._float_in.copy_(x if graded else x != 0).permute(0, 3, 1, 2)
            with exact_float_ops():
                acc = self._conv(xf, self._weight(torch.float32))
            if out is None:
                out = torch.empty((n, *spec.shape), dtype=torch.int32)
            out = out.view(n, *spec.shape)
            out.copy_(lava_view(acc))  # exact integers: the cast loses nothing
            if wrap:  # |sum| < 2**24: the wrap does not overflow int32
                out.add_(cuba.UV_MAX).bitwise_and_(0xFFFFFF).sub_(cuba.UV_MAX)
            return out
        return None

    def _conv(self, x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        return conv2d_exact(x, weight, **self.args)

    def _weight(self, dtype: torch.dtype) -> torch.Tensor:
        if dtype not in self._weights:
            w = self.weight.to(dtype)
            self._weights[dtype] = w.contiguous(memory_format=torch.channels_last)
        return self._weights[dtype]

    def sparse(self):
        if self._sparse is None:
            self._sparse = SparseConv(self.weight, self.spec, self.weight.device)
        return self._sparse


class DenseSynapse:
    """Lava's fixed-point Dense after netx's weight re-quantisation, on (B, n) inputs."""

    def __init__(self, spec: NetxLayer, device: torch.device, prepared=None):
        """``prepared``: :class:`DenseWeights` to use instead of netx's of ``spec.weight``
        (the two synapses of a ``dense_rec`` layer share one optimisation)."""
        self.spec = spec
        prepared = prepared if prepared is not None else netx_dense_weights(spec.weight)
        w = torch.as_tensor(prepared.weights.astype(np.int64))
        if spec.flatten_input:
            # netx flattens (x, y, f) in (f, y, x) order; the internal flat order is (x, y, f)
            x, y, f = spec.input_shape
            netx_index = np.arange(x * y * f).reshape(f, y, x).transpose(2, 1, 0).reshape(-1)
            w = w[:, torch.as_tensor(netx_index)]
        self.weight = w.to(device)
        self.weight_exp = prepared.weight_exp
        self.graded = spec.input_message_bits > 0
        self.unit_bound = float(w.abs().sum(1).max()) if w.numel() else 0.0
        self.shift = -self.weight_exp
        self.weight_f32 = (w * (64 if self.shift == 0 else 1)).float().to(device)
        self.weight_t_f32 = self.weight_f32.T.contiguous()
        self._weights: dict[torch.dtype, torch.Tensor] = {}
        self._native = None  # the C scatter's (rows, table), built on first use

    def flat(self, x: torch.Tensor) -> torch.Tensor:
        return x.permute(0, 2, 3, 1).reshape(x.shape[0], -1) if x.dim() == 4 else x

    def __call__(
        self,
        x: torch.Tensor,
        x_max: float,
        mode: str,
        native: bool = False,
        masks: torch.Tensor | None = None,
    ) -> SynapseOutput:
        x = self.flat(x)
        bound = self.unit_bound * x_max
        k = self.shift
        a_bound = bound / 2.0**k + 1 if k >= 0 else bound * 2.0**-k
        fast = k >= 0 and bound * 64 < FLOAT32_EXACT and a_bound < FAST_A_LIMIT
        if fast and not native:
            acc = self._accumulate(x, self.weight_t_f32, mode)
            if k > 0:  # floor(acc / 2**k) is Lava's arithmetic right shift
                acc = torch.floor(acc * 2.0**-k) * 64
            return SynapseOutput(acc, "scaled", a_bound)
        dtype = exact_float_dtype(bound)
        acc = self._accumulate(x.to(dtype), self._weight_t(dtype), mode)
        if bound < INT32_LIMIT and a_bound < INT32_LIMIT:  # no int32 wrap anywhere
            a = torch.floor(acc.double() * 2.0**-k) if k > 0 else acc * 2.0**-k
            return SynapseOutput(a, "float", a_bound)
        return SynapseOutput(dense_output(acc, self.weight_exp, self.graded), "int", INT32_LIMIT)

    def message_i32(self, x: torch.Tensor, x_max: float, graded: bool, mode: str,
                    out: torch.Tensor | None = None):  # fmt: skip
        """What Lava's Dense sends for the int32 input ``x`` (N, ...) in Lava order (flattened
        here; ``x_max`` >= max |x|; not ``graded``: every nonzero is 1), as (N, out) int32
        (sparse mode: into ``out`` if given, as :meth:`ConvSynapse.message_i32`); None where
        the sum bound does not prove it within int32 (then no wrap of Lava's fires before the
        shift, binary and graded alike), or the shift is 32 or more. Sparse mode: the C
        scatter; dense: an exact float matmul."""
        bound = self.unit_bound * (x_max if graded else 1.0)
        exp = self.weight_exp
        if bound >= INT32_LIMIT or not -32 < exp < 32:
            return None
        x = x.reshape(x.shape[0], -1)
        if mode == "sparse" and native.available():
            if self._native is None:  # one pixel, one tap
                table = self.weight.T.to(torch.int32).contiguous().unsqueeze(1)
                one = native.compact_taps(torch.zeros((1, 1), dtype=torch.int32), table.shape[2])
                self._native = (one, table)
            taps, table = self._native
            out = native.sparse_conv_i32(x.unsqueeze(1), taps, table, 1, not graded, 2, exp,
                                         out=out)  # fmt: skip
            return out.reshape(x.shape[0], -1)
        if mode != "dense":
            return None
        dtype = exact_float_dtype(bound)
        with exact_float_ops():
            acc = (x if graded else x != 0).to(dtype) @ self._weight_t(dtype)
        acc = acc.to(torch.int32)  # exact: |sum| <= bound < 2**31
        if exp < 0:
            return acc >> -exp  # arithmetic, as Lava's right_shift
        return cuba.wrap32(acc.long() << exp).to(torch.int32) if exp > 0 else acc

    def _weight_t(self, dtype: torch.dtype) -> torch.Tensor:
        if dtype not in self._weights:
            self._weights[dtype] = self.weight.to(dtype).T.contiguous()
        return self._weights[dtype]

    def _accumulate(self, x: torch.Tensor, weight_t: torch.Tensor, mode: str) -> torch.Tensor:
        if mode == "sparse":
            return sparse_dense(x, weight_t)
        with exact_float_ops():
            return x.to(weight_t.dtype) @ weight_t
