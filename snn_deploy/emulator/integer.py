"""The integer process model: any layer in Lava-order integers, as Lava's CPU models hold it.

It runs what the LIF model (:mod:`.lif`) does not: sigma-delta neurons (the C kernel
``sdnn_run``, Lava's own numpy int32 operations, or torch on any device), graded messages,
per-synapse delays (Lava's ``DelayDense``), ``dense_rec``, and CUBA neurons behind those
synapses (:func:`snn_deploy.emulator.cuba.cuba_step`). Timing is Lava's (see
:mod:`snn_deploy.emulator.process`). A delayed dense synapse (netx's ``max_delay`` 62) keeps a
buffer of 63 future steps per output neuron: it sends column 0, shifts the buffer one step and
adds this step's contributions, synapse ``(i, j)`` into column ``delay[i, j]``::

    contrib[i, d] = sum_{j: delay[i, j] == d} wrap32(W[i, j] * s[j])     (int64 sum)
    buffer        = wrap32(shift(buffer) + (contrib >> -weight_exp))

``dense_rec`` adds its recurrent synapse's message (its own spikes of the step before, through
``weight_rec`` with the layer's input message width, as netx builds it) to the forward one in
int32. An SDNN input layer (Lava's ``Delta``) takes the input directly, as lava-dl feeds it
(``source.s_out.connect(net.in_layer.neuron.a_in)``), with no synapse delay. The synapse ops are
those of :mod:`snn_deploy.emulator.layers` (dense and sparse modes).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from snn_deploy.emulator import cuba, native
from snn_deploy.emulator.layers import ConvSynapse, DenseSynapse
from snn_deploy.emulator.messages import (
    Message,
    RunConfig,
    Sequence,
    abs_max,
    internal_from_lava,
    lava_view,
)
from snn_deploy.emulator.process import LayerProcess
from snn_deploy.emulator.sigma_delta import (
    SigmaDeltaState,
    SigmaDeltaStateNumpy,
    scaled,
    sigma_delta_step,
    sigma_delta_step_numpy,
)
from snn_deploy.emulator.synapse import netx_dense_weights, netx_recurrent_weights
from snn_deploy.errors import UserError
from snn_deploy.netx import NetxLayer

DELAY_SLOTS = 63  # netx's DelayDense(max_delay=62): a buffer of max_delay + 1 steps


def _flat_index(spec: NetxLayer) -> np.ndarray | None:
    """netx flattens a 3-D (x, y, f) input in (f, y, x) order; the columns of the weights in the
    emulator's (x, y, f) flat order."""
    if not spec.flatten_input:
        return None
    x, y, f = spec.input_shape
    return np.arange(x * y * f).reshape(f, y, x).transpose(2, 1, 0).reshape(-1)


class DelayDenseSynapse:
    """Lava's fixed-point ``DelayDense`` after netx's weight re-quantisation (module docstring).

    The 63 future steps are a ring (slot ``(p + d) % 63`` is sent ``d + 1`` steps from now), which
    is Lava's shift-by-one buffer without moving it. Where every output neuron has one delay for
    all its synapses (N-DNS) and no product can leave int32, the contributions are one exact
    matmul added into one slot per neuron; else every synapse is scattered into its slot."""

    def __init__(self, spec: NetxLayer, device: torch.device, use_native: bool = False):
        prepared = netx_dense_weights(spec.weight)
        w, d = prepared.weights.astype(np.int64), spec.delay
        index = _flat_index(spec)
        if index is not None:
            w, d = w[:, index], d[:, index]
        if d.size and d.max() >= DELAY_SLOTS:
            raise UserError(f"{spec.name}: delay {int(d.max())} beyond netx's {DELAY_SLOTS - 1}")
        self.weight = torch.as_tensor(w, device=device)
        self.delay = torch.as_tensor(d, device=device)
        self.weight_exp = prepared.weight_exp
        per_row = d.size == 0 or bool(np.all(d == d[:, :1]))
        self.row_delay = torch.as_tensor(d[:, 0] if d.size else np.zeros(len(w), np.int64),
                                         device=device) if per_row else None  # fmt: skip
        self.w_max = float(np.abs(w).max()) if w.size else 0.0
        self.row_sum = float(np.abs(w).sum(1).max()) if w.size else 0.0
        self.weight_t64 = self.weight.double().T.contiguous()
        # the C kernel (one delay per output neuron): int32 weights and buffer
        self.native = (use_native and per_row and -32 < self.weight_exp < 32
                       and w.size > 0)  # fmt: skip
        if self.native:
            self.weight_t_i32 = self.weight.T.to(torch.int32).contiguous()
            self.row_delay = self.row_delay.long().contiguous()
        self.buffer: torch.Tensor | None = None
        self.slot = 0

    def reset(self, n: int) -> None:
        shape = (n, self.weight.shape[0], DELAY_SLOTS)
        dtype = torch.int32 if self.native else torch.int64
        self.buffer = torch.zeros(shape, dtype=dtype, device=self.weight.device)
        self.slot = 0
        if self.native:
            self.kernel = native.DelayDense(self.weight_t_i32, self.row_delay, self.weight_exp,
                                            self.buffer)  # fmt: skip

    def native_step(self, x: torch.Tensor, binary: bool) -> torch.Tensor:
        """:meth:`__call__` by the C kernel: ``x`` (B, in) int32 (``binary``: every nonzero
        is 1); returns (B, out) int32."""
        sent = self.kernel(x, binary, self.slot)
        self.slot = (self.slot + 1) % DELAY_SLOTS
        return sent

    def _shift(self, x: torch.Tensor) -> torch.Tensor:
        if self.weight_exp > 0:
            return x << self.weight_exp
        return x >> -self.weight_exp if self.weight_exp < 0 else x

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """Send this step's message and take ``x`` ((B, in) int64): returns (B, out) int64."""
        p = self.slot
        sent = self.buffer[..., p].clone()
        self.buffer[..., p] = 0
        p = self.slot = (p + 1) % DELAY_SLOTS
        x_max = float(x.abs().max()) if x.numel() else 0.0
        exact = self.w_max * x_max < 2**31 and self.row_sum * x_max < 2**53
        if self.row_delay is not None and exact:  # no product wraps; the sum is exact
            acc = torch.round(x.double() @ self.weight_t64).long()
            slots = ((self.row_delay + p) % DELAY_SLOTS).expand(x.shape[0], -1).unsqueeze(-1)
            held = self.buffer.gather(2, slots).squeeze(-1)
            self.buffer.scatter_(2, slots, cuba.wrap32(held + self._shift(acc)).unsqueeze(-1))
            return sent
        prod = cuba.wrap32(self.weight.unsqueeze(0) * x.unsqueeze(1))
        index = ((self.delay + p) % DELAY_SLOTS).unsqueeze(0).expand_as(prod)
        contrib = torch.zeros_like(self.buffer).scatter_add_(2, index, prod)
        self.buffer = cuba.wrap32(self.buffer + self._shift(contrib))
        return sent


def native_neurons(spec: NetxLayer) -> bool:
    """Whether the C kernel ``sdnn_run`` steps this layer's neurons (a sigma-delta layer whose
    shifts stay below 32 bits, where numpy's shift semantics need no special case)."""
    p = spec.sdnn
    return p is not None and 0 <= p.spike_exp + p.state_exp < 32 and 0 <= p.state_exp < 32


def _int32(x: torch.Tensor) -> torch.Tensor:
    """Messages and inputs (int32 values) as a contiguous int32 tensor."""
    return x if x.dtype == torch.int32 and x.is_contiguous() else x.to(torch.int32).contiguous()


class IntegerLayer:
    """A :class:`LayerProcess` of any synapse kind and neuron model, in Lava-order integers."""

    def __init__(self, process: LayerProcess, config: RunConfig):
        """With ``config.native`` the C kernels (CPU) step the sigma-delta neurons and, where
        the bounds prove them exact, the synapses in int32 (:meth:`ConvSynapse.message_i32`);
        else ``config.numpy_neurons`` steps sigma-delta neurons in numpy int32, or torch."""
        spec = self.spec = process.spec
        self.process, self.config = process, config
        device = self.device = config.device
        self.native = config.native and native_neurons(spec)
        self.numpy = config.numpy_neurons and spec.sdnn is not None and not self.native
        self.synapse = self.rec = self.delayed = None
        self.sent_max: float | None = None  # max |message| of the last step or chunk, if known
        self.buffer: torch.Tensor | None = None  # the synapse's message of the step before
        if spec.kind == "conv":
            self.synapse = ConvSynapse(spec, device)
        elif spec.kind == "dense" and spec.delay is not None:
            self.delayed = DelayDenseSynapse(spec, device, use_native=self.native)
        elif spec.kind == "dense" and spec.recurrent:
            forward, recurrent = netx_recurrent_weights(spec.weight, spec.weight_rec)
            self.synapse = DenseSynapse(spec, device, prepared=forward)
            rec_spec = dataclasses.replace(spec, weight=spec.weight_rec, flatten_input=False,
                                           input_shape=spec.shape)  # fmt: skip
            self.rec = DenseSynapse(rec_spec, device, prepared=recurrent)
        elif spec.kind == "dense":
            self.synapse = DenseSynapse(spec, device)
        self.variables = process.variables
        if spec.sdnn is not None:
            self.vth_eff = scaled(spec.sdnn.vth, spec.sdnn).to(device)
            self.set_bias(spec.sdnn.bias)
        else:
            p = spec.neuron
            self.du = torch.as_tensor(np.asarray(p.du, np.int64), device=device)
            self.dv = torch.as_tensor(np.asarray(p.dv, np.int64), device=device)
            self.set_bias(p.bias_mant)

    def set_bias(self, bias) -> None:
        """The bias in Lava order, (*shape) or (B, *shape): ``bias_mant`` (int16-wrapped) for
        CUBA, the int32 bias of a SigmaDelta (scaled by ``1 << 12`` as the process does)."""
        bias = torch.as_tensor(np.asarray(bias).astype(np.int64), device=self.device)
        if bias.shape[-len(self.spec.shape) :] != self.spec.shape:
            raise ValueError(f"bias of shape {tuple(bias.shape)} does not fit {self.spec.shape}")
        if self.spec.sdnn is not None:
            self.bias = scaled(cuba.wrap32(bias), self.spec.sdnn)
            self.bias_i32 = self.bias.cpu().to(torch.int32).contiguous()
            self.bias_np = self.bias.cpu().numpy().astype(np.int32)
            self.vth_np = self.vth_eff.cpu().numpy().astype(np.int32)
        else:
            self.bias = cuba.wrap_int(bias, 16)

    def reset(self, n: int) -> None:
        shape = (n, *self.spec.shape)
        self.buffer = torch.zeros(shape, dtype=torch.int64, device=self.device)
        self.rec_buffer = torch.zeros_like(self.buffer)
        if self.delayed is not None:
            self.delayed.reset(n)
        self.sent_max = None
        if self.native:
            self.buffer = self.buffer.to(torch.int32)
            self.rec_buffer = self.rec_buffer.to(torch.int32)
            z = torch.zeros(shape, dtype=torch.int32)
            self.state = SigmaDeltaState(z, z.clone(), z.clone())  # int32: the kernel's
            p = self.spec.sdnn
            self.kernel = native.SdnnNeurons(
                p.process, p.spike_exp + p.state_exp, p.state_exp,
                (self.state.sigma, self.state.act, self.state.residue), self.bias_i32,
                int(self.vth_eff),
            )  # fmt: skip
        elif self.numpy:
            self.state = SigmaDeltaStateNumpy.zeros(shape)
        elif self.spec.sdnn is not None:
            self.state = SigmaDeltaState.zeros(shape, self.device)
        else:
            self.u = torch.zeros(shape, dtype=torch.int64, device=self.device)
            self.v = torch.zeros_like(self.u)

    def _message(self, synapse, x: torch.Tensor, graded: bool, mode: str) -> torch.Tensor:
        """What ``synapse`` computes from ``x`` (Lava order, int64): Lava order, int64."""
        if graded:
            x_max = abs_max(x)  # int64: the synapses convert
        else:
            x, x_max = x != 0, 1.0
        out = synapse(internal_from_lava(x), x_max, mode, False, None).a_in().long()
        return lava_view(out) if out.dim() == 4 else out

    def _workspace(self, name: str, shape) -> torch.Tensor:
        """This layer's int32 scratch tensor ``name`` (the run's :class:`Workspaces`)."""
        return self.config.workspaces.get(f"{name}{self.spec.index}", shape, torch.int32)

    def _message_i32(self, synapse, x: torch.Tensor, x_max: float | None, graded: bool,
                     mode: str, out: torch.Tensor | None = None) -> torch.Tensor:  # fmt: skip
        """:meth:`_message` as contiguous int32, exact int32 arithmetic where the synapse's
        bounds allow (``x_max``: max |x| if known; ``out``: a buffer for it), else the exact
        general path."""
        x = _int32(x)
        if x_max is None and graded:
            x_max = abs_max(x)
        out = synapse.message_i32(x, x_max if graded else 1.0, graded, mode, out)
        if out is None:
            out = _int32(self._message(synapse, x.long(), graded, mode))
        return out

    def _native_step(self, x: torch.Tensor | None, mode: str, x_max: float | None):
        spec = self.spec
        graded = spec.input_message_bits > 0
        if spec.kind == "input":
            a_in = None if x is None else _int32(x)
        elif self.delayed is not None:
            x = _int32(x).reshape(x.shape[0], -1)
            if self.delayed.native:
                a_in = self.delayed.native_step(x, not graded)
            else:
                a_in = _int32(self.delayed(x.long() if graded else (x != 0).long()))
        else:
            a_in = self.buffer
            self.buffer = self._message_i32(self.synapse, x, x_max, graded, mode)
        if self.rec is not None:
            a_in = cuba.wrap32(a_in.long() + self.rec_buffer.long()).to(torch.int32)
        s = torch.empty((1, *self.buffer.shape), dtype=torch.int32)
        self.sent_max = self._neurons(a_in, None, s, (None, None, None))
        if self.rec is not None:
            self.rec_buffer = self._message_i32(self.rec, s[0], self.sent_max, graded, mode)
        return s[0]

    def _neurons(self, a0, a_rest, s_out: torch.Tensor, rec) -> float:
        """The C kernel over ``s_out.shape[0]`` steps (see :class:`native.SdnnNeurons`)."""
        return float(self.kernel(a0, a_rest, s_out, rec))

    def _step(self, x: torch.Tensor | None, t: int, mode: str,
              x_max: float | None = None) -> torch.Tensor:  # fmt: skip
        """Step ``t`` (1-based) from the previous layer's output ``x`` (Lava order, int64, or
        int32 from a native layer; ``x_max``: max |x| if known); returns this layer's output
        (int64, or int32 where the C kernel steps the neurons; see :attr:`sent_max`)."""
        if self.native:
            return self._native_step(x, mode, x_max)
        x = None if x is None else x.long()
        spec = self.spec
        graded = spec.input_message_bits > 0
        if spec.kind == "input":
            a_in = x if x is not None else torch.zeros_like(self.buffer)
        elif self.delayed is not None:
            flat = x.reshape(x.shape[0], -1) if graded else (x != 0).long().reshape(x.shape[0], -1)
            a_in = self.delayed(flat)
        else:
            a_in = self.buffer
            self.buffer = self._message(self.synapse, x, graded, mode)
        if self.rec is not None:
            a_in = cuba.wrap32(a_in + self.rec_buffer)
        if self.numpy:
            a = a_in.numpy()
            s = sigma_delta_step_numpy(self.state, a, spec.sdnn, self.vth_np, self.bias_np)
            s = torch.from_numpy(s).long()
        elif spec.sdnn is not None:
            s = sigma_delta_step(self.state, a_in, spec.sdnn, self.vth_eff, self.bias)
        else:
            p = spec.neuron
            reset = p.reset_interval is not None and t % p.reset_interval == p.reset_offset
            self.u, self.v, spikes = cuba.cuba_step(
                self.u, self.v, a_in, self.du, self.dv, self.bias, p.bias_exp, p.vth, reset
            )
            s = spikes.long()
        if self.rec is not None:
            self.rec_buffer = self._message(self.rec, s, graded, mode)
        return s

    def _native_chunk(self, x, length: int, mode: str, names, x_max) -> tuple:
        """:meth:`run_chunk` by the C kernels: int32 throughout, one synapse call and one
        neuron call per chunk."""
        spec = self.spec
        n = self.buffer.shape[0]
        if spec.kind == "input":
            x = None if x is None else _int32(x)
            a0, a_rest = (None, None) if x is None else (x[0], x[1:])
        else:
            graded = spec.input_message_bits > 0
            flat = _int32(x).reshape(length * n, *x.shape[2:])
            ws = self._workspace("message", (length * n, *spec.shape))
            m = self._message_i32(self.synapse, flat, x_max, graded, mode, ws)
            m = m.reshape(length, n, *m.shape[1:])
            a0, a_rest = self.buffer, m  # step t takes t - 1's
            self.buffer = m[-1].clone()  # the workspace is the next chunk's
        shape = (length, *self.buffer.shape)
        # the next layer reads these within the chunk, the trace copies them
        s_all = self._workspace("s", shape)
        values = {name: torch.empty(shape, dtype=torch.int32) for name in names}
        rec = tuple(values.get(name) for name in ("sigma", "act", "residue"))
        self.sent_max = self._neurons(a0, a_rest, s_all, rec)
        return s_all, values

    def run_chunk(self, x: torch.Tensor | None, length: int, mode: str, names,
                  x_max: float | None = None) -> tuple:  # fmt: skip
        """``length`` steps at once from the previous layer's outputs ``x`` (length, B, *shape)
        (None: no input): the synapse over the whole chunk in one call, then the neurons step
        by step. The same integers as ``length`` calls of :meth:`step`. Returns (outputs,
        {name: (length, B, *shape) int32} of the state variables in ``names``)."""
        if self.native:
            return self._native_chunk(x, length, mode, names, x_max)
        x = None if x is None else x.long()
        spec = self.spec
        n = self.buffer.shape[0]
        if spec.kind == "input":
            shape = (length, *self.buffer.shape)
            a_all = (
                x if x is not None else torch.zeros(shape, dtype=torch.int64, device=self.device)
            )
        else:
            graded = spec.input_message_bits > 0
            m = self._message(self.synapse, x.reshape(length * n, *x.shape[2:]), graded, mode)
            m = m.reshape(length, n, *m.shape[1:])
            a_all = torch.cat((self.buffer.unsqueeze(0), m[:-1]))  # step t takes t - 1's
            self.buffer = m[-1]
        values = {name: torch.empty(a_all.shape, dtype=torch.int32) for name in names}
        if self.numpy:
            a_np = a_all.cpu().numpy()
            s_np = np.empty(a_np.shape, np.int32)
            for k in range(length):
                s_np[k] = sigma_delta_step_numpy(self.state, a_np[k], spec.sdnn, self.vth_np,
                                                 self.bias_np)  # fmt: skip
                for name, arr in values.items():
                    arr[k] = torch.from_numpy(getattr(self.state, name))
            return torch.from_numpy(s_np).long(), values
        s_all = torch.empty_like(a_all)
        for k in range(length):
            s_all[k] = sigma_delta_step(self.state, a_all[k], spec.sdnn, self.vth_eff, self.bias)
            for name, arr in values.items():
                arr[k] = getattr(self.state, name).to(torch.int32).cpu()
        return s_all, values

    def value(self, name: str) -> torch.Tensor:
        """A state variable (B, *lava_shape), integer values."""
        if name in ("u", "v"):
            return getattr(self, name)
        value = getattr(self.state, name)
        return torch.from_numpy(value) if self.numpy else value

    @property
    def started(self) -> bool:
        return self.buffer is not None

    def step(self, msg: Message | None, t: int, mode: str) -> Message:
        """Step ``t`` (1-based) from the previous layer's message (None: no input)."""
        x = None if msg is None else msg.lava()
        s = self._step(x, t, mode, None if msg is None else msg.x_max)
        return Message(s, True, self.sent_max if self.process.graded else 1.0)

    def chunk(self, emu, seq: Sequence | None, t0: int, steps: int, rec: dict,
              last: bool) -> Sequence:  # fmt: skip
        """Steps t0 + 1 .. t0 + steps from the previous layer's chunk (see :meth:`run_chunk`),
        recorded into ``rec``."""
        x = None if seq is None else seq.time_major()
        x_max = None if seq is None else seq.x_max
        if not self.process.graded:  # CUBA: the neurons step by step (cuba_step)
            out = []
            for k in range(steps):
                out.append(self._step(None if x is None else x[k], t0 + k + 1, emu.mode, x_max))
                self.record(rec, t0 + k, out[-1])
            return Sequence.from_time_major(torch.stack(out), 1.0)
        names = [v for v in rec if v != "s"]
        s_all, values = self.run_chunk(x, steps, emu.mode, names, x_max)
        if "s" in rec:
            rec["s"][..., t0 : t0 + steps] = torch.movedim(s_all, 0, -1).to(rec["s"].dtype)
        for name, v in values.items():
            rec[name][..., t0 : t0 + steps] = torch.movedim(v, 0, -1)
        return Sequence.from_time_major(s_all, self.sent_max if self.process.graded else 1.0)

    def record(self, rec: dict, t: int, spikes: torch.Tensor) -> None:
        """The recorded variables after (0-based) step ``t``: its output ``spikes`` (Lava
        order) and the state the layer holds now."""
        for name, out in rec.items():
            value = spikes if name == "s" else self.value(name)
            out[..., t] = value.to(out.dtype)

    def state_bytes(self, batch: int) -> int:
        """The state a run allocates (an estimate from above): the synapse and recurrent
        buffers and three state variables, int64 each, and a delayed synapse's 63 steps."""
        n = self.spec.num_neurons
        delayed = 8 * DELAY_SLOTS * n if self.delayed is not None else 0
        return batch * (5 * 8 * n + delayed)

    def chunk_bytes(self, batch: int) -> int:
        """Bytes per step of a chunk of this layer's output and its synapse's messages (int32
        workspaces)."""
        return batch * 4 * 2 * self.spec.num_neurons
