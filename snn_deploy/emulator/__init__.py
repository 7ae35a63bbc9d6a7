"""Bit-exact emulator of Lava's fixed-point netx networks (CUBA and sigma-delta).

- the network comes from :func:`snn_deploy.netx.read_netx` (``params=True``).
- :mod:`.process`: what a layer computes (``LayerProcess``: a synapse kind and a neuron model).
- :mod:`.network`: :class:`Emulator`, the one engine (``from_netx``, ``run``, ``reset_state`` /
  ``step``), and ``select_model``: the process model that runs a layer, :mod:`.lif` (CUBA-LIF
  behind a plain synapse) or :mod:`.integer` (the rest).
- :mod:`.cuba`, :mod:`.sigma_delta`: the reference integer neuron steps; :mod:`.synapse`,
  :mod:`.layers`, :mod:`.sparse`, :mod:`.native`: the synapse and neuron kernels.

Semantics decisions and benchmark figures: ``docs/emulator.md``.
"""

from snn_deploy.emulator.cuba import cuba_step
from snn_deploy.emulator.network import Emulator
from snn_deploy.emulator.trace import LayerTrace, Trace

__all__ = ["Emulator", "LayerTrace", "Trace", "cuba_step"]
