"""Hardware targets: ``targets/*.yaml`` loaded into typed records.

Hardware limits and per-operation costs are data, not code. A target file has ``name``, ``kind``,
``description``, ``sources`` (citation per key) and sections of figures. A figure is a scalar or a
mapping ``{value, source, estimate, note}``; ``source`` must name an entry of ``sources``.

Each kind lists the figures it requires (``REQUIRED``); a file that lacks one is a ``UserError``
naming the file and the field. Typed views (``CoreLimits``, ``NeuroCost``) are built from the
figures, so passes and the cost model never read raw dictionaries.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from snn_deploy.errors import UserError

TARGETS_DIR = Path(__file__).resolve().parent.parent / "targets"

_HOST_REQUIRED = (
    "compute.time_basis",
    "compute.peak_flops",
    "compute.efficiency",
    "compute.kernel_overhead_us",
    "power.dynamic_w",
)

# Figures every target of a kind must carry, as "section.field".
REQUIRED: dict[str, tuple[str, ...]] = {
    "neuromorphic": (
        "chip.neuro_cores",
        "chip.usable_neuro_cores",
        "chip.mesh",
        "chip.max_chips",
        "core.max_neurons",
        "core.memory_bytes",
        "core.neuron_state_bytes",
        "core.max_fan_in_axons",
        "core.max_fan_out_axons",
        "core.axon_in_bytes",
        "core.axon_out_bytes",
        "core.conv_weight_sharing",
        "bits.weight",
        "bits.weight_exp_min",
        "bits.weight_exp_max",
        "bits.u",
        "bits.v",
        "bits.decay",
        "bits.vth",
        "bits.bias_mant",
        "bits.bias_exp",
        "bits.max_message_bits",
        "cost.time_synop_ns",
        "cost.time_neuron_update_ns",
        "cost.time_barrier_us",
        "cost.energy_synop_pj",
        "cost.energy_neuron_update_pj",
        "cost.energy_spike_in_tile_pj",
        "cost.energy_tile_hop_pj",
        "cost.time_tile_hop_ns",
    ),
    # Hosts (GPU / CPU): dense compute priced from MACs, or timed on this machine.
    "gpu": _HOST_REQUIRED,
    "cpu": _HOST_REQUIRED,
}


@dataclass(frozen=True)
class Figure:
    """One number of a target file with where it comes from."""

    value: Any
    source: str | None = None
    estimate: bool = False
    note: str = ""


@dataclass(frozen=True)
class CoreLimits:
    """What one neuro core holds; ``fits`` names every limit a proposed core load exceeds."""

    max_neurons: int
    memory_bytes: int
    neuron_state_bytes: int
    max_fan_in_axons: int
    max_fan_out_axons: int

    def __post_init__(self) -> None:
        for name in ("max_neurons", "memory_bytes", "max_fan_in_axons", "max_fan_out_axons"):
            if getattr(self, name) <= 0:
                raise ValueError(f"core.{name} must be positive, got {getattr(self, name)}")

    def violations(
        self, neurons: int, memory_bytes: int, fan_in_axons: int, fan_out_axons: int = 0
    ) -> list[str]:
        out = []
        if neurons > self.max_neurons:
            out.append(f"neurons {neurons} > {self.max_neurons}")
        if memory_bytes > self.memory_bytes:
            out.append(f"memory {memory_bytes} B > {self.memory_bytes} B")
        if fan_in_axons > self.max_fan_in_axons:
            out.append(f"fan-in axons {fan_in_axons} > {self.max_fan_in_axons}")
        if fan_out_axons > self.max_fan_out_axons:
            out.append(f"fan-out axons {fan_out_axons} > {self.max_fan_out_axons}")
        return out

    def fits(
        self, neurons: int, memory_bytes: int, fan_in_axons: int, fan_out_axons: int = 0
    ) -> bool:
        return not self.violations(neurons, memory_bytes, fan_in_axons, fan_out_axons)


@dataclass(frozen=True)
class NeuroCost:
    """Per-operation time and energy of a neuromorphic core (Loihi-style)."""

    time_synop_ns: float
    time_neuron_update_ns: float
    time_barrier_us: float
    time_tile_hop_ns: float
    energy_synop_pj: float
    energy_neuron_update_pj: float
    energy_spike_in_tile_pj: float
    energy_tile_hop_pj: float


@dataclass(frozen=True)
class HostCost:
    """Dense compute on a GPU or CPU host.

    One layer update takes ``max(2 * MACs / (peak_flops * efficiency), kernel_overhead_us)``
    (compute-bound, or bound by the launch / synchronisation floor of one kernel); energy is
    ``dynamic_w`` (workload minus idle power) times that time. ``time_basis`` is ``modelled``
    (time from the figures) or ``measured`` (time measured on the machine running the tool).
    """

    time_basis: str
    peak_flops: float
    efficiency: float
    kernel_overhead_us: float
    dynamic_w: float

    def __post_init__(self) -> None:
        if self.time_basis not in ("modelled", "measured"):
            raise ValueError(
                f"compute.time_basis must be modelled or measured, not {self.time_basis!r}"
            )
        if self.peak_flops <= 0 or not 0 < self.efficiency <= 1:
            raise ValueError("compute.peak_flops must be > 0 and compute.efficiency in (0, 1]")
        if self.kernel_overhead_us < 0 or self.dynamic_w < 0:
            raise ValueError("compute.kernel_overhead_us and power.dynamic_w must be >= 0")


@dataclass(frozen=True)
class Target:
    name: str
    kind: str
    description: str
    path: Path
    sources: dict[str, str]
    figures: dict[str, dict[str, Figure]] = field(repr=False)

    def figure(self, dotted: str) -> Figure:
        section, _, name = dotted.partition(".")
        try:
            return self.figures[section][name]
        except KeyError:
            raise UserError(f"target {self.path}: missing field '{dotted}'") from None

    def value(self, dotted: str) -> Any:
        return self.figure(dotted).value

    def section_values(self, section: str) -> dict[str, Any]:
        return {k: f.value for k, f in self.figures.get(section, {}).items()}

    # Typed views of a neuromorphic target -------------------------------------------------
    @property
    def core_limits(self) -> CoreLimits:
        return CoreLimits(
            **{k: int(self.value(f"core.{k}")) for k in CoreLimits.__dataclass_fields__}
        )

    @property
    def neuro_cost(self) -> NeuroCost:
        return NeuroCost(
            **{k: float(self.value(f"cost.{k}")) for k in NeuroCost.__dataclass_fields__}
        )

    @property
    def host_cost(self) -> HostCost:
        """Typed view of a ``gpu`` / ``cpu`` target."""
        try:
            return HostCost(
                time_basis=str(self.value("compute.time_basis")),
                peak_flops=float(self.value("compute.peak_flops")),
                efficiency=float(self.value("compute.efficiency")),
                kernel_overhead_us=float(self.value("compute.kernel_overhead_us")),
                dynamic_w=float(self.value("power.dynamic_w")),
            )
        except ValueError as exc:
            raise UserError(f"target {self.path}: {exc}") from None

    @property
    def mesh(self) -> tuple[int, int]:
        rows, cols = self.value("chip.mesh")
        return int(rows), int(cols)


def resolve_target_path(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml"):
        if not p.is_file():
            raise UserError(f"target file not found: {p}")
        return p
    candidate = TARGETS_DIR / f"{name_or_path}.yaml"
    if not candidate.is_file():
        known = sorted(f.stem for f in TARGETS_DIR.glob("*.yaml"))
        raise UserError(f"unknown target '{name_or_path}' (known: {', '.join(known)})")
    return candidate


def _figure(path: Path, dotted: str, raw: Any, sources: dict[str, str]) -> Figure:
    if isinstance(raw, dict):
        if "value" not in raw:
            raise UserError(f"target {path}: field '{dotted}' has no 'value'")
        unknown = set(raw) - {"value", "source", "estimate", "note"}
        if unknown:
            raise UserError(f"target {path}: field '{dotted}' has unknown keys {sorted(unknown)}")
        src = raw.get("source")
        if src is not None and src not in sources:
            raise UserError(f"target {path}: field '{dotted}' cites unknown source '{src}'")
        return Figure(raw["value"], src, bool(raw.get("estimate", False)), str(raw.get("note", "")))
    return Figure(raw)


def load_target(name_or_path: str | Path) -> Target:
    """Load and validate a target by name (``loihi2``) or path (``targets/loihi2.yaml``)."""
    import yaml

    path = resolve_target_path(name_or_path)
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise UserError(f"target {path}: not valid YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise UserError(f"target {path}: expected a mapping at the top level")
    for key in ("name", "kind"):
        if key not in doc:
            raise UserError(f"target {path}: missing field '{key}'")
    sources = {str(k): str(v) for k, v in (doc.get("sources") or {}).items()}
    figures: dict[str, dict[str, Figure]] = {}
    for section, body in doc.items():
        if section in ("name", "kind", "description", "sources"):
            continue
        if not isinstance(body, dict):
            raise UserError(f"target {path}: section '{section}' must be a mapping")
        figures[section] = {
            str(k): _figure(path, f"{section}.{k}", v, sources) for k, v in body.items()
        }
    target = Target(
        name=str(doc["name"]),
        kind=str(doc["kind"]),
        description=str(doc.get("description", "")),
        path=path,
        sources=sources,
        figures=figures,
    )
    for dotted in REQUIRED.get(target.kind, ()):
        target.figure(dotted)  # raises UserError naming the missing field
    return target
