"""``verify NET --input``: Lava's CPU fixed_pt models against the emulator on one netx file.

The input is read once (:mod:`snn_deploy.emulator.inputs`) and fed to both with the same netx
keywords; every layer's output and the neuron state Lava exposes (``u``, ``v`` of a LIF;
``sigma``, ``act``, ``residue`` of a sigma-delta process) are compared at every step with
integer equality (:mod:`snn_deploy.verify.compare`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from snn_deploy.deploy import manifest_input_shape
from snn_deploy.emulator.inputs import NetxInput, load_netx_input, run_input
from snn_deploy.emulator.trace import RECORDABLE
from snn_deploy.lava import run as lava_run  # by module: the tests replace run_netx there
from snn_deploy.netx import layer_name
from snn_deploy.verify.compare import TraceComparison, compare_traces


@dataclass
class NetxVerification:
    """One netx file, one input: the comparison and both run times (seconds)."""

    net: Path
    input: NetxInput
    variables: tuple[str, ...]  # those compared in at least one layer
    comparison: TraceComparison
    lava_s: float
    emulator_s: float

    @property
    def total(self) -> int:
        return self.comparison.total

    def as_dict(self) -> dict:
        first = self.comparison.first
        return {
            "net": str(self.net),
            "input": str(self.input.path),
            "input_kind": self.input.kind,
            "input_message_bits": self.input.input_message_bits,
            "steps": self.input.num_steps,
            "compared": list(self.variables),
            "layers": [
                {
                    "layer": c.layer,
                    "name": layer_name(c.layer),
                    "mismatches": c.mismatches,
                    "nonzero_lava": c.spikes_reference,
                    "nonzero_emulator": c.spikes_candidate,
                }
                for c in self.comparison.layers
            ],  # fmt: skip
            "total_mismatches": self.total,
            "first_divergence": None if first is None else first.as_dict(),
            "lava_s": self.lava_s,
            "emulator_s": self.emulator_s,
        }

    def describe_failure(self) -> str:
        first = self.comparison.first
        where = "" if first is None else f"; first divergence: {first.describe()}"
        return f"{self.net}: {self.total} mismatch(es) between Lava and the emulator{where}"


def verify_netx(
    net: str | Path,
    input_npy: str | Path,
    num_steps: int | None = None,
    input_message_bits: int | None = None,
    mode: str = "dense",
    device: str = "cpu",
    spikes_only: bool = False,
    reset_interval: int | None = None,
    reset_offset: int = 0,
    num_layers: int | None = None,
) -> NetxVerification:
    """Run ``net`` on ``input_npy`` in Lava and on the emulator and compare (module docstring);
    ``reset_interval`` / ``reset_offset`` / ``num_layers`` are netx's keywords, given to both."""
    shape = manifest_input_shape(Path(net).parent)  # a DEPLOY's backbone.net: its manifest's
    inp = load_netx_input(net, input_npy, num_steps, input_message_bits, reset_interval,
                          reset_offset, num_layers, shape)  # fmt: skip
    variables = ("s",) if spikes_only else tuple(v for v in RECORDABLE)
    t0 = time.perf_counter()
    emulated = run_input(inp, variables, mode=mode, device=device)
    t1 = time.perf_counter()
    lava = lava_run.run_netx(net, inp.num_steps, input_spikes=inp.spikes, input_bias=inp.bias,
                    record=variables, **inp.netx_kwargs)  # fmt: skip
    t2 = time.perf_counter()
    comparison = compare_traces(lava.trace, emulated, variables)
    return NetxVerification(Path(net), inp, compared_variables(comparison, variables), comparison,
                            t2 - t1, t1 - t0)  # fmt: skip


def compared_variables(comparison: TraceComparison, asked: tuple[str, ...]) -> tuple[str, ...]:
    """The variables of ``asked`` that some layer of the file has and was compared on (a LIF
    has no ``sigma``, a sigma-delta layer no ``u``): what the report may say it compared."""
    return tuple(v for v in asked if any(v in c.mismatches for c in comparison.layers))
