"""The emulator: one engine for every netx network Lava's CPU backend runs.

Timing is Lava's: every synapse sends, at step t, what it computed from its input at step t - 1
(its buffer starts at 0), so layer i's spikes at step t depend on the input up to step t - 1 - i
(an input layer has no synapse and no delay)::

    for t = 1, 2, ...:                         (Lava's time_step)
        x = input[t]
        for layer i:
            a_in      = buffer_i               # sent at t, computed at t - 1
            buffer_i  = synapse_i(x)           # from this step's input messages
            s_i[t]    = neurons_i.step(a_in)   # CUBA-LIF or sigma-delta
            x         = s_i[t]

``input[t]`` is column ``(t - 1) % T`` of ``input_spikes`` (T columns), as Lava's
``io.source.RingBuffer`` repeats its data. With ``input_message_bits == 0`` any nonzero input is a
binary spike, else the value is the graded payload.

Each layer is a :class:`~snn_deploy.emulator.process.LayerProcess` (what it computes: a synapse
kind and a neuron model) run by a process model that :func:`select_model` picks by the run's
configuration (how it runs): :class:`~snn_deploy.emulator.lif.LifLayer` for CUBA-LIF behind a
plain synapse, :class:`~snn_deploy.emulator.integer.IntegerLayer` for the rest. The engine owns
what they share: the input, the schedule (step by step, or layer-major over chunks of steps),
the scratch buffers (:class:`~snn_deploy.emulator.messages.Workspaces`), the memory check and
the :class:`~snn_deploy.emulator.trace.Trace`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from snn_deploy.emulator import layer_major
from snn_deploy.emulator import native as native_kernels
from snn_deploy.emulator.integer import IntegerLayer
from snn_deploy.emulator.layers import MODES
from snn_deploy.emulator.lif import LifLayer
from snn_deploy.emulator.messages import Message, RunConfig, Sequence
from snn_deploy.emulator.process import LayerProcess
from snn_deploy.emulator.trace import RECORDABLE, LayerTrace, Trace
from snn_deploy.errors import UserError
from snn_deploy.machine import check_memory
from snn_deploy.netx import NetxLayer, NetxNetwork, read_netx

SCHEDULES = ("auto", "layer", "step")


MODELS = ("auto", "integer")


def select_model(process: LayerProcess, config: RunConfig) -> LifLayer | IntegerLayer:
    """The process model of a layer: the LIF model for CUBA-LIF behind a plain synapse (float
    and C kernels chosen by bounds), the integer model for sigma-delta neurons, delays and
    ``dense_rec``, and for every layer where ``config.model`` is "integer" (Lava's arithmetic
    in Lava's layout, the reference the LIF model is held to). Both give Lava's integers."""
    if config.model == "auto" and process.neuron == "cuba_lif" and process.plain:
        return LifLayer(process, config)
    return IntegerLayer(process, config)


class Emulator:
    """A netx network (Input, Conv, Dense blocks; CUBA or sigma-delta neurons; dense delays and
    ``dense_rec``) in bit-exact integers.

    Build with :meth:`from_netx`; run a whole input with :meth:`run`, or stream with
    :meth:`reset_state` and :meth:`step`. ``mode``: "dense" (convolutions / matmuls) or "sparse"
    (scatter-add of the active inputs' weights); ``schedule`` (of :meth:`run`): "step", "layer"
    or "auto" (see :meth:`_layer_major`). ``native``: the C kernels (default: on the CPU where
    they are built, :mod:`snn_deploy.emulator.native`); without them ``numpy_neurons`` steps
    sigma-delta neurons in numpy int32 (default on the CPU) or torch (any device).
    ``chunk_steps``: steps per layer-major chunk (None: by memory). ``model``: "auto" (the
    process model :func:`select_model` picks per layer) or "integer" (every layer in the
    integer model). Every choice gives the same integers.
    """

    def __init__(
        self,
        specs: list[NetxLayer],
        device: str | torch.device = "cpu",
        mode: str = "dense",
        native: bool | None = None,
        schedule: str = "auto",
        numpy_neurons: bool | None = None,
        chunk_steps: int | None = None,
        model: str = "auto",
    ):
        if not specs:
            raise UserError("an emulator needs at least one layer")
        device = torch.device(device)
        if native is None:
            native = device.type == "cpu" and native_kernels.available()
        elif native and (device.type != "cpu" or not native_kernels.available()):
            raise UserError("the native kernels run on the CPU, where they are built; use "
                            "native=False")  # fmt: skip
        if numpy_neurons is None:
            numpy_neurons = device.type == "cpu"
        elif numpy_neurons and device.type != "cpu":
            raise UserError("numpy_neurons runs on the CPU")
        if schedule not in SCHEDULES:
            raise UserError(f"emulator schedule must be one of {SCHEDULES}, got {schedule!r}")
        if chunk_steps is not None and chunk_steps < 1:
            raise UserError(f"chunk_steps must be >= 1, got {chunk_steps}")
        if model not in MODELS:
            raise UserError(f"emulator model must be one of {MODELS}, got {model!r}")
        self.config = RunConfig(device, bool(native), bool(numpy_neurons), model)
        self.specs = specs
        self.processes = [LayerProcess.of(spec) for spec in specs]
        self.layers = [select_model(p, self.config) for p in self.processes]
        for layer, after in zip(self.layers[:-1], self.layers[1:], strict=True):
            if isinstance(layer, LifLayer):
                layer.feeds_conv = isinstance(after, LifLayer) and after.spec.kind == "conv"
        self.mode = mode
        self.schedule = schedule
        self.chunk_steps = chunk_steps
        # layer-major LIF convs step only the neurons input events reached (same integers)
        self.track_touched = True
        self.batch: int | None = None
        self.time_step = 0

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
    def from_network(cls, network: NetxNetwork, **options) -> Emulator:
        """The emulator of a netx network read with ``params=True`` (``options``: the
        constructor's). What it cannot run is a UserError naming the file and layer."""
        if not network.has_params:
            raise ValueError("Emulator.from_network needs read_netx(..., params=True)")
        for layer in network.layers:
            LayerProcess.of(layer, f"{network.path}: {layer.name}")
        return cls(list(network.layers), **options)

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
    def device(self) -> torch.device:
        return self.config.device

    @property
    def native(self) -> bool:
        return self.config.native

    @property
    def workspaces(self):
        return self.config.workspaces

    @property
    def input_shape(self) -> tuple[int, ...] | None:
        """Lava shape of the input spikes (None: a CUBA input layer, driven by its bias; an
        SDNN input layer takes the input as its own a_in)."""
        first = self.specs[0]
        if first.kind == "input":
            return first.shape if first.sdnn is not None else None
        return first.input_shape

    @property
    def input_message_bits(self) -> int:
        first = self.specs[0]
        return first.message_bits if first.kind == "input" else first.input_message_bits

    def __len__(self) -> int:
        return len(self.layers)

    # ---- streaming --------------------------------------------------------------------------
    def reset_state(self, batch: int | None = None, input_bias=None) -> None:
        """Zero every layer's state and synapse buffers and restart time at step 0.

        ``batch`` None streams one unbatched frame; an int B streams B frames at once (inputs and
        outputs then carry a leading batch axis). ``input_bias`` replaces the input layer's
        ``bias_mant`` (Lava order, optionally with a batch axis)."""
        if input_bias is not None:
            self.set_input_bias(input_bias)
        n = 1 if batch is None else int(batch)
        if n < 1:
            raise UserError(f"batch must be >= 1, got {batch}")
        self.batch = batch
        for layer in self.layers:
            layer.reset(n)
        self.time_step = 0

    def set_input_bias(self, input_bias) -> None:
        """Replace the input layer's ``bias_mant`` (how netx drives a network from an image)."""
        first = self.processes[0]
        if first.synapse != "input" or first.neuron != "cuba_lif":
            raise UserError("input_bias needs a CUBA input layer, which netx drives by its bias "
                            f"(layer0: {first.neuron} behind {first.synapse})")  # fmt: skip
        try:
            self.layers[0].set_bias(np.asarray(input_bias))
        except ValueError as exc:
            raise UserError(f"input_bias: {exc}") from exc

    def step(self, input_t=None) -> list[torch.Tensor]:
        """Advance one time step; returns every layer's output in Lava order on the device:
        spikes (bool) of a CUBA layer, the messages (int32) of a sigma-delta one.

        ``input_t``: this step's input in Lava order ((B,) + input_shape when batched), or
        None for no input spikes."""
        if not self.layers[0].started:
            self.reset_state()
        n = 1 if self.batch is None else self.batch
        msg = None
        shape = self.input_shape
        if shape is None:
            if input_t is not None:
                raise UserError(
                    "this netx network starts with an input layer, driven by its bias only "
                    "(Lava drops input spikes there): pass input_bias, not input spikes"
                )
        else:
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
            msg = Message(x, True, x_max)
        out = []
        for process, m in zip(self.processes, self._advance(msg), strict=True):
            value = m.lava()
            out.append(value.to(torch.int32) if process.graded else value != 0)
        return out if self.batch is not None else [s[0] for s in out]

    def _advance(self, msg: Message | None) -> list[Message]:
        """One step from the prepared input; every layer's output message."""
        self.time_step += 1
        out = []
        for layer in self.layers:
            msg = layer.step(msg, self.time_step, self._mode)
            out.append(msg)
        return out

    def _validated(self, x: torch.Tensor) -> tuple[torch.Tensor, float]:
        """Input as the first layer takes it, with its largest |value|: bool spikes into a
        binary synapse (any nonzero is a spike, as Lava's ``astype(bool)``), else int32
        integers (graded payloads, an SDNN input layer's a_in)."""
        first = self.specs[0]
        if first.kind != "input" and first.input_message_bits == 0:
            return (x if x.dtype == torch.bool else x != 0), 1.0
        if x.is_floating_point() and not torch.equal(x, x.round()):
            raise UserError("graded input values must be integers")
        lo, hi = (int(x.min()), int(x.max())) if x.numel() else (0, 0)
        if lo < -(2**31) or hi >= 2**31:
            raise UserError("graded input values must fit int32, as Lava's ports carry them")
        return x.to(torch.int32), float(max(abs(lo), abs(hi)))

    def state(self, index: int) -> tuple[torch.Tensor, ...]:
        """The state variables of layer ``index`` (``u``, ``v`` of a CUBA layer; see
        :attr:`LayerProcess.variables`) as int64 tensors in Lava order (batch axis if
        batched)."""
        layer = self.layers[index]
        values = tuple(layer.value(name).long() for name in self.processes[index].variables)
        return values if self.batch is not None else tuple(v[0] for v in values)

    # ---- whole runs -------------------------------------------------------------------------
    def run(
        self,
        num_steps: int,
        input_spikes=None,
        input_bias=None,
        record=None,
        layers=None,
    ) -> Trace:
        """Run ``num_steps`` steps from a zero state; returns the recorded :class:`Trace`.

        ``input_spikes``: Lava input shape plus a trailing time axis, optionally with a leading
        batch axis (batched frames); columns are reused cyclically like Lava's RingBuffer.
        ``input_bias``: replaces the input layer's ``bias_mant`` (Lava order, optionally batched).
        ``record``: any of :data:`RECORDABLE` (None: all); each layer records those its neuron
        has (``s``: every layer's output). ``layers``: the indices of the layers that record
        (None: every layer; the others' trace entries hold None)."""
        record = RECORDABLE if record is None else tuple(record)
        layers = self._recording_layers(layers)
        unknown = set(record) - set(RECORDABLE)
        if unknown:
            raise UserError(f"record: unknown variables {sorted(unknown)}; use {RECORDABLE}")
        if num_steps < 0:
            raise UserError(f"num_steps must be >= 0, got {num_steps}")
        spikes, batch = self._input(input_spikes)
        if input_bias is not None:
            bias = np.asarray(input_bias)
            if batch is None and bias.ndim == len(self.specs[0].shape) + 1:
                batch = bias.shape[0]
        n = batch or 1
        neurons = n * sum(spec.num_neurons for spec in self.specs)
        check_memory(  # before anything of the run is allocated
            self.run_bytes(num_steps, n, record, layers),
            f"a run of {num_steps} steps of {neurons:,} neurons"
            + (f", recording {', '.join(record)}" if record else ""),
            "use fewer steps or frames" + (", or record less" if record else ""),
        )
        self.reset_state(batch=batch, input_bias=input_bias)
        x_max = 0.0
        if spikes is None and self.input_shape is not None:  # no input: no spikes
            zeros = torch.zeros((n, *self.input_shape, 1), dtype=torch.int32, device=self.device)
            spikes, x_max = self._validated(zeros)
        elif spikes is not None:
            spikes, x_max = self._validated(spikes if batch is not None else spikes.unsqueeze(0))
        records = self._allocate(record, num_steps, n, layers)
        if self._layer_major():
            self._run_layer_major(num_steps, spikes, x_max, records)
        else:
            self._run_step_by_step(num_steps, spikes, x_max, records)
        trace = Trace(num_steps=num_steps)
        for rec in records:
            arrays = {k: (v if batch is not None else v[0]).cpu().numpy() for k, v in rec.items()}
            trace.layers.append(LayerTrace(**arrays))
        return trace

    def _input(self, input_spikes) -> tuple[torch.Tensor | None, int | None]:
        """``input_spikes`` as a tensor on the device, (B?, *input_shape, S), and the batch (None:
        unbatched), its shape checked."""
        if input_spikes is None:
            return None, None
        shape = self.input_shape
        if shape is None:
            raise UserError(
                "this netx network starts with an input layer driven by its bias: pass "
                "input_bias, not input_spikes"
            )
        x = input_spikes if torch.is_tensor(input_spikes) else np.asarray(input_spikes)
        x = torch.as_tensor(x)
        batch = None
        if x.dim() == len(shape) + 2 and tuple(x.shape[1:-1]) == shape:
            batch = x.shape[0]
        elif x.dim() != len(shape) + 1 or tuple(x.shape[:-1]) != shape:
            raise UserError(f"input_spikes of shape {tuple(x.shape)}, expected {shape} + (T,) or "
                            f"(B,) + {shape} + (T,)")  # fmt: skip
        if x.shape[-1] < 1:
            raise UserError("input_spikes has no time steps")
        if batch == 0:
            raise UserError(f"input_spikes of shape {tuple(x.shape)}: a batch of no frames")
        return x.to(self.device), batch

    def _layer_major(self) -> bool:
        """The schedule of :meth:`run`: "layer" takes every layer over a chunk of steps before
        the next (:mod:`snn_deploy.emulator.layer_major`), "step" every step through all
        layers; both need a network of plain synapses (no delays, no recurrence), else every
        step goes through all layers. "auto" is "layer" where it pays: a sigma-delta layer (one
        synapse call and one neuron call per chunk), a LIF conv for the fused C kernel (CPU,
        sparse mode), or CUDA (one batched synapse call per layer and chunk). Same integers."""
        if not all(p.plain for p in self.processes):
            return False
        if self.schedule != "auto":
            return self.schedule == "layer"
        if self.device.type == "cuda" or any(p.graded for p in self.processes):
            return True
        fused = self.native and self._mode == "sparse"
        return fused and any(s.kind == "conv" for s in self.specs)

    def _run_layer_major(self, num_steps, spikes, x_max, records) -> None:
        n = self.batch or 1
        if isinstance(self.layers[0], LifLayer):
            chunk = layer_major.input_sequences(self, spikes, x_max, n)
        else:
            time_first = torch.movedim(spikes, -1, 0).contiguous()  # once: (S, B, *shape)
            columns = time_first.shape[0]

            def chunk(t0: int, steps: int) -> Sequence:
                if t0 == 0 and steps == columns:
                    return Sequence.from_time_major(time_first, x_max)
                index = torch.remainder(torch.arange(t0, t0 + steps, device=self.device), columns)
                return Sequence.from_time_major(time_first.index_select(0, index), x_max)

        steps = self.chunk_steps or layer_major.chunk_steps(self, num_steps, n)
        for t0 in range(0, num_steps, steps):
            k = min(steps, num_steps - t0)
            layer_major.run_chunk(self, chunk(t0, k), t0, k, records)

    def _run_step_by_step(self, num_steps, spikes, x_max, records) -> None:
        if spikes is not None:
            # time first, once: every step's (B, *shape) slice is then contiguous, which is the
            # internal channels-last layout without a copy
            spikes = torch.movedim(spikes, -1, 0).contiguous()
        for t in range(num_steps):
            msg = None
            if spikes is not None:
                msg = Message(spikes[t % spikes.shape[0]], True, x_max)
            out = self._advance(msg)
            for layer, rec, m in zip(self.layers, records, out, strict=True):
                layer.record(rec, t, m.value)

    def _recording_layers(self, layers) -> frozenset[int]:
        if layers is None:
            return frozenset(range(len(self.layers)))
        layers = frozenset(int(i) for i in layers)
        wrong = sorted(i for i in layers if not 0 <= i < len(self.layers))
        if wrong:
            raise UserError(f"layers: no layer {wrong[0]} in a network of {len(self.layers)}")
        return layers

    def recorded(self, record, layers=None) -> list[tuple[str, ...]]:
        """The variables each layer records of ``record``: ``s`` and those its neuron has, in
        the ``layers`` that record (None: all)."""
        layers = self._recording_layers(layers)
        return [
            tuple(v for v in record if v == "s" or v in p.variables) if i in layers else ()
            for i, p in enumerate(self.processes)
        ]

    def run_bytes(self, num_steps: int, batch: int = 1, record=(), layers=None) -> int:
        """The memory a :meth:`run` of ``num_steps`` steps of ``batch`` frames needs (bytes, an
        estimate from above of what it allocates): every layer's state and synapse buffers,
        the layer-major schedule's chunk outputs (two layers'), the first layer's input as
        int32 values and masks, one int32 sum per neuron of the largest layer
        (``conv_lif_tracked``), and the records (``s`` one byte of a CUBA layer, else int32)."""
        state = sum(layer.state_bytes(1) for layer in self.layers)
        chunk = min(num_steps, layer_major.chunk_steps(self, num_steps, batch))
        chunks = 2 * chunk * max(layer.chunk_bytes(1) for layer in self.layers)
        inputs = 0
        if self.input_shape is not None:
            shape = self.input_shape
            n_in = int(np.prod(shape, dtype=np.int64))
            inputs = num_steps * (2 * 4 * n_in + 8 * n_in // shape[-1])
        largest = 4 * max(spec.num_neurons for spec in self.specs)
        records = 0
        for process, names in zip(self.processes, self.recorded(record, layers), strict=True):
            size = sum(1 if v == "s" and not process.graded else 4 for v in names)
            records += num_steps * process.spec.num_neurons * size
        return batch * (state + chunks + inputs + largest + records)

    def _allocate(self, record, num_steps: int, n: int, layers) -> list[dict[str, torch.Tensor]]:
        """The records of a run, (n, *lava_shape, T) per variable: int8 spikes of a CUBA
        layer, int32 otherwise."""
        out = []
        for process, names in zip(self.processes, self.recorded(record, layers), strict=True):
            shape = (n, *process.spec.shape, num_steps)
            out.append({
                v: torch.zeros(shape, device=self.device, dtype=torch.int8
                               if v == "s" and not process.graded else torch.int32)
                for v in names
            })  # fmt: skip
        return out
