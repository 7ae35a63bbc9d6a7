"""Layer-by-layer, step-by-step comparison of two recorded traces (Lava vs the emulator).

Counts are of differing elements: a layer's ``s`` mismatch count is the number of (neuron, step)
pairs whose spike differs, likewise ``u`` and ``v``. The first divergence is the earliest step at
which any compared variable of any layer differs; at that step the lowest layer index, then the
first neuron in Lava's C order, in the variable order ``u``, ``v``, ``s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from snn_deploy.emulator.trace import RECORDABLE, Trace
from snn_deploy.netx import layer_name


@dataclass(frozen=True)
class Divergence:
    """Where two traces first differ: layer index, 0-based step, neuron index in the layer's
    Lava shape, the variable, and both values (reference = Lava)."""

    layer: int
    step: int
    neuron: tuple[int, ...]
    variable: str
    reference: int
    candidate: int

    def as_dict(self) -> dict:
        return {
            "layer": self.layer,
            "step": self.step,
            "neuron": list(self.neuron),
            "variable": self.variable,
            "lava": self.reference,
            "emulator": self.candidate,
        }

    def describe(self) -> str:
        return (
            f"{layer_name(self.layer)}, step {self.step}, neuron {self.neuron}: "
            f"{self.variable} is {self.reference} in Lava, {self.candidate} in the emulator"
        )


@dataclass
class LayerComparison:
    """Mismatch counts of one layer per compared variable, and both spike totals."""

    layer: int
    mismatches: dict[str, int] = field(default_factory=dict)
    spikes_reference: int = 0
    spikes_candidate: int = 0

    @property
    def total(self) -> int:
        return sum(self.mismatches.values())


@dataclass
class TraceComparison:
    layers: list[LayerComparison]
    first: Divergence | None

    @property
    def total(self) -> int:
        return sum(layer.total for layer in self.layers)


def compare_traces(reference: Trace, candidate: Trace, variables=RECORDABLE) -> TraceComparison:
    """Compare every layer's ``variables`` at every step (exact integer equality)."""
    if len(reference.layers) != len(candidate.layers):
        raise ValueError(f"traces have {len(reference.layers)} and {len(candidate.layers)} layers")
    layers, first = [], None
    for i, (ref, cand) in enumerate(zip(reference.layers, candidate.layers, strict=True)):
        comp = LayerComparison(layer=i)
        if ref.s is not None and cand.s is not None:
            comp.spikes_reference = int(np.count_nonzero(ref.s))
            comp.spikes_candidate = int(np.count_nonzero(cand.s))
        for name in variables:
            a, b = getattr(ref, name), getattr(cand, name)
            if a is None or b is None:
                continue
            a, b = np.asarray(a, np.int64), np.asarray(b, np.int64)
            if a.shape != b.shape:
                raise ValueError(f"layer {i} {name}: shapes {a.shape} and {b.shape} differ")
            diff = a != b
            comp.mismatches[name] = int(np.count_nonzero(diff))
            if comp.mismatches[name]:
                steps = np.flatnonzero(diff.reshape(-1, diff.shape[-1]).any(axis=0))
                step = int(steps[0])
                neuron = tuple(int(k) for k in np.argwhere(diff[..., step])[0])
                here = Divergence(i, step, neuron, name, int(a[neuron + (step,)]),
                                  int(b[neuron + (step,)]))  # fmt: skip
                if first is None or here.step < first.step:
                    first = here
        layers.append(comp)
    return TraceComparison(layers, first)
