"""The fast process model of a CUBA-LIF layer behind an input, conv or dense synapse.

Its state lives in the internal layout of :mod:`.layers` (float64 on torch, int32 where the C
kernels step it), its synapse output is a :class:`.layers.SynapseOutput` in whichever exact form
the interval bounds allow, and over a chunk of steps a conv layer runs in the C kernel
``conv_lif_run`` / ``conv_lif_tracked`` (:mod:`.layer_major`). The integers are Lava's, as those
of :class:`snn_deploy.emulator.integer.IntegerLayer`, which the tests hold it to.
"""

from __future__ import annotations

import numpy as np
import torch

from snn_deploy.emulator import layer_major
from snn_deploy.emulator.layers import ConvSynapse, DenseSynapse, Neurons, SynapseOutput
from snn_deploy.emulator.messages import (
    Message,
    RunConfig,
    Sequence,
    exact_float,
    lava_view,
)
from snn_deploy.emulator.process import LayerProcess
from snn_deploy.errors import UserError


class LifLayer:
    """A :class:`LayerProcess` with CUBA-LIF neurons and a plain synapse, in the LIF kernels."""

    def __init__(self, process: LayerProcess, config: RunConfig):
        spec = self.spec = process.spec
        self.process, self.config = process, config
        self.native = config.native
        self.neurons = Neurons(spec.neuron, spec.shape, config.device, native=config.native)
        try:
            if spec.kind == "conv":
                self.synapse = ConvSynapse(spec, config.device)
            elif spec.kind == "dense":
                self.synapse = DenseSynapse(spec, config.device)
            else:
                self.synapse = None
        except ValueError as exc:
            raise UserError(f"{spec.name} ({spec.kind}): {exc}") from exc
        self.buffer: SynapseOutput | None = None  # a_in of the next step; None: zero
        self.feeds_conv = False  # the next layer is a LIF conv (set by the engine)

    def reset(self, n: int) -> None:
        self.neurons.reset(n)
        self.buffer = None

    def set_bias(self, bias: np.ndarray) -> None:
        self.neurons.set_bias(bias)

    @property
    def started(self) -> bool:
        return self.neurons.u is not None

    def value(self, name: str) -> torch.Tensor:
        """``u`` or ``v`` (B, *lava_shape) int64."""
        return lava_view(getattr(self.neurons, name)).long()

    def zero_buffer(self, n: int) -> SynapseOutput:
        """The synapse output of ``n`` frames, all zero (its first step, or no input)."""
        shape = (n, *self.neurons.internal_shape)
        value = torch.zeros(shape, dtype=torch.float32, device=self.config.device)
        return SynapseOutput(value, "exact32" if self.native else "scaled", 0.0)

    def synapse_input(self, msg: Message) -> tuple[torch.Tensor, float]:
        """The previous layer's message as this synapse takes it: internal layout, bool or
        float 0/1 spikes for a binary input, exact floats for a graded one; and max |x|."""
        x = msg.internal()
        if self.spec.input_message_bits == 0:
            if x.dtype != torch.bool and not (msg.x_max == 1.0 and x.is_floating_point()):
                x = x != 0
            return x, 1.0
        x_max = msg.bound()
        return (x if x.is_floating_point() else exact_float(x, x_max)), x_max

    def step(self, msg: Message | None, t: int, mode: str) -> Message:
        """Step ``t`` (1-based) from the previous layer's message (None: an input layer)."""
        syn_in = None
        if self.synapse is not None:
            n = msg.value.shape[0]
            syn_in = self.buffer if self.buffer is not None else self.zero_buffer(n)
            x, x_max = self.synapse_input(msg)
            self.buffer = self.synapse(x, x_max, mode, self.native, msg.masks)
        # the next conv reads these spikes through bit masks the kernel can make
        want = self.native and mode == "sparse" and self.feeds_conv
        s = self.neurons.step(syn_in, t, want_masks=want)
        return Message(s, False, 1.0, self.neurons.masks)

    def chunk(self, emu, seq: Sequence | None, t0: int, steps: int, rec: dict,
              last: bool) -> Sequence:  # fmt: skip
        """Steps t0 + 1 .. t0 + steps from the previous layer's chunk (None: an input layer):
        the fused C kernel for a conv on the CPU in sparse mode, else the step code with the
        synapse batched over the chunk (:mod:`.layer_major`)."""
        if seq is not None and self.spec.input_message_bits == 0:
            seq = seq.binary()
        if layer_major.fused(emu, self, seq):
            return layer_major.conv_lif_chunk(emu, self, seq, t0, rec, want_masks=not last)
        return layer_major.step_chunk(emu, self, seq, t0, steps, rec)

    def record(self, rec: dict, t: int, spikes: torch.Tensor) -> None:
        """The recorded variables after (0-based) step ``t``: its ``spikes`` (internal layout)
        and the state the layer holds now."""
        if "s" in rec:
            rec["s"][..., t] = lava_view(spikes)
        for name in ("u", "v"):
            if name in rec:
                rec[name][..., t] = self.value(name)

    def state_bytes(self, batch: int) -> int:
        """The state a run allocates (an estimate from above): ``u``, ``v`` and the synapse
        buffer, int32 each (float64 on torch: 8 bytes each, counted as such)."""
        per = 12 if self.native else 24
        return batch * per * self.spec.num_neurons

    def chunk_bytes(self, batch: int) -> int:
        """Bytes per step of a chunk of this layer's output (the spike masks)."""
        pixels = int(np.prod(self.spec.shape[:-1], dtype=np.int64))
        return batch * pixels * ((self.spec.shape[-1] + 63) // 64) * 8
