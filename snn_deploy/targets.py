"""Hardware targets: the YAML files of ``snn_deploy/assets/targets/`` loaded into typed records.

Hardware limits and per-operation costs are data, not code. A target file has ``name``, ``kind``,
``description``, ``sources`` (citation per key) and sections of figures. A figure is a scalar or a
mapping ``{value, source, estimate, note}``; ``source`` must name an entry of ``sources``.

A file may name a ``base`` (a target name such as ``chips/loihi2``, or a path relative to the
file): its sections and sources are the base's, overridden field by field. The Loihi 2 boards
(``oheo-gulch``, ``kapoho-point``, ``hala-point``, and ``loihi2`` = the 8-chip board) share one
chip description this way.

Typed views (pydantic models: ``ChipSpec``, ``BoardSpec``, ``CoreSpec``, ``BitWidths``,
``NeuroCost``, ``HostCost``) are built and checked when the file is loaded, so passes and the
cost model read ``target.core.max_neurons``, never raw dictionaries; a file that lacks a figure
of its kind is a ``UserError`` naming the file and the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from snn_deploy.errors import UserError
from snn_deploy.fsutil import read_text
from snn_deploy.safeyaml import safe_load

# Shipped inside the package, so an installed (non-editable) copy finds them.
TARGETS_DIR = Path(str(resources.files("snn_deploy") / "assets" / "targets"))


class _View(BaseModel):
    # no NaN or infinity anywhere; no bool where a number is due (see _number)
    model_config = ConfigDict(extra="ignore", frozen=True, allow_inf_nan=False)


def _number(v):
    """YAML's ``true`` is no number (pydantic would read it as 1)."""
    if isinstance(v, bool):
        raise ValueError(f"must be a number, not {v}")
    return v


_Num = BeforeValidator(_number)
# A count or size of hardware: an integer, at least one.
Count = Annotated[int, Field(ge=1, strict=True), _Num]
# A time, an energy or a rate of the cost model: finite, > 0 or >= 0.
PositiveFloat = Annotated[float, Field(gt=0), _Num]
NonNegativeFloat = Annotated[float, Field(ge=0), _Num]


def _bits(hi: int, lo: int = 1):
    """A bit width in ``[lo, hi]``: ``hi`` is what Lava's fixed_pt models (and so netx and the
    emulator) hold for that field, not a limit of the hardware."""
    return Annotated[int, Field(ge=lo, le=hi, strict=True), _Num]


class ChipSpec(_View):
    neuro_cores: Count
    usable_neuro_cores: Count
    mesh: tuple[Count, Count]

    @model_validator(mode="after")
    def _fits(self):
        if self.usable_neuro_cores > self.neuro_cores:
            raise ValueError(
                f"usable_neuro_cores {self.usable_neuro_cores} > neuro_cores {self.neuro_cores}"
            )
        if self.mesh[0] * self.mesh[1] < self.neuro_cores:
            raise ValueError(f"mesh {list(self.mesh)} holds fewer than {self.neuro_cores} cores")
        return self


ROUTING_RULES = ("dimension-order",)


class BoardSpec(_View):
    """A board: its chips, their arrangement as a box of (x, y, z) chip positions joined by
    chip-to-chip links to their neighbours along each axis, and the rule a message takes between
    two chips (``snn_deploy.cost.board``)."""

    chips: Count
    neuro_cores: Count | None = None  # a published total, when the board has one
    arrangement: tuple[Count, Count, Count] | None = None  # None: the chips in a line
    routing: str = "dimension-order"

    @model_validator(mode="after")
    def _holds_chips(self):
        if self.arrangement is not None and math.prod(self.arrangement) != self.chips:
            raise ValueError(
                f"arrangement {list(self.arrangement)} holds {math.prod(self.arrangement)} "
                f"chips, not {self.chips}"
            )
        if self.routing not in ROUTING_RULES:
            raise ValueError(f"routing {self.routing!r} is not one of {list(ROUTING_RULES)}")
        return self

    @property
    def box(self) -> tuple[int, int, int]:
        """The (x, y, z) chip positions of the board."""
        return self.arrangement or (self.chips, 1, 1)


class CoreSpec(_View):
    """The per-core registers' limits (the columns of Intel's compiler log), and how the chip
    counts a neuron update (Intel's profiler: every allocated compartment, per microcode pass,
    every step, plus the updates a spike adds)."""

    max_neurons: Count
    tile_address_space: Count
    synmem_words: Count
    conv_synapse_words: Count
    synmem_word_bits: Count
    dense_synapse_bits: Count
    input_encoder_units: Count
    max_input_encoders: Count
    max_axon_in: Count
    max_axon_map: Count
    max_axon_mem: Count
    tile_x_power_of_two: bool
    neuron_passes_cuba: Count
    neuron_passes_sigma_delta: Count
    neuron_updates_per_spike_cuba: NonNegativeFloat
    neuron_updates_per_spike_sigma_delta: NonNegativeFloat


class BitWidths(_View):
    """Bit widths of the chip's fixed-point fields. The ceilings are Lava's fixed_pt Vars
    (lava/proc/lif/models.py, lava/proc/conv/models.py): weights 8 bits (netx's
    ``optimize_weight_bits`` shifts into 8), u, v, vth in int32, bias in int16, graded spikes of
    24 bits; a chip file cannot claim more than the deployment format holds."""

    weight: _bits(8)
    weight_exp_min: Annotated[int, Field(strict=True), _Num]
    weight_exp_max: Annotated[int, Field(strict=True), _Num]
    u: _bits(32, lo=8)  # the compiler's accumulator bound is 2^(u - 1 - 6): a_in << 6
    v: _bits(32, lo=8)
    decay: _bits(16)
    vth: _bits(31)
    bias_mant: _bits(16)
    bias_exp: _bits(16, lo=0)
    max_message_bits: _bits(24)

    @model_validator(mode="after")
    def _exp_range(self):
        if self.weight_exp_min > self.weight_exp_max:
            raise ValueError(
                f"weight_exp_min {self.weight_exp_min} > weight_exp_max {self.weight_exp_max}"
            )
        return self


class NeuroCost(_View):
    """Per-operation time and energy of a Loihi-style core (see ``snn_deploy.cost.estimate``).

    A per-operation time or energy may be 0 (that term switched off); the barrier, which every
    step takes, the chip links' rates (the model divides by them) and the calibration are > 0.
    """

    time_synop_ns: NonNegativeFloat
    time_neuron_update_ns: NonNegativeFloat
    time_spike_ns: NonNegativeFloat
    time_synmem_word_ns: NonNegativeFloat
    time_barrier_us: PositiveFloat
    time_tile_hop_ns: NonNegativeFloat
    chip_link_bytes_per_s: PositiveFloat
    graded_spike_bytes: PositiveFloat
    binary_spike_bytes: PositiveFloat
    energy_synop_pj: NonNegativeFloat
    energy_neuron_update_pj: NonNegativeFloat
    energy_spike_in_tile_pj: NonNegativeFloat
    energy_tile_hop_pj: NonNegativeFloat
    energy_calibration: PositiveFloat

    @property
    def chip_link_graded_spikes_per_s(self) -> float:
        """Graded spikes a chip-to-chip link carries per second (its bytes over a spike's)."""
        return self.chip_link_bytes_per_s / self.graded_spike_bytes

    @property
    def chip_link_binary_spikes_per_s(self) -> float:
        return self.chip_link_bytes_per_s / self.binary_spike_bytes


class NeuroPower(_View):
    static_w_per_chip: NonNegativeFloat


class HostCost(_View):
    """Dense compute on a GPU or CPU host.

    One layer update takes ``max(2 * MACs / (peak_flops * efficiency), kernel_overhead_us)``
    (compute-bound, or bound by the launch / synchronisation floor of one kernel); energy is
    ``dynamic_w`` (workload minus idle power) times that time. ``time_basis`` is ``modelled``
    (time from the figures) or ``measured`` (time measured on the machine running the tool).
    """

    time_basis: str
    peak_flops: PositiveFloat
    efficiency: Annotated[float, Field(gt=0, le=1), _Num]
    kernel_overhead_us: NonNegativeFloat
    dynamic_w: NonNegativeFloat

    @field_validator("time_basis")
    @classmethod
    def _basis(cls, v: str) -> str:
        if v not in ("modelled", "measured"):
            raise ValueError(f"must be modelled or measured, not {v!r}")
        return v


# Where a view that spans sections expects a field (for naming a missing one).
_SECTION_OF = {"dynamic_w": "power"}

# Per kind: the typed views a target must provide, as (attribute, section, model).
_HOST_VIEWS = (("host_cost", ("compute", "power"), HostCost),)
VIEWS: dict[str, tuple] = {
    "neuromorphic": (
        ("chip", ("chip",), ChipSpec),
        ("board", ("board",), BoardSpec),
        ("core", ("core",), CoreSpec),
        ("bits", ("bits",), BitWidths),
        ("cost", ("cost",), NeuroCost),
        ("power", ("power",), NeuroPower),
    ),
    "gpu": _HOST_VIEWS,
    "cpu": _HOST_VIEWS,
}


@dataclass(frozen=True)
class Figure:
    """One number of a target file with where it comes from."""

    value: Any
    source: str | None = None
    estimate: bool = False
    note: str = ""
    # [low, high]: the spread of the measurements a calibrated figure was fitted on
    range: tuple[float, float] | None = None


@dataclass(frozen=True)
class Target:
    name: str
    kind: str
    description: str
    path: Path
    sources: dict[str, str]
    figures: dict[str, dict[str, Figure]] = field(repr=False)
    views: dict[str, BaseModel] = field(default_factory=dict, repr=False)

    def calibration_end(self, end: str) -> Target:
        """This target with every figure that carries a ``range`` at its ``low`` or ``high``
        end: the model at the ends of its calibration runs' spread."""
        if end not in ("low", "high"):
            raise ValueError(f"end must be low or high, not {end!r}")
        k = 0 if end == "low" else 1
        figures = {
            s: {n: replace(f, value=f.range[k]) if f.range else f for n, f in body.items()}
            for s, body in self.figures.items()
        }
        return replace(self, figures=figures, views=_views(self.path, self.kind, figures))

    @property
    def ranged_figures(self) -> list[str]:
        """The dotted names of the figures that carry a calibration range."""
        return [f"{s}.{n}" for s, body in self.figures.items() for n, f in body.items() if f.range]

    def figure(self, dotted: str) -> Figure:
        section, _, name = dotted.partition(".")
        try:
            return self.figures[section][name]
        except KeyError:
            raise UserError(f"target {self.path}: missing field '{dotted}'") from None

    def _view(self, name: str):
        try:
            return self.views[name]
        except KeyError:
            raise UserError(f"target {self.name} ({self.kind}) has no '{name}' figures") from None

    # Typed views -----------------------------------------------------------------------------
    @property
    def chip(self) -> ChipSpec:
        return self._view("chip")

    @property
    def board(self) -> BoardSpec:
        return self._view("board")

    @property
    def core(self) -> CoreSpec:
        return self._view("core")

    @property
    def bits(self) -> BitWidths:
        return self._view("bits")

    @property
    def cost(self) -> NeuroCost:
        return self._view("cost")

    @property
    def power(self) -> NeuroPower:
        return self._view("power")

    @property
    def host_cost(self) -> HostCost:
        """Typed view of a ``gpu`` / ``cpu`` target."""
        return self._view("host_cost")

    @property
    def mesh(self) -> tuple[int, int]:
        return self.chip.mesh

    @property
    def usable_cores(self) -> int:
        """Neuro cores the partitioner may use on the whole board."""
        cores = self.board.chips * self.chip.usable_neuro_cores
        return min(cores, self.board.neuro_cores) if self.board.neuro_cores else cores


def known_targets() -> list[str]:
    return sorted(f.stem for f in TARGETS_DIR.glob("*.yaml"))


def resolve_target_path(name_or_path: str | Path, relative_to: Path | None = None) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml"):
        if relative_to is not None and not p.is_absolute():
            p = relative_to / p
        if not p.is_file():
            raise UserError(f"target file not found: {p}")
        return p
    candidate = TARGETS_DIR / f"{name_or_path}.yaml"
    if not candidate.is_file():
        raise UserError(f"unknown target '{name_or_path}' (known: {', '.join(known_targets())})")
    return candidate


def _finite(path: Path, dotted: str, value: Any) -> Any:
    """Every number of a target file is finite, also those no typed view reads."""
    items = value if isinstance(value, list) else [value]
    if any(isinstance(v, float) and not math.isfinite(v) for v in items):
        raise UserError(f"target {path}: field '{dotted}': {value} is not a finite number")
    return value


def _figure(path: Path, dotted: str, raw: Any, sources: dict[str, str]) -> Figure:
    if isinstance(raw, dict):
        if "value" not in raw:
            raise UserError(f"target {path}: field '{dotted}' has no 'value'")
        unknown = set(raw) - {"value", "source", "estimate", "note", "range"}
        if unknown:
            raise UserError(f"target {path}: field '{dotted}' has unknown keys {sorted(unknown)}")
        src = raw.get("source")
        if src is not None and src not in sources:
            raise UserError(f"target {path}: field '{dotted}' cites unknown source '{src}'")
        value = _finite(path, dotted, raw["value"])
        rng = _range(path, dotted, raw.get("range"), value)
        return Figure(value, src, bool(raw.get("estimate", False)), str(raw.get("note", "")), rng)
    return Figure(_finite(path, dotted, raw))


def _range(path: Path, dotted: str, raw: Any, value: Any) -> tuple[float, float] | None:
    """A figure's calibration range: two finite numbers, low <= value <= high."""
    if raw is None:
        return None
    numbers = isinstance(raw, list) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in [*raw, value]
    )
    ok = numbers and len(raw) == 2
    if not ok or not all(math.isfinite(v) for v in raw) or not raw[0] <= value <= raw[1]:
        raise UserError(
            f"target {path}: field '{dotted}': range {raw} must be [low, high] numbers with "
            f"low <= value ({value}) <= high"
        )
    return float(raw[0]), float(raw[1])


_META = ("name", "kind", "description", "sources", "base")


def _check_sources(path: Path, sources: Any) -> None:
    """``sources``: a mapping of source name -> citation, which figures cite by name."""
    if sources is None:
        return
    if not isinstance(sources, dict):
        raise UserError(f"target {path}: 'sources' must be a mapping of name: citation, found "
                        f"a {type(sources).__name__}")  # fmt: skip
    for name, citation in sources.items():
        if isinstance(citation, (dict, list)):
            raise UserError(f"target {path}: source '{name}' must be a citation (text), found "
                            f"a {type(citation).__name__}")  # fmt: skip


def _read_doc(path: Path, chain: tuple[Path, ...] = ()) -> dict:
    """The file's mapping with its ``base`` merged in (sections field by field)."""
    import yaml

    if path.resolve() in chain:
        raise UserError(f"target {path}: 'base' refers back to itself")
    text = read_text(path, "target file")
    try:
        doc = safe_load(text, f"target {path}")
    except yaml.YAMLError as exc:
        raise UserError(f"target {path}: not valid YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise UserError(f"target {path}: expected a mapping at the top level")
    for section, body in doc.items():
        if section not in _META and not isinstance(body, dict):
            raise UserError(f"target {path}: section '{section}' must be a mapping")
    _check_sources(path, doc.get("sources"))
    if "base" not in doc:
        return doc
    base_path = resolve_target_path(str(doc["base"]), relative_to=path.parent)
    merged = _read_doc(base_path, (*chain, path.resolve()))
    merged.pop("name", None)
    for key, body in doc.items():
        if key == "base":
            continue
        if key in _META:
            merged[key] = body if key != "sources" else {**merged.get("sources", {}), **body}
        else:
            merged[key] = {**merged.get(key, {}), **body}
    return merged


def load_target(name_or_path: str | Path) -> Target:
    """Load and validate a target by name (``loihi2``) or path (``my-board.yaml``)."""
    path = resolve_target_path(name_or_path)
    doc = _read_doc(path)
    for key in ("name", "kind"):
        if key not in doc:
            raise UserError(f"target {path}: missing field '{key}'")
    sources = {str(k): str(v) for k, v in (doc.get("sources") or {}).items()}
    figures: dict[str, dict[str, Figure]] = {}
    for section, body in doc.items():
        if section in _META:
            continue
        figures[section] = {
            str(k): _figure(path, f"{section}.{k}", v, sources) for k, v in body.items()
        }
    kind = str(doc["kind"])
    return Target(
        name=str(doc["name"]),
        kind=kind,
        description=str(doc.get("description", "")),
        path=path,
        sources=sources,
        figures=figures,
        views=_views(path, kind, figures),
    )


def _views(path: Path, kind: str, figures: dict[str, dict[str, Figure]]) -> dict[str, BaseModel]:
    """The typed views of a target's figures, checked (a ``UserError`` naming the field)."""
    views = {}
    for attr, sections, model in VIEWS.get(kind, ()):
        values = {}
        for s in sections:
            values.update({k: f.value for k, f in figures.get(s, {}).items()})
        try:
            views[attr] = model.model_validate(values)
        except ValidationError as exc:
            err = exc.errors()[0]
            name = str(err["loc"][0]) if err["loc"] else ""
            section = next((s for s in sections if name in figures.get(s, {})), None)
            section = section or _SECTION_OF.get(name, sections[0])
            if err["type"] == "missing":
                raise UserError(f"target {path}: missing field '{section}.{name}'") from None
            msg = err["msg"].removeprefix("Value error, ")
            where = f"{section}.{name}" if name else section  # a check across the section
            raise UserError(f"target {path}: field '{where}': {msg}") from None
    return views
