"""Bit-exact PyTorch emulator of Lava's fixed-point netx networks (Input, Conv, Dense + CUBA).

- :mod:`.cuba`: the integer CUBA-LIF step of Lava's ``fixed_pt`` LIF model (``cuba_step``).
- :mod:`.synapse`: Lava's fixed-point Conv and Dense synapse ops, netx's dense weight handling.
- the network comes from :func:`snn_deploy.netx.read_netx` (``params=True``).
- :mod:`.network`: :class:`Emulator` (``from_netx``, ``run``, ``reset_state`` / ``step``).
- :mod:`.sparse`: the event-driven (scatter-add) synapses of ``mode="sparse"``.

Semantics decisions and benchmark figures: ``docs/emulator.md``.
"""

from snn_deploy.emulator.cuba import cuba_step
from snn_deploy.emulator.network import Emulator, LayerTrace, Trace

__all__ = ["Emulator", "LayerTrace", "Trace", "cuba_step"]
