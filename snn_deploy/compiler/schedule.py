"""The scanline schedule of a compiled backbone: :class:`snn_deploy.deploy.Schedule` for a graph.

The schedule itself (Lava's one step of delay per layer, tap windows, netx resets) is part of the
deployment contract and documented there.
"""

from __future__ import annotations

from snn_deploy.compiler.ir import Graph
from snn_deploy.deploy import Schedule


def lava_schedule(graph: Graph) -> Schedule:
    """The schedule of ``graph`` emitted as a conv-only netx file (no input layer)."""
    return Schedule.for_layers(graph.input.num_steps, len(graph.layers), tuple(graph.taps))
