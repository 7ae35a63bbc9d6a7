"""Recipes: one YAML file fixes the encoding, the model and the training of a detector.

```
name: synthetic-tiny
encoding: {...}   # snn_deploy.encoding.config.EncodingConfig (grid, encoding, mode, dz)
model: {...}      # ModelConfig below (N, channels, neck, head, classes)
train: {...}      # TrainConfig below (epochs, batch size, AdamW, loss weights, augmentation)
```

Every section is a pydantic model with ``extra="forbid"``: an unknown key or a value of the wrong
type is a ``UserError`` naming the key's path (e.g. ``train.loss_weights.clss``). A recipe is
the schema of a checkpoint: models, training, the compiler and the runtime all read it here.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from snn_deploy.encoding.config import EncodingConfig
from snn_deploy.errors import UserError
from snn_deploy.fsutil import read_text
from snn_deploy.safeyaml import safe_load


class StrictModel(BaseModel):
    """The base of every typed file section read here and in ``cost.paper``: frozen, and an
    unknown key is an error."""

    model_config = ConfigDict(extra="forbid", frozen=True)


# ---- model: ---------------------------------------------------------------------------------
# The ``model:`` section of a recipe (pydantic, unknown keys rejected).
#
# A recipe's model section fixes everything needed to rebuild the network from a state dict::
#
#     model:
#       architecture: spikecloudnet   # or dense-reference (full-scan BEV CNN, same neck and head)
#       num_blocks: 5                 # N of SCNet_C^N
#       channels: 128                 # C: one int for every block, or a list of N ints
#       neck: f2                      # none | f1 | f2
#       neck_channels: 64
#       classes: [Car, Pedestrian, Cyclist]
#       plif: {init_decay: 0.5, threshold: 1.0, surrogate_alpha: 2.0}
#       head: {channels: 64, top_k: 100, score_threshold: 0.1, ...}


class PLIFConfig(StrictModel):
    """PLIF settings shared by all backbone blocks (Eq. 2-4)."""

    init_decay: float = Field(0.5, gt=0.0, lt=1.0)
    threshold: float = Field(1.0, gt=0.0)
    surrogate_alpha: float = Field(2.0, gt=0.0)


class HeadConfig(StrictModel):
    """Center head (CenterPoint / PillarNet style) and its decoding.

    ``score = heatmap^(1 - iou_alpha) * iou^iou_alpha`` (IoU-rectified score, CenterPoint++).
    Heatmap targets are Gaussians of radius ``max(min_radius, r)`` where r is CenterNet's radius
    for ``gaussian_overlap`` between the object box and a shifted copy, in head cells.
    """

    channels: int = Field(64, ge=1)
    top_k: int = Field(100, ge=1)
    score_threshold: float = Field(0.1, ge=0.0, le=1.0)
    display_score_threshold: float = Field(0.3, ge=0.0, le=1.0)  # BEV pictures only
    nms_kernel: int = Field(3, ge=1)
    iou_alpha: float = Field(0.5, ge=0.0, le=1.0)
    gaussian_overlap: float = Field(0.1, gt=0.0, lt=1.0)
    min_radius: int = Field(2, ge=0)

    @field_validator("nms_kernel")
    @classmethod
    def _odd_kernel(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError("nms_kernel must be odd")
        return v


class ModelConfig(StrictModel):
    """Architecture of SpikeCloudNet (or of its dense full-scan reference)."""

    architecture: Literal["spikecloudnet", "dense-reference"] = "spikecloudnet"
    num_blocks: int = Field(5, ge=2, le=12)
    channels: int | list[int] = 128
    neck: Literal["none", "f1", "f2"] = "f2"
    neck_channels: int = Field(64, ge=1)
    classes: list[str] = Field(default_factory=lambda: ["Car", "Pedestrian", "Cyclist"])
    plif: PLIFConfig = Field(default_factory=PLIFConfig)
    head: HeadConfig = Field(default_factory=HeadConfig)

    @model_validator(mode="after")
    def _check(self) -> ModelConfig:
        if isinstance(self.channels, list):
            if len(self.channels) != self.num_blocks:
                raise ValueError(
                    f"channels lists {len(self.channels)} values but num_blocks is "
                    f"{self.num_blocks}"
                )
            if min(self.channels) < 1:
                raise ValueError("channels must be positive")
        elif self.channels < 1:
            raise ValueError("channels must be positive")
        if not self.classes:
            raise ValueError("classes must name at least one class")
        if len(set(self.classes)) != len(self.classes):
            raise ValueError(f"classes has duplicates: {self.classes}")
        return self

    @property
    def block_channels(self) -> list[int]:
        """Output channels of each of the N backbone blocks."""
        if isinstance(self.channels, list):
            return list(self.channels)
        return [self.channels] * self.num_blocks


# ---- train: ---------------------------------------------------------------------------------
class LossWeights(StrictModel):
    """The lambdas of L_SC (Eq. 5) except lambda_reg (``TrainConfig.lambda_reg``).

    ``cls``: focal heatmap loss; ``bbox``: L1 on offset, z, log dims, sin/cos yaw; ``iou``: the
    IoU branch (BCE of the predicted IoU against the rotated 3D IoU of the decoded box);
    ``iou_reg``: IoU loss ``1 - IoU`` on the boxes themselves, with the IoU computed in the
    object's own frame (yaw difference ignored, it is left to the sin/cos L1 term).
    """

    cls: float = Field(1.0, ge=0.0)
    bbox: float = Field(1.0, ge=0.0)
    iou: float = Field(1.0, ge=0.0)
    iou_reg: float = Field(1.0, ge=0.0)


class AugmentConfig(StrictModel):
    """Global augmentation of points and boxes, drawn per frame and epoch before encoding.

    ``flip_y``: mirror y -> -y with probability 0.5; ``rotation``: yaw about z uniform in
    [-rotation, rotation] radians; ``scaling``: scale factor uniform in [lo, hi].
    """

    flip_y: bool = True
    rotation: float = Field(0.3927, ge=0.0, le=3.1416)
    scaling: tuple[float, float] = (0.95, 1.05)

    @model_validator(mode="after")
    def _check(self) -> AugmentConfig:
        lo, hi = self.scaling
        if not 0 < lo <= hi:
            raise ValueError(f"scaling must satisfy 0 < lo <= hi, got {self.scaling}")
        return self


class TrainConfig(StrictModel):
    """Optimisation: AdamW with a one-cycle (warm-up, cosine) learning-rate schedule."""

    epochs: int = Field(20, ge=1)
    batch_size: int = Field(4, ge=1)
    lr: float = Field(2e-3, gt=0.0)
    weight_decay: float = Field(0.01, ge=0.0)
    warmup_fraction: float = Field(0.1, ge=0.0, lt=1.0)
    grad_clip: float = Field(10.0, gt=0.0)
    lambda_reg: float = Field(0.0, ge=0.0)
    loss_weights: LossWeights = Field(default_factory=LossWeights)
    augmentation: AugmentConfig = Field(default_factory=AugmentConfig)
    seed: int = 0
    num_frames: int | None = Field(None, ge=1)
    train_split: str = "train"
    val_split: str = "val"


class Recipe(StrictModel):
    """A whole recipe (see the module docstring)."""

    name: str = "unnamed"
    description: str = ""
    encoding: EncodingConfig = Field(default_factory=EncodingConfig)
    model: ModelConfig = Field(default_factory=ModelConfig)
    train: TrainConfig = Field(default_factory=TrainConfig)

    def to_dict(self) -> dict[str, Any]:
        """Primitives only (lists, dicts, str, numbers, bools, None): what a checkpoint stores."""
        return self.model_dump(mode="json")

    def with_architecture(self, architecture: str) -> Recipe:
        """The same recipe with ``model.architecture`` replaced (the dense full-scan reference
        of a SpikeCloudNet recipe: same grid, channels, neck and head)."""
        known = get_args(ModelConfig.model_fields["architecture"].annotation)
        if architecture not in known:
            raise ValueError(f"architecture {architecture!r} is none of {known}")
        model = self.model.model_copy(update={"architecture": architecture})
        return self.model_copy(update={"model": model})


def typed_recipe(recipe: Any, who: str) -> Recipe:
    """``recipe`` itself, which must be a ``Recipe``: the models, the decoder and the runtime
    take the recipe read once (``load_recipe``, or a deployment's manifest), never a path or
    dict to validate again."""
    if not isinstance(recipe, Recipe):
        raise TypeError(
            f"{who} takes a snn_deploy.recipe.Recipe, got {type(recipe).__name__} (read a file or "
            "dict once with load_recipe)"
        )
    return recipe


def validation_message(exc: ValidationError, source: str, what: str = "recipe") -> str:
    """One line naming every invalid field of ``source`` by its dotted path."""
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
        if err["type"] == "extra_forbidden":
            parts.append(f"unknown key '{loc}'")
        else:
            parts.append(f"'{loc}': {err['msg']} (got {err.get('input')!r})")
    return f"{source}: invalid {what}: " + "; ".join(parts)


def packaged_recipes() -> list[str]:
    """Names of the recipes shipped inside the package (``snn_deploy/assets/recipes``; the
    checkout's top-level ``recipes/`` is the same folder)."""
    from importlib import resources

    folder = resources.files("snn_deploy") / "assets" / "recipes"
    return sorted(
        f.name.removesuffix(".yaml") for f in folder.iterdir() if f.name.endswith(".yaml")
    )


def packaged_recipe(name: str) -> Path:
    """The path of the packaged recipe ``name`` (e.g. ``edge``)."""
    from importlib import resources

    path = Path(str(resources.files("snn_deploy") / "assets" / "recipes" / f"{name}.yaml"))
    if not path.is_file():
        raise UserError(f"no packaged recipe {name!r} (packaged: {', '.join(packaged_recipes())})")
    return path


def read_recipe_file(path_or_name: str | os.PathLike) -> tuple[dict, str]:
    """The one reading of a recipe YAML file (or a packaged recipe's name, ``edge``): its
    top-level mapping (empty for an empty file) and the path it came from, unvalidated."""
    import yaml

    path = Path(path_or_name)
    if not path.exists() and str(path_or_name) in packaged_recipes():
        path = packaged_recipe(str(path_or_name))
    text = read_text(path, "recipe")
    try:
        data = safe_load(text, str(path))
    except yaml.YAMLError as exc:
        raise UserError(f"{path}: recipe is not valid YAML ({exc})") from exc
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise UserError(f"{path}: a recipe must be a mapping, got {type(data).__name__}")
    return data, str(path)


def load_recipe(path_or_dict: str | os.PathLike | dict | Recipe) -> Recipe:
    """A validated ``Recipe`` from a YAML file, a packaged recipe's name (``edge``), a dict (e.g.
    a checkpoint's) or a ``Recipe``."""
    if isinstance(path_or_dict, Recipe):
        return path_or_dict
    if isinstance(path_or_dict, dict):
        data, source = path_or_dict, "recipe"
    else:
        data, source = read_recipe_file(path_or_dict)
    try:
        return Recipe.model_validate(data)
    except ValidationError as exc:
        raise UserError(validation_message(exc, source)) from None


def load_encoding_config(
    recipe: str | os.PathLike | None = None,
    overrides: dict | None = None,
    sensor_meta: dict | None = None,
) -> EncodingConfig:
    """The ``encoding:`` section of a recipe YAML (other sections are not read), or the paper's
    default without a recipe; ``overrides`` (e.g. ``{"mode": "sensor"}``) replace its fields and
    ``sensor_meta`` (``sensor.json``) fills ``sensor_scanlines`` when sensor mode leaves it out.
    Bad YAML or fields raise UserError naming the file and field."""
    data: dict = {}
    where = "default encoding"
    if recipe is not None:
        doc, where = read_recipe_file(recipe)
        if "encoding" not in doc:
            raise UserError(f"{where}: recipe has no top-level 'encoding:' section")
        if not isinstance(doc["encoding"], dict):
            raise UserError(f"{where}: 'encoding:' must be a mapping of EncodingConfig fields")
        data = dict(doc["encoding"])
    data.update({k: v for k, v in (overrides or {}).items() if v is not None})
    if (
        data.get("mode") == "sensor"
        and data.get("sensor_scanlines") is None
        and sensor_meta
        and "num_scanlines" in sensor_meta
    ):
        data["sensor_scanlines"] = int(sensor_meta["num_scanlines"])
    try:
        return EncodingConfig.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(
            f"encoding.{'.'.join(str(p) for p in err['loc']) or '(root)'}: {err['msg']}"
            for err in exc.errors()
        )
        raise UserError(f"{where}: {problems}") from exc
