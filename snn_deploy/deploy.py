"""The deployment contract: a DEPLOY directory's typed manifest, written once and read once.

``snn-deploy compile`` builds a :class:`Manifest` and writes it as ``manifest.json`` beside the
files it lists (``backbone.net``, ``host.onnx``, ``report.md``, optionally ``backbone.nir``);
:func:`load_deployment` parses it once, checks every field (a ``UserError`` names the field), that
every listed file is a plain name inside DEPLOY, exists and has the recorded sha256, and reads
``backbone.net`` with the one netx reader. The emulator, ``verify``, the runtime backends and the
cost model take the :class:`Deployment` it returns, never a path plus a dict.

The scanline :class:`Schedule` (one scanline per Lava time step):

Steps are counted from 0 (Lava's ``time_step`` is this + 1). Frame ``f`` occupies steps
``[f R, (f + 1) R)`` with ``R = reset_interval = num_steps``; its scanline ``t`` is sent at step
``f R + t``, followed by ``flush_steps`` steps of no input. A Lava Conv synapse sends, at each
step, the sum it computed from the previous step's input, so netx layer ``k`` integrates scanline
``t`` at step ``t + k + 1``: its delay is ``k + 1`` and its tap window ``[k + 1, k + 1 + T)``.
``Network(reset_interval=R, reset_offset=1)`` makes layer ``k`` zero ``u`` and ``v`` at step
``f R + k + 1``, right before it integrates its first input of the frame, so every frame starts
from rest like the torch model.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_serializer,
    model_validator,
)

from snn_deploy import safejson
from snn_deploy.emulator import Emulator
from snn_deploy.errors import UserError
from snn_deploy.fsutil import read_text, sha256_file
from snn_deploy.models.checkpoint import resolve_checkpoint_path
from snn_deploy.netx import NetxNetwork, read_netx
from snn_deploy.recipe import Recipe

MANIFEST = "manifest.json"
FORMAT = "snn-deploy.deployment"
FORMAT_VERSION = 1
BACKBONE = "backbone.net"
REQUIRED_FILES = (BACKBONE, "host.onnx", "report.md")
SYNAPSE_DELAY = 1  # steps a Lava Conv synapse adds
RESET_OFFSET = 1  # netx reset_offset that puts layer k's reset at step k + 1
# One frame's dense input (steps x X x Y x C) beyond this (8 GiB as float32) is refused when the
# manifest is read, before a backend allocates it.
MAX_FRAME_ELEMENTS = 2**31


class _Model(BaseModel):
    # written with allow_nan=False: a NaN or Infinity read back is a damaged field
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _positive_shape(shape: tuple[int, ...]) -> tuple[int, ...]:
    if min(shape) < 1:
        raise ValueError(f"every size must be >= 1, got {list(shape)}")
    return shape


class RecipeFile(_Model):
    """The recipe file ``compile --recipe`` took the range (grid) and decoding from, in place
    of the checkpoint's own: its path as given, its sha256, and the name of the recipe the
    weights were trained with."""

    path: str
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    trained_recipe: str


class CheckpointRef(_Model):
    """The checkpoint a deployment was compiled from (its name and sha256: the weights), and,
    where compiled for another recipe's range, that recipe's file (written only then)."""

    name: str
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    recipe_file: RecipeFile | None = None

    @model_serializer(mode="wrap")
    def _only_set(self, handler):  # a deployment of the checkpoint's own recipe: no entry
        out = handler(self)
        if self.recipe_file is None:
            out.pop("recipe_file", None)
        return out


class InputQuantisation(_Model):
    """Encoding payload floats -> the first layer's graded spikes:
    ``min(floor(payload * scale + 1/2), clip)`` per channel (negative payloads become 0)."""

    encoding: str
    scale: tuple[float, ...] = Field(min_length=1)
    clip: int = Field(ge=1, le=2**24 - 1)
    rounding: str = "floor(payload * scale + 0.5), then min(., clip)"
    layout: str = "payload [T, C, X, Y] -> Lava input [X, Y, C] per step"

    @field_validator("scale")
    @classmethod
    def _finite(cls, scale):
        if not all(math.isfinite(s) and s > 0 for s in scale):
            raise ValueError(f"scales must be finite and > 0, got {list(scale)}")
        return scale

    def quantise(self, payload):
        """``payload`` [..., C, X, Y] (numpy or torch) -> integer graded spikes (same type)."""
        return quantise_payload(payload, self.scale, self.clip)


def quantise_payload(payload, scale, clip):
    """``min(floor(payload * scale + 1/2), clip)`` with ``scale`` per channel of
    ``payload`` [..., C, X, Y] (numpy or torch); negative payloads become 0."""
    import torch

    is_torch = isinstance(payload, torch.Tensor)
    p = payload if is_torch else torch.as_tensor(np.asarray(payload))
    s = torch.as_tensor(scale, dtype=torch.float64, device=p.device).view(-1, 1, 1)
    q = torch.floor(p.double() * s + 0.5).clamp(0, clip)
    return q if is_torch else q.numpy()


class BiasStats(_Model):
    min: int
    max: int
    mean: float


class SaturationDoc(_Model):
    """What quantisation did to one layer (the compiler's ``Saturation``, as stored)."""

    binding: Literal["weight", "bias", "vth"]
    weights_at_limit: float = Field(ge=0, le=1)
    weights_zeroed: float = Field(ge=0, le=1)
    bias_at_limit: int = Field(ge=0)
    accum_bound: int = Field(ge=0)
    accum_limit: int = Field(ge=1)
    overflow_risk: bool
    decay_error: float = Field(ge=0)


class LayerEntry(_Model):
    """One netx layer of the backbone as compiled (shapes in netx (x, y, f) order)."""

    index: int = Field(ge=0)
    name: str
    kind: Literal["conv"]
    in_shape: tuple[int, int, int]
    out_shape: tuple[int, int, int]
    torch_out_shape: tuple[int, int, int]
    kernel: tuple[int, int]
    stride: tuple[int, int]
    padding: tuple[int, int]
    weight_bits: int = Field(ge=1, le=8)
    weight_exp: int
    scale: float
    vth: int = Field(ge=0)
    du: int = Field(ge=-1, le=4095)
    dv: int = Field(ge=0, le=4096)
    bias_exp: int
    bias: BiasStats
    num_message_bits: int = Field(ge=0, le=24)
    output_message_bits: int = Field(ge=0, le=24)
    input_max: float
    saturation: SaturationDoc
    neurons: int = Field(ge=1)
    fan_in: int = Field(ge=1)
    synapses: int = Field(ge=0)
    cores: int = Field(ge=1)

    _shapes = field_validator("in_shape", "out_shape", "torch_out_shape", "kernel", "stride")(
        classmethod(lambda cls, v: _positive_shape(v))
    )


class Tap(_Model):
    """A backbone layer whose spikes the host sums."""

    layer: int = Field(ge=0)
    name: str
    shape: tuple[int, int, int]
    torch_shape: tuple[int, int, int]
    stride: int = Field(ge=1)
    delay: int = Field(ge=0)

    _shapes = field_validator("shape", "torch_shape")(
        classmethod(lambda cls, v: _positive_shape(v))
    )


class Schedule(_Model):
    """Per-frame timing of the deployed backbone (see the module docstring)."""

    num_scanlines: int = Field(ge=1)
    steps_per_scanline: int = Field(ge=1, default=1)
    flush_steps: int = Field(ge=0)
    num_steps: int = Field(ge=1)
    reset_interval: int = Field(ge=1)
    reset_offset: int = Field(ge=0)
    input_steps: tuple[int, int]
    tap_windows: tuple[tuple[int, int], ...]
    layer_delays: tuple[int, ...] = Field(min_length=1)

    @model_validator(mode="after")
    def _consistent(self):
        want = self.num_scanlines * self.steps_per_scanline + self.flush_steps
        if self.num_steps != want:
            raise ValueError(
                f"num_steps {self.num_steps} != num_scanlines x steps_per_scanline + flush_steps "
                f"= {want}"
            )
        for start, stop in self.tap_windows:
            if not 0 <= start < stop <= self.num_steps:
                raise ValueError(f"tap window [{start}, {stop}) outside [0, {self.num_steps})")
        if min(self.layer_delays) < 0:
            raise ValueError("layer_delays must be >= 0")
        return self

    @classmethod
    def for_layers(cls, num_scanlines: int, num_layers: int, taps: tuple[int, ...]) -> Schedule:
        """The schedule of a conv-only netx file of ``num_layers`` layers (no input layer)."""
        delays = tuple(SYNAPSE_DELAY * (k + 1) for k in range(num_layers))
        flush = max(delays[t] for t in taps)
        steps = num_scanlines + flush
        return cls(
            num_scanlines=num_scanlines,
            flush_steps=flush,
            num_steps=steps,
            reset_interval=steps,
            reset_offset=RESET_OFFSET,
            input_steps=(0, num_scanlines),
            tap_windows=tuple((delays[t], delays[t] + num_scanlines) for t in taps),
            layer_delays=delays,
        )

    @property
    def delays(self) -> tuple[int, ...]:
        return self.layer_delays

    def window(self, layer: int) -> tuple[int, int]:
        """Steps ``[start, stop)`` of a frame over which ``layer``'s spikes are summed."""
        d = self.layer_delays[layer]
        return d, d + self.num_scanlines

    def input_step(self, scanline: int) -> int:
        """The time step that carries scanline ``scanline``'s packet (the first of its steps)."""
        return scanline * self.steps_per_scanline


def _plain_name(name: str, field: str) -> str:
    p = PurePosixPath(name)
    if not name or p.is_absolute() or len(p.parts) != 1 or p.name in (".", "..") or "\\" in name:
        raise ValueError(f"{field}: {name!r} must be a plain file name inside DEPLOY")
    return name


class HostInput(_Model):
    name: str
    shape: tuple[int | str, ...]
    dtype: Literal["float32"]


class Host(_Model):
    """``host.onnx``: the bridge, neck and head on the host; inputs are the taps' spike sums."""

    file: str
    opset: int = Field(ge=7)
    inputs: tuple[HostInput, ...] = Field(min_length=1)
    outputs: tuple[str, ...] = Field(min_length=1)

    _file = field_validator("file")(classmethod(lambda cls, v: _plain_name(v, "host.file")))


class CoreRegistersDoc(_Model):
    """Per-core registers of one layer (the columns of Intel's compiler log)."""

    AxonIn: int = Field(ge=0)
    NeuronGr: int = Field(ge=0)
    Neurons: int = Field(ge=0)
    Synapses: int = Field(ge=0)
    AxonMap: int = Field(ge=0)
    AxonMem: int = Field(ge=0)


class CoreMapLayer(_Model):
    """One layer's placement, as the partitioner's ``LayerPlacement.as_dict`` writes it."""

    name: str
    cores: int = Field(ge=1)
    kind: Literal["input", "conv", "dense"]
    shape: tuple[int, ...] = Field(min_length=1)
    neurons: int = Field(ge=0)
    synapses: int = Field(ge=0)
    fan_in: int = Field(ge=0)
    stored_weights: int = Field(ge=0)
    weight_bits: int = Field(ge=0)
    stored_bits_per_weight: int = Field(ge=0)
    chips: tuple[int, ...]
    tile: tuple[int, ...] = Field(min_length=1)
    tiles: tuple[int, ...] = Field(min_length=1)
    registers_per_core: CoreRegistersDoc
    neurons_per_core: int = Field(ge=0)
    synmem_words_per_core: int = Field(ge=0)
    binding: str
    positions: tuple[tuple[int, int, int], ...]
    mean_hops_out: float = Field(ge=0)
    chip_crossings_out: int = Field(ge=0)

    @model_validator(mode="after")
    def _placed(self):
        if len(self.positions) != self.cores:
            raise ValueError(f"{len(self.positions)} positions for {self.cores} cores")
        if math.prod(self.tiles) != self.cores:
            raise ValueError(f"tiles {list(self.tiles)} do not make {self.cores} cores")
        return self


class CoreMapDoc(_Model):
    """The compiler's core map as stored (the partitioner's ``CoreMap.as_dict``; the field order
    is the one ``manifest.json`` has always had)."""

    target: str
    total_cores: int = Field(ge=1)
    chips_used: int = Field(ge=1)
    layers: tuple[CoreMapLayer, ...] = Field(min_length=1)
    input_layer: Literal["cores", "adapter"] | None
    cores_per_chip: int = Field(ge=1)
    mesh: tuple[int, int]

    @model_validator(mode="after")
    def _totals(self):
        if sum(layer.cores for layer in self.layers) != self.total_cores:
            raise ValueError(f"total_cores {self.total_cores} is not the sum over its layers")
        return self


class _Written(_Model):
    """A record whose optional entries are written only where the compiler wrote them."""

    @model_serializer(mode="wrap")
    def _only_set(self, handler):
        fields = type(self).model_fields
        keep = {fields[n].alias or n for n in self.model_fields_set}
        return {k: v for k, v in handler(self).items() if k in keep}


class StageAP(_Written):
    """AP of each compiler stage (``AP_METRIC``; None where no class has ground truth)."""

    float_: float | None = Field(None, alias="float")
    quantised: float | None = None
    finetuned: float | None = None

    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, populate_by_name=True,
        serialize_by_alias=True,
    )  # fmt: skip


class EpochLoss(_Model):
    epoch: int = Field(ge=1)
    loss: float


class APScored(_Model):
    """What the compile's AP was scored on (``Evaluation.scored``)."""

    split: str
    frames: int = Field(ge=0)
    ground_truth: dict[str, dict[str, int]]
    warnings: tuple[str, ...]


class Metrics(_Written):
    """What the compiler measured; the AP entries only with ``compile --data``."""

    finetune_epochs: int = Field(ge=0)
    finetune_history: tuple[EpochLoss, ...] = ()
    ap: StageAP | None = None
    ap_metric: str | None = None
    ap_scored: APScored | None = None


class Manifest(_Model):
    """``manifest.json`` (``docs/compiler.md`` lists the fields); written with a fixed key order
    and no timestamps, so the same compile gives the same bytes."""

    format: Literal["snn-deploy.deployment"] = FORMAT
    format_version: Literal[1] = FORMAT_VERSION
    target: str
    checkpoint: CheckpointRef
    recipe: Recipe
    input_shape: tuple[int, int, int]
    input_message_bits: int = Field(ge=0, le=24)
    input_quantisation: InputQuantisation
    layers: tuple[LayerEntry, ...] = Field(min_length=1)
    taps: tuple[Tap, ...] = Field(min_length=1)
    schedule: Schedule
    host: Host
    core_map: CoreMapDoc
    metrics: Metrics
    versions: dict[str, str]
    hashes: dict[str, str]

    _shape = field_validator("input_shape")(classmethod(lambda cls, v: _positive_shape(v)))
    _recipe = field_validator("recipe")(classmethod(lambda cls, v: _complete(v, "")))

    @field_validator("hashes")
    @classmethod
    def _hashes(cls, hashes: dict[str, str]) -> dict[str, str]:
        for name, digest in hashes.items():
            _plain_name(name, "hashes")
            if not isinstance(digest, str) or len(digest) != 64:
                raise ValueError(f"hashes[{name!r}] must be a sha256 hex digest")
        for name in REQUIRED_FILES:
            if name not in hashes:
                raise ValueError(f"hashes lists no {name}")
        return hashes

    @model_validator(mode="after")
    def _consistent(self):
        n = len(self.layers)
        for i, layer in enumerate(self.layers):
            if layer.index != i:
                raise ValueError(f"layers[{i}].index is {layer.index}")
        for k, tap in enumerate(self.taps):
            if tap.layer >= n:
                raise ValueError(f"taps[{k}].layer {tap.layer} names no layer (there are {n})")
        if len(self.schedule.tap_windows) != len(self.taps):
            raise ValueError(
                f"schedule.tap_windows has {len(self.schedule.tap_windows)} windows for "
                f"{len(self.taps)} taps"
            )
        if len(self.schedule.layer_delays) != n:
            raise ValueError(f"schedule.layer_delays has {len(self.schedule.layer_delays)} for {n}")
        if len(self.host.inputs) != len(self.taps):
            raise ValueError(f"host.inputs has {len(self.host.inputs)} for {len(self.taps)} taps")
        if self.host.file not in self.hashes:
            raise ValueError(f"host.file {self.host.file!r} is not listed in hashes")
        if len(self.input_quantisation.scale) != self.input_shape[2]:
            raise ValueError(
                f"input_quantisation.scale has {len(self.input_quantisation.scale)} values for "
                f"{self.input_shape[2]} input channels"
            )
        self._sizes_follow_the_recipe()
        self._schedule_is_the_compilers()
        self._input_bits_carry_the_input()
        return self

    def _schedule_is_the_compilers(self) -> None:
        """Every field of ``schedule`` follows from the scanlines, the layers and the taps (Lava's
        delay, the netx reset that starts each frame from rest): a changed field would run
        another schedule than the windows and resets were built for."""
        want = Schedule.for_layers(
            self.schedule.num_scanlines, len(self.layers), tuple(t.layer for t in self.taps)
        )
        for name in Schedule.model_fields:
            got, ok = getattr(self.schedule, name), getattr(want, name)
            if got != ok:
                raise ValueError(
                    f"schedule.{name} is {_plain(got)}; the schedule of "
                    f"{self.schedule.num_scanlines} scanlines through {len(self.layers)} layers "
                    f"with taps on layers {[t.layer for t in self.taps]} has {_plain(ok)}"
                )

    def _input_bits_carry_the_input(self) -> None:
        """The first layer receives what the input quantisation sends: ``input_message_bits``
        wide messages (0: binary spikes) that hold ``input_quantisation.clip``."""
        bits, clip = self.input_message_bits, self.input_quantisation.clip
        first = self.layers[0].num_message_bits
        if bits != first:
            raise ValueError(
                f"input_message_bits is {bits}, but layers[0] receives {first}-bit messages"
            )
        most = 1 if bits == 0 else 2**bits - 1
        if clip > most:
            what = "binary spikes" if bits == 0 else f"{bits}-bit messages (at most {most})"
            raise ValueError(
                f"input_message_bits {bits} gives {what}, but input_quantisation.clip is {clip}"
            )

    def _sizes_follow_the_recipe(self) -> None:
        """The input and the scanlines are the recipe's encoding, and one frame's dense input
        stays below ``MAX_FRAME_ELEMENTS`` (sizes are bounded before anything is allocated)."""
        enc = self.recipe.encoding
        want = (*enc.grid.shape, enc.num_channels)
        if tuple(self.input_shape) != want:
            raise ValueError(
                f"input_shape {list(self.input_shape)} is not the recipe's grid x channels "
                f"{list(want)}"
            )
        if self.schedule.num_scanlines != enc.num_scanlines:
            raise ValueError(
                f"schedule.num_scanlines {self.schedule.num_scanlines} is not the recipe's "
                f"{enc.num_scanlines} scanlines"
            )
        elements = self.schedule.num_steps * math.prod(self.input_shape)
        if elements > MAX_FRAME_ELEMENTS:
            raise ValueError(
                f"one frame's input of {self.schedule.num_steps} steps x {list(self.input_shape)} "
                f"= {elements:.3g} values exceeds {MAX_FRAME_ELEMENTS:.3g}"
            )

    def dumps(self) -> str:
        return json.dumps(self.model_dump(mode="json"), indent=2, allow_nan=False) + "\n"


def _plain(value):
    """A tuple field as JSON writes it (a list), for messages."""
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def _complete(model: BaseModel, loc: str) -> BaseModel:
    """A stored recipe is the one the deployment was compiled with, written whole: a field left
    out would silently take its default, so every field must be there, and every number finite."""
    for name in type(model).model_fields:
        where = f"{loc}.{name}" if loc else name
        if name not in model.model_fields_set:
            raise ValueError(f"{where} is missing (a deployment stores its recipe whole)")
        value = getattr(model, name)
        if isinstance(value, BaseModel):
            _complete(value, where)
        items = value if isinstance(value, (list, tuple)) else (value,)
        if any(isinstance(v, float) and not math.isfinite(v) for v in items):
            raise ValueError(f"{where} is {value}, not finite")
    return model


def _field_errors(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors()[:4]:
        loc = ".".join(str(p) for p in err["loc"]) or "manifest"
        parts.append(f"{loc}: {err['msg'].removeprefix('Value error, ')}")
    more = len(exc.errors()) - 4
    return "; ".join(parts) + (f" (and {more} more)" if more > 0 else "")


def parse_manifest(text: str, where: str | Path) -> Manifest:
    """``manifest.json`` text -> :class:`Manifest`; any bad field is a UserError naming it."""
    try:
        doc = safejson.loads(text, str(where))
    except json.JSONDecodeError as exc:
        raise UserError(f"{where}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise UserError(f"{where}: not a snn-deploy deployment manifest (format != {FORMAT!r})")
    if doc.get("format_version") != FORMAT_VERSION:
        raise UserError(
            f"{where}: format_version {doc.get('format_version')!r}, this snn-deploy reads "
            f"{FORMAT_VERSION}"
        )
    try:
        return Manifest.model_validate(doc)
    except ValidationError as exc:
        raise UserError(f"{where}: {_field_errors(exc)}") from None


def read_manifest(root: str | Path) -> Manifest:
    path = Path(root) / MANIFEST
    if not path.is_file():
        raise UserError(f"{path}: missing; {root} is not a complete deployment")
    return parse_manifest(read_text(path, "deployment manifest"), path)


def manifest_input_shape(root: str | Path) -> tuple[int, int, int] | None:
    """The input shape of the deployment in ``root``, if ``root`` holds a valid manifest."""
    if not (Path(root) / MANIFEST).is_file():
        return None
    return read_manifest(root).input_shape


@dataclass(frozen=True)
class Deployment:
    """A validated DEPLOY directory: its manifest and its backbone as the netx reader read it
    (with the manifest's input shape, message bits and reset schedule, integer parameters
    included: the emulator is built from it)."""

    path: Path
    manifest: Manifest
    network: NetxNetwork

    @property
    def backbone(self) -> Path:
        return self.path / "backbone.net"

    @property
    def host(self) -> Path:
        return self.path / self.manifest.host.file

    @property
    def nir(self) -> Path | None:
        return self.path / "backbone.nir" if "backbone.nir" in self.manifest.hashes else None

    @property
    def input_shape(self) -> tuple[int, int, int]:
        return self.manifest.input_shape

    @property
    def input_message_bits(self) -> int:
        return self.manifest.input_message_bits

    @property
    def schedule(self) -> Schedule:
        return self.manifest.schedule

    @property
    def taps(self) -> tuple[Tap, ...]:
        return self.manifest.taps

    @property
    def recipe(self) -> Recipe:
        return self.manifest.recipe

    def emulator(self, device: str = "cpu", mode: str = "dense"):
        """The bit-exact emulator of this backbone, as Lava runs it (the schedule's reset)."""
        return Emulator.from_network(self.network, device=device, mode=mode)

    def quantise(self, payload: np.ndarray) -> np.ndarray:
        """Payload floats (x, y, c) -> the integer graded spikes of the first layer."""
        p = np.asarray(payload, dtype=np.float32).transpose(2, 0, 1)
        q = self.manifest.input_quantisation.quantise(p)
        return np.ascontiguousarray(np.asarray(q).transpose(1, 2, 0)).astype(np.int64)

    def frame_payloads(self, cloud) -> list[np.ndarray | None]:
        """A SpikeCloud -> one (x, y, c) float payload (or None) per time step of the schedule."""
        x, y, c = self.input_shape
        sched = self.schedule
        if cloud.grid_shape != (x, y) or cloud.num_channels != c:
            raise UserError(
                f"the data encode to a {cloud.num_channels}x{cloud.grid_shape} grid, the "
                f"deployment takes {c}x{(x, y)}: use the recipe the deployment was compiled with"
            )
        if cloud.num_scanlines != sched.num_scanlines:
            raise UserError(
                f"the frame has {cloud.num_scanlines} scanlines, the deployment's schedule "
                f"{sched.num_scanlines}"
            )
        steps: list[np.ndarray | None] = [None] * sched.num_steps
        for k in range(cloud.num_scanlines):
            px, py, pc, val = cloud.packet(k)
            if len(val) == 0:
                continue
            dense = np.zeros((x, y, c), dtype=np.float32)
            dense[px, py, pc] = val
            steps[sched.input_step(k)] = dense
        return steps

    def graded_input(self, cloud) -> np.ndarray:
        """A SpikeCloud -> the first layer's integer input spikes (x, y, c, num_steps)."""
        return self.graded_payloads(self.frame_payloads(cloud))

    def graded_payloads(self, payloads, dtype=np.int64) -> np.ndarray:
        """A frame's per-step payloads (``frame_payloads``) -> the first layer's integer input
        spikes (x, y, c, T), zeros for a step without input (the quantiser's clip keeps every
        value far inside int32, so ``dtype`` may be int32, as ``Emulator.run`` and Lava take)."""
        out = np.zeros((*self.input_shape, len(payloads)), dtype=dtype)
        for t, p in enumerate(payloads):
            if p is not None:
                out[..., t] = self.quantise(p)
        return out

    def source_checkpoint(self, override: str | None = None) -> Path:
        """The float checkpoint this deployment was compiled from (for the torch backend):
        ``override`` (a path or a packaged name) or the manifest's name; its sha256 must match."""
        recorded = self.manifest.checkpoint
        name = override or recorded.name
        if not name:
            raise UserError(f"{self.path}/{MANIFEST} names no source checkpoint")
        try:
            path = resolve_checkpoint_path(name)
        except UserError as exc:
            raise UserError(
                f"the deployment's source checkpoint: {exc} (give it with --checkpoint)"
            ) from None
        if sha256_file(path) != recorded.sha256:
            raise UserError(
                f"{path}: not the checkpoint {self.path} was compiled from (sha256 differs from "
                "the manifest's checkpoint.sha256)"
            )
        return path

    def netx_network_kwargs(self, reset: bool = True) -> dict:
        """Keywords for ``lava.lib.dl.netx.hdf5.Network`` (and ``read_netx`` /
        ``Emulator.from_netx`` without ``net_config``) that run this deployment."""
        kw = {
            "net_config": str(self.backbone),
            "input_shape": self.input_shape,
            "input_message_bits": self.input_message_bits,
        }
        if reset:
            kw["reset_interval"] = self.schedule.reset_interval
            kw["reset_offset"] = self.schedule.reset_offset
        return kw


def load_deployment(path: str | Path, check_hashes: bool = True) -> Deployment:
    """Validate and load the DEPLOY directory ``path`` (see the module docstring)."""
    root = Path(path)
    if not root.is_dir():
        raise UserError(f"{root}: not a deployment directory (run snn-deploy compile first)")
    manifest = read_manifest(root)
    for name, digest in manifest.hashes.items():
        fpath = root / name
        if fpath.is_symlink() or not fpath.is_file():
            raise UserError(f"{fpath}: missing (listed in {MANIFEST})")
        if check_hashes and sha256_file(fpath) != digest:
            raise UserError(f"{fpath}: sha256 does not match {MANIFEST}; the file was changed")
    # read once, as Lava runs it (the schedule's reset), with the integer parameters
    network = read_netx(
        root / "backbone.net",
        input_shape=manifest.input_shape,
        input_message_bits=manifest.input_message_bits,
        reset_interval=manifest.schedule.reset_interval,
        reset_offset=manifest.schedule.reset_offset,
        params=True,
    )
    if len(network.layers) != len(manifest.layers):
        raise UserError(
            f"{root / 'backbone.net'}: {len(network.layers)} layers, {MANIFEST} lists "
            f"{len(manifest.layers)}"
        )
    for entry, layer in zip(manifest.layers, network.layers, strict=True):
        _check_layer(root / "backbone.net", entry, layer)
    return Deployment(path=root, manifest=manifest, network=network)


def _check_layer(path: Path, entry: LayerEntry, layer) -> None:
    """``backbone.net``'s layer is the one the manifest describes: what the compiler emits (a
    conv layer of CUBA neurons) with the manifest's geometry, neuron parameters and message
    widths. The hashes show that nobody changed the files by accident; this, that they belong
    together (the runtime builds on the manifest's statement)."""
    where = f"{path}: layer {entry.index}"
    if layer.kind != entry.kind:
        raise UserError(f"{where} is a {layer.kind} layer, {MANIFEST} says {entry.kind}")
    if layer.neuron is None:
        raise UserError(
            f"{where} has {layer.neuron_type} neurons, {MANIFEST} says CUBA (vth, du, dv): "
            "recompile the deployment rather than edit its backbone"
        )
    neuron = layer.neuron
    stated = {
        "shape": (tuple(layer.shape), entry.out_shape),
        "input shape": (tuple(layer.input_shape or ()), entry.in_shape),
        "kernel": (tuple(layer.kernel), entry.kernel),
        "stride": (tuple(layer.stride), entry.stride),
        "padding": (tuple(layer.padding), entry.padding),
        "vth": (int(neuron.vth), entry.vth),
        "du": (_one_value(neuron.du), entry.du),
        "dv": (_one_value(neuron.dv), entry.dv),
        "input message bits": (layer.input_message_bits, entry.num_message_bits),
        "output message bits": (layer.message_bits, entry.output_message_bits),
    }
    for name, (found, said) in stated.items():
        if found != said:
            raise UserError(f"{where} has {name} {_plain(found)}, {MANIFEST} says {_plain(said)}")


def _one_value(values) -> int | list[int]:
    """A per-neuron parameter as one int where every neuron has the same (as the manifest
    stores it), else its distinct values."""
    distinct = np.unique(np.asarray(values))
    return int(distinct[0]) if distinct.size == 1 else [int(v) for v in distinct]
