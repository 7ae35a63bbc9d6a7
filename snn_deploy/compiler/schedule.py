"""The scanline schedule of a deployed backbone as Lava runs it (one scanline per time step).

Steps are counted from 0 (Lava's ``time_step`` is this + 1). Frame ``f`` occupies steps
``[f R, (f + 1) R)`` with ``R = reset_interval = num_steps``; its scanline ``t`` is sent at step
``f R + t`` (a RingBuffer source sends ``data[..., time_step - 1]``), followed by
``flush_steps`` steps of no input.

Lava delays (``lava.proc.conv.models``): a Conv synapse sends, at each step, the sum it computed
from the previous step's input, so netx layer ``k`` integrates scanline ``t`` at step
``t + k + 1``: its ``delay`` is ``k + 1``. The tap window of layer ``k`` is therefore
``[k + 1, k + 1 + T)`` within the frame, and summing its spikes there gives exactly the spike sums
of the delay-free quantised network over its T scanlines.

Frames are isolated by netx's ``reset_interval``: ``Network(reset_interval=R, reset_offset=1)``
makes layer ``k`` zero ``u`` and ``v`` at time steps ``(1 + 1 + k) mod R`` (netx adds one for
hardware time and one per layer), i.e. at step ``f R + k + 1``: right before it integrates its
first input of the frame (the reset runs before the step's dynamics and that step's input is
kept), so every frame starts from rest, like the torch model's ``v = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

from snn_deploy.compiler.ir import Graph

SYNAPSE_DELAY = 1  # steps a Lava Conv synapse adds
RESET_OFFSET = 1  # netx reset_offset that puts layer k's reset at step k + 1


@dataclass(frozen=True)
class Schedule:
    """Per-frame timing of the deployed backbone (see the module docstring)."""

    num_scanlines: int
    delays: tuple[int, ...]  # per netx layer
    taps: tuple[int, ...]

    @property
    def flush_steps(self) -> int:
        return max(self.delays[t] for t in self.taps)

    @property
    def num_steps(self) -> int:
        return self.num_scanlines + self.flush_steps

    @property
    def reset_interval(self) -> int:
        return self.num_steps

    @property
    def reset_offset(self) -> int:
        return RESET_OFFSET

    def window(self, layer: int) -> tuple[int, int]:
        """Steps ``[start, stop)`` of a frame over which ``layer``'s spikes are summed."""
        d = self.delays[layer]
        return d, d + self.num_scanlines

    def as_dict(self) -> dict:
        return {
            "num_scanlines": self.num_scanlines,
            "steps_per_scanline": 1,
            "flush_steps": self.flush_steps,
            "num_steps": self.num_steps,
            "reset_interval": self.reset_interval,
            "reset_offset": self.reset_offset,
            "input_steps": [0, self.num_scanlines],
            "tap_windows": [list(self.window(t)) for t in self.taps],
            "layer_delays": list(self.delays),
        }


def lava_schedule(graph: Graph) -> Schedule:
    """The schedule of ``graph`` emitted as a conv-only netx file (no input layer)."""
    delays = tuple(SYNAPSE_DELAY * (k + 1) for k in range(len(graph.layers)))
    return Schedule(num_scanlines=graph.input.num_steps, delays=delays, taps=graph.taps)
