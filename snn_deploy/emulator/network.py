"""The bit-exact emulator of a netx network on Lava's fixed-point CPU models.

Timing is Lava's: every synapse sends, at step t, what it computed from its input at step t - 1
(its buffer starts at 0), so layer i's spikes at step t depend on the input up to step t - 1 - i
(an input layer, driven by its bias, has no synapse and no delay)::

    for t = 1, 2, ...:                         (Lava's time_step)
        x = input[t]
        for layer i:
            a_in      = buffer_i               # sent at t, computed at t - 1
            buffer_i  = synapse_i(x)           # from this step's input spikes
            s_i[t]    = neurons_i.step(a_in)   # LIF(Reset): cuba.cuba_step
            x         = s_i[t]

``input[t]`` is column ``(t - 1) % T`` of ``input_spikes`` (T columns), as Lava's
``io.source.RingBuffer`` repeats its data. With ``input_message_bits == 0`` any nonzero input is a
binary spike, else the value is the graded payload.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from snn_deploy.emulator import graded, layer_major
from snn_deploy.emulator import native as native_kernels
from snn_deploy.emulator.layers import (
    MODES,
    ConvSynapse,
    DenseSynapse,
    Neurons,
    SynapseOutput,
    internal_from_lava,
    lava_view,
)
from snn_deploy.emulator.trace import RECORDABLE, LayerTrace, Trace
from snn_deploy.errors import UserError
from snn_deploy.machine import check_memory
from snn_deploy.netx import NetxLayer, NetxNetwork, read_netx

SCHEDULES = ("auto", "layer", "step")


class _Layer:
    def __init__(self, spec: NetxLayer, device: torch.device, native: bool):
        self.spec = spec
        self.neurons = Neurons(spec.neuron, spec.shape, device, native=native)
        try:
            if spec.kind == "conv":
                self.synapse = ConvSynapse(spec, device)
            elif spec.kind == "dense":
                self.synapse = DenseSynapse(spec, device)
            else:
                self.synapse = None
        except ValueError as exc:
            raise UserError(f"layer {spec.index} ({spec.kind}): {exc}") from exc
        self.buffer: SynapseOutput | None = None


class Emulator:
    """A netx network (Input, Conv, Dense blocks with CUBA neurons) in bit-exact torch.

    Build with :meth:`from_netx`; run a whole input with :meth:`run`, or stream with
    :meth:`reset_state` and :meth:`step`. ``mode``: "dense" (convolutions / matmuls) or "sparse"
    (scatter-add of the active inputs' weights); ``schedule`` (of :meth:`run`): "step", "layer"
    or "auto" (see :meth:`_layer_major`). Every choice gives the same integers.
    """

    def __init__(
        self,
        specs: list[NetxLayer],
        device: str | torch.device = "cpu",
        mode: str = "dense",
        native: bool | None = None,
        schedule: str = "auto",
    ):
        if not specs:
            raise UserError("an emulator needs at least one layer")
        self.device = torch.device(device)
        if native is None:
            native = self.device.type == "cpu" and native_kernels.available()
        elif native and self.device.type != "cpu":
            raise UserError("the native kernels run on the CPU; use native=False on CUDA")
        self.native = bool(native)
        self.specs = specs
        self.layers = [_Layer(spec, self.device, self.native) for spec in specs]
        self.mode = mode
        if schedule not in SCHEDULES:
            raise UserError(f"emulator schedule must be one of {SCHEDULES}, got {schedule!r}")
        self.schedule = schedule
        self.chunk_steps: int | None = None  # steps per layer-major chunk; None: by memory
        self.batch: int | None = None
        self.time_step = 0
        self.workspaces: dict[str, torch.Tensor] = {}  # layer_major's scratch tensors, by name

    @classmethod
    def from_netx(
        cls,
        path: str | Path,
        input_shape: tuple[int, ...] | None = None,
        reset_interval: int | None = None,
        reset_offset: int = 0,
        input_message_bits: int = 0,
        device: str | torch.device = "cpu",
        mode: str = "dense",
        native: bool | None = None,
        schedule: str = "auto",
    ) -> Emulator:
        """Read ``path`` as ``lava.lib.dl.netx.hdf5.Network`` would, with the same keywords and
        meanings (``input_shape`` in (x, y, f) order for a conv first layer; ``reset_interval``
        None = no reset; ``input_message_bits`` 0 = binary input spikes)."""
        network = read_netx(
            path,
            input_shape=input_shape,
            reset_interval=reset_interval,
            reset_offset=reset_offset,
            input_message_bits=input_message_bits,
            params=True,
        )
        return cls.from_network(network, device=device, mode=mode, native=native, schedule=schedule)

    @classmethod
    def from_network(
        cls,
        network: NetxNetwork,
        device: str | torch.device = "cpu",
        mode: str = "dense",
        native: bool | None = None,
        schedule: str = "auto",
    ) -> Emulator:
        """An emulator of a netx network read with ``params=True``: this class for CUBA layers
        without delays or recurrence (the fast path), else a
        :class:`snn_deploy.emulator.graded.GradedEmulator` (SDNN neurons, graded messages,
        delays, ``dense_rec``; same ``run``). What neither runs is a UserError naming it."""
        if not network.has_params:
            raise ValueError("Emulator.from_network needs read_netx(..., params=True)")
        for layer in network.layers:
            graded.supported(layer, f"{network.path}: {layer.name}")
        if any(layer.neuron is None or layer.recurrent or layer.has_delay
               for layer in network.layers):  # fmt: skip
            return graded.GradedEmulator(
                list(network.layers), device=device, mode=mode, native=native
            )
        return cls(list(network.layers), device=device, mode=mode, native=native, schedule=schedule)

    # ---- properties -------------------------------------------------------------------------
    @property
    def mode(self) -> str:
        return self._mode

    @mode.setter
    def mode(self, mode: str) -> None:
        if mode not in MODES:
            raise UserError(f"emulator mode must be one of {MODES}, got {mode!r}")
        self._mode = mode

    @property
    def input_shape(self) -> tuple[int, ...] | None:
        """Lava shape of the input spikes (None when the first layer is a bias-driven input)."""
        first = self.specs[0]
        return None if first.kind == "input" else first.input_shape

    @property
    def input_message_bits(self) -> int:
        return self.specs[0].input_message_bits

    def __len__(self) -> int:
        return len(self.layers)

    # ---- streaming --------------------------------------------------------------------------
    def reset_state(self, batch: int | None = None, input_bias=None) -> None:
        """Zero every layer's ``u``, ``v`` and synapse buffer and restart time at step 0.

        ``batch`` None streams one unbatched frame; an int B streams B frames at once (inputs and
        outputs then carry a leading batch axis). ``input_bias`` replaces the input layer's
        ``bias_mant`` (Lava order, optionally with a batch axis)."""
        if input_bias is not None:
            self.set_input_bias(input_bias)
        self.batch = batch
        n = 1 if batch is None else int(batch)
        if n < 1:
            raise UserError(f"batch must be >= 1, got {batch}")
        for layer in self.layers:
            layer.neurons.reset(n)
            layer.buffer = None
        self.time_step = 0

    def set_input_bias(self, input_bias) -> None:
        """Replace the input layer's ``bias_mant`` (how netx drives a network from an image)."""
        first = self.layers[0]
        if first.spec.kind != "input":
            raise UserError("input_bias needs a netx input layer (the first layer is a synapse)")
        try:
            first.neurons.set_bias(np.asarray(input_bias))
        except ValueError as exc:
            raise UserError(f"input_bias: {exc}") from exc

    def step(self, input_t=None) -> list[torch.Tensor]:
        """Advance one time step; returns every layer's spikes (bool, Lava order, on the device).

        ``input_t``: this step's input spikes in Lava order ((B,) + input_shape when batched), or
        None for no input spikes."""
        if self.layers[0].neurons.u is None:
            self.reset_state()
        n = 1 if self.batch is None else self.batch
        x, x_max = None, 0.0
        if self.specs[0].kind == "input":
            if input_t is not None:
                raise UserError(
                    "this netx network starts with an input layer, driven by its bias only "
                    "(Lava drops input spikes there): pass input_bias, not input spikes"
                )
        else:
            shape = tuple(self.specs[0].input_shape)
            if input_t is None:
                x = torch.zeros((n, *shape), dtype=torch.bool, device=self.device)
            else:
                x = torch.as_tensor(input_t, device=self.device)
                x = x.unsqueeze(0) if self.batch is None else x
                if tuple(x.shape) != (n, *shape):
                    want = shape if self.batch is None else (n, *shape)
                    raise UserError(
                        f"input spikes of shape {tuple(input_t.shape)}, expected {want}"
                    )
            x, x_max = self._validated(x)
            x = internal_from_lava(x)
        out = [lava_view(s) != 0 for s in self._advance(x, x_max)]
        return out if self.batch is not None else [s[0] for s in out]

    def _advance(self, x: torch.Tensor | None, x_max: float) -> list[torch.Tensor]:
        """One step from prepared input (internal layout); every layer's spikes in the internal
        layout (bool or float32 0/1)."""
        n = 1 if self.batch is None else self.batch
        self.time_step += 1
        spikes, masks = [], None
        sparse_native = self.native and self._mode == "sparse"
        for i, layer in enumerate(self.layers):
            syn_in = None
            if layer.synapse is not None:
                syn_in = layer.buffer if layer.buffer is not None else self.zero_buffer(layer, n)
                layer.buffer = layer.synapse(x, x_max, self._mode, self.native, masks)
            # the next conv reads this layer's spikes through bit masks the kernel can make
            want = sparse_native and i + 1 < len(self.layers) and self.specs[i + 1].kind == "conv"
            s = layer.neurons.step(syn_in, self.time_step, want_masks=want)
            spikes.append(s)
            x, x_max, masks = s, 1.0, layer.neurons.masks
        return spikes

    def _validated(self, x: torch.Tensor) -> tuple[torch.Tensor, float]:
        """Input spikes as the synapse takes them: bool when binary, else exact floats (float32
        below 2**24), with the largest |value|."""
        if self.specs[0].input_message_bits == 0:
            return (x if x.dtype == torch.bool else x != 0), 1.0
        if x.is_floating_point() and not torch.equal(x, x.round()):
            raise UserError("graded input spikes must be integers")
        lo, hi = (int(x.min()), int(x.max())) if x.numel() else (0, 0)
        if lo < -(2**31) or hi >= 2**31:
            raise UserError("graded input spikes must fit int32, as Lava's ports carry them")
        x_max = float(max(abs(lo), abs(hi)))
        return x.to(torch.float32 if x_max < 2**24 else torch.float64), x_max

    def state(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        """``(u, v)`` of layer ``index`` as int64 tensors in Lava order (batch axis if batched)."""
        neurons = self.layers[index].neurons
        u, v = lava_view(neurons.u).long(), lava_view(neurons.v).long()
        return (u, v) if self.batch is not None else (u[0], v[0])

    def zero_buffer(self, layer: _Layer, n: int) -> SynapseOutput:
        """A layer's synapse output of ``n`` frames, all zero (its first step, or no input)."""
        shape = (n, *layer.neurons.internal_shape)
        value = torch.zeros(shape, dtype=torch.float32, device=self.device)
        return SynapseOutput(value, "exact32" if self.native else "scaled", 0.0)

    # ---- whole runs -------------------------------------------------------------------------
    def run(
        self,
        num_steps: int,
        input_spikes=None,
        input_bias=None,
        record=RECORDABLE,
    ) -> Trace:
        """Run ``num_steps`` steps from a zero state; returns the recorded :class:`Trace`.

        ``input_spikes``: Lava input shape plus a trailing time axis, optionally with a leading
        batch axis (batched frames); columns are reused cyclically like Lava's RingBuffer.
        ``input_bias``: replaces the input layer's ``bias_mant`` (Lava order, optionally batched).
        ``record``: any of "u", "v", "s"."""
        unknown = set(record) - set(RECORDABLE)
        if unknown:
            raise UserError(f"record: unknown variables {sorted(unknown)}; use {RECORDABLE}")
        if num_steps < 0:
            raise UserError(f"num_steps must be >= 0, got {num_steps}")
        batch = None
        spikes = None
        if input_spikes is not None:
            spikes = torch.as_tensor(
                np.asarray(input_spikes) if not torch.is_tensor(input_spikes) else input_spikes
            )
            shape = self.input_shape
            if shape is None:
                raise UserError(
                    "this netx network starts with an input layer driven by its bias: pass "
                    "input_bias, not input_spikes"
                )
            if spikes.dim() == len(shape) + 2:
                batch = spikes.shape[0]
            elif spikes.dim() != len(shape) + 1:
                raise UserError(
                    f"input_spikes must be {shape} + (T,) or (B,) + {shape} + (T,), got "
                    f"{tuple(spikes.shape)}"
                )
            if spikes.shape[-1] < 1:
                raise UserError("input_spikes has no time steps")
            spikes = spikes.to(self.device)
        if input_bias is not None:
            bias = np.asarray(input_bias)
            if batch is None and bias.ndim == len(self.specs[0].shape) + 1:
                batch = bias.shape[0]
        self.reset_state(batch=batch, input_bias=input_bias)
        records = self._allocate(record, num_steps)
        x_max = 0.0
        if spikes is not None:
            spikes, x_max = self._validated(spikes if batch is not None else spikes.unsqueeze(0))
        if self._layer_major():
            self._run_layer_major(num_steps, spikes, x_max, records)
        else:
            self._run_step_by_step(num_steps, spikes, x_max, records)
        trace = Trace(num_steps=num_steps)
        for rec in records:
            trace.layers.append(LayerTrace(**{k: val.cpu().numpy() for k, val in rec.items()}))
        return trace

    def _layer_major(self) -> bool:
        """The schedule of :meth:`run`: "layer" takes every layer over a chunk of steps before
        the next (:mod:`snn_deploy.emulator.layer_major`), "step" every step through all
        layers; "auto" is "layer" where it pays: a conv layer for the fused C kernel (CPU,
        sparse mode), or CUDA (one batched synapse call per layer and chunk). Same integers."""
        if self.schedule != "auto":
            return self.schedule == "layer"
        fused = self.native and self._mode == "sparse"
        return self.device.type == "cuda" or (fused and any(s.kind == "conv" for s in self.specs))

    def _run_layer_major(self, num_steps, spikes, x_max, records) -> None:
        n = self.batch or 1
        chunk = layer_major.input_sequences(self, spikes, x_max, n)
        steps = self.chunk_steps or layer_major.chunk_steps(self, num_steps, n)
        for t0 in range(0, num_steps, steps):
            k = min(steps, num_steps - t0)
            layer_major.run_chunk(self, chunk(t0, k), t0, k, records)

    def _run_step_by_step(self, num_steps, spikes, x_max, records) -> None:
        if spikes is not None:
            # time first, once: every step's (B, *shape) slice is then contiguous, which is the
            # internal channels-last layout without a copy
            spikes = torch.movedim(spikes, -1, 0).contiguous()
        elif self.specs[0].kind != "input":
            zeros = torch.zeros((self.batch or 1, *self.input_shape), dtype=torch.bool)
            zeros = internal_from_lava(zeros.to(self.device))
        for t in range(num_steps):
            if spikes is not None:
                x_t = internal_from_lava(spikes[t % spikes.shape[0]])
            else:
                x_t = None if self.specs[0].kind == "input" else zeros
            out = self._advance(x_t, x_max)
            for i in range(len(self.layers)):
                self.record_step(records[i], i, t, out[i])

    def record_step(self, rec: dict, i: int, t: int, spikes: torch.Tensor) -> None:
        """Layer ``i``'s recorded variables after (0-based) step ``t``: its ``spikes``
        (internal layout) and the state it holds now."""
        if "s" in rec:
            s = lava_view(spikes)
            rec["s"][..., t] = s if self.batch is not None else s[0]
        if "u" in rec or "v" in rec:
            u, v = self.state(i)
            if "u" in rec:
                rec["u"][..., t] = u
            if "v" in rec:
                rec["v"][..., t] = v

    def _allocate(self, record, num_steps: int) -> list[dict[str, torch.Tensor]]:
        dtypes = {"u": torch.int32, "v": torch.int32, "s": torch.int8}
        lead = () if self.batch is None else (self.batch,)
        neurons = (self.batch or 1) * sum(int(np.prod(spec.shape)) for spec in self.specs)
        need = num_steps * neurons * sum(dtypes[name].itemsize for name in record)
        check_memory(
            need,
            f"recording {num_steps} steps of {neurons:,} neurons ({', '.join(record)})",
            "use fewer steps or frames",
        )
        return [
            {
                name: torch.zeros(
                    (*lead, *spec.shape, num_steps), dtype=dtypes[name], device=self.device
                )
                for name in record
            }
            for spec in self.specs
        ]
