"""Recipes: one YAML file fixes the encoding, the model and the training of a detector.

```
name: synthetic-tiny
encoding: {...}   # snn_deploy.encoding.config.EncodingConfig (grid, encoding, mode, dz)
model: {...}      # snn_deploy.models.config.ModelConfig (N, channels, neck, head, classes)
train: {...}      # TrainConfig below (epochs, batch size, AdamW, loss weights, augmentation)
```

Every section is a pydantic model with ``extra="forbid"``: an unknown key or a value of the wrong
type is a ``UserError`` naming the key's path (e.g. ``train.loss_weights.clss``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from snn_deploy.encoding.config import EncodingConfig
from snn_deploy.errors import UserError
from snn_deploy.models.config import ModelConfig


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class LossWeights(_Strict):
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


class AugmentConfig(_Strict):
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


class TrainConfig(_Strict):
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


class Recipe(_Strict):
    """A whole recipe (see the module docstring)."""

    name: str = "unnamed"
    description: str = ""
    encoding: EncodingConfig = Field(default_factory=EncodingConfig)
    model: ModelConfig = Field(default_factory=ModelConfig)
    train: TrainConfig = Field(default_factory=TrainConfig)

    def to_dict(self) -> dict[str, Any]:
        """Primitives only (lists, dicts, str, numbers, bools, None): what a checkpoint stores."""
        return self.model_dump(mode="json")


def _format_errors(exc: ValidationError, source: str) -> str:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
        if err["type"] == "extra_forbidden":
            parts.append(f"unknown key '{loc}'")
        else:
            parts.append(f"'{loc}': {err['msg']} (got {err.get('input')!r})")
    return f"{source}: invalid recipe: " + "; ".join(parts)


def load_recipe(path_or_dict: str | os.PathLike | dict | Recipe) -> Recipe:
    """A validated ``Recipe`` from a YAML file, a dict (e.g. a checkpoint's) or a ``Recipe``."""
    if isinstance(path_or_dict, Recipe):
        return path_or_dict
    if isinstance(path_or_dict, dict):
        data, source = path_or_dict, "recipe"
    else:
        import yaml

        path = Path(path_or_dict)
        from snn_deploy.fsutil import read_text

        text = read_text(path, "recipe")
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise UserError(f"{path}: recipe is not valid YAML ({exc})") from exc
        source = str(path)
        if data is None:
            data = {}
    if not isinstance(data, dict):
        raise UserError(f"{source}: a recipe must be a mapping, got {type(data).__name__}")
    try:
        return Recipe.model_validate(data)
    except ValidationError as exc:
        raise UserError(_format_errors(exc, source)) from None
