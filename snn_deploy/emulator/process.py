"""What a layer of an emulated netx network computes, apart from how it runs.

As Lava separates a ``Process`` from the ``ProcessModel`` that runs it, a
:class:`LayerProcess` says what one block of ``netx.hdf5.Network.layers`` computes: a synapse
kind and a neuron model. The engine (:class:`snn_deploy.emulator.network.Emulator`) picks a
process model for it by the run's configuration (:func:`snn_deploy.emulator.network.
select_model`): :class:`snn_deploy.emulator.lif.LifLayer` or
:class:`snn_deploy.emulator.integer.IntegerLayer`, which give the same integers.

Every synapse sends at step t what it computed from its input at step t - 1 (Lava's one-step
delay; its buffer starts at 0). Synapse kinds (``x``: the input messages of the step)::

    input        none: a CUBA input layer is driven by its bias alone; an SDNN one (Delta) takes
                 the input as its a_in, with no delay
    conv         Lava's Conv:   a_in = wrap24(int32(correlate(W, x)))
    dense        Lava's Dense after netx's weight shift:   a_in = (W x) >> -weight_exp (int32)
    delay_dense  Lava's DelayDense: synapse (i, j)'s product arrives delay[i, j] steps later
    dense_rec    dense, plus W_rec of the layer's own messages of the step before (int32 sum)

Neuron models (Lava's ``fixed_pt`` models; equations in :mod:`.cuba` and :mod:`.sigma_delta`)::

    cuba_lif     u = wrap24_once(trunc(u * (4096 - (du + 1)) / 4096) + (a_in << 6))
                 v = clip(trunc(v * (4096 - dv) / 4096) + u + bias, +-(2**23 - 1))
                 s = v > vth << 6;  v = 0 where s
    delta        a = a_in << e, then the delta encoding of a (an SDNN input layer)
    sigma        sigma = sigma + a_in;  s = sigma                         (sigma_output)
    sigma_delta  sigma = sigma + a_in;  a = relu(sigma + bias), then the delta encoding
"""

from __future__ import annotations

from dataclasses import dataclass

from snn_deploy.emulator.sigma_delta import STATE
from snn_deploy.errors import UserError
from snn_deploy.netx import NetxLayer

SYNAPSES = ("input", "conv", "dense", "delay_dense", "dense_rec")
NEURONS = ("cuba_lif", "delta", "sigma", "sigma_delta")
PLAIN_SYNAPSES = ("input", "conv", "dense")  # no state beyond the one-step buffer


@dataclass(frozen=True)
class LayerProcess:
    """One layer: ``synapse`` (one of :data:`SYNAPSES`) into ``neuron`` (one of
    :data:`NEURONS`), with the netx reader's record ``spec`` (read with ``params=True``)."""

    spec: NetxLayer
    synapse: str
    neuron: str

    def __post_init__(self) -> None:
        if self.synapse not in SYNAPSES:
            raise ValueError(f"synapse kind must be one of {SYNAPSES}, got {self.synapse!r}")
        if self.neuron not in NEURONS:
            raise ValueError(f"neuron model must be one of {NEURONS}, got {self.neuron!r}")
        if (self.synapse == "input") != (self.spec.kind == "input"):
            raise ValueError(f"{self.spec.name}: a {self.spec.kind} layer has a synapse")

    @classmethod
    def of(cls, spec: NetxLayer, where: str = "") -> LayerProcess:
        """The process of a netx layer; a UserError naming what the emulator cannot run."""
        where = where or spec.name
        if spec.neuron is None and spec.sdnn is None:
            raise UserError(f"{where}: {spec.neuron_type} neurons are not supported by the "
                            "emulator (CUBA/LOIHI and SDNN are)")  # fmt: skip
        if spec.recurrent and spec.delay is not None:
            raise UserError(f"{where}: dense_rec with synaptic delays is not supported by the "
                            "emulator")  # fmt: skip
        if spec.kind != "dense":
            synapse = spec.kind
        elif spec.delay is not None:
            synapse = "delay_dense"
        else:
            synapse = "dense_rec" if spec.recurrent else "dense"
        neuron = "cuba_lif" if spec.neuron is not None else spec.sdnn.process
        return cls(spec, synapse, neuron)

    @property
    def variables(self) -> tuple[str, ...]:
        """The state variables the layer's Lava neuron holds: ``u``, ``v`` (CUBA) or the
        sigma-delta process's (``act``, ``residue`` for Delta, ``sigma`` for Sigma, all three
        for SigmaDelta)."""
        return ("u", "v") if self.neuron == "cuba_lif" else STATE[self.neuron]

    @property
    def graded(self) -> bool:
        """Whether the layer sends graded messages (sigma-delta), not 0/1 spikes (CUBA)."""
        return self.neuron != "cuba_lif"

    @property
    def plain(self) -> bool:
        """Whether the synapse holds no state beyond Lava's one-step buffer, so the layer's
        input over a chunk of steps is known before the chunk runs (the layer-major schedule)."""
        return self.synapse in PLAIN_SYNAPSES
