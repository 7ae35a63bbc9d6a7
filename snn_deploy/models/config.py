"""The ``model:`` section of a recipe (pydantic, unknown keys rejected).

A recipe's model section fixes everything needed to rebuild the network from a state dict::

    model:
      architecture: spikecloudnet   # or dense-reference (full-scan BEV CNN, same neck and head)
      num_blocks: 5                 # N of SCNet_C^N
      channels: 128                 # C: one int for every block, or a list of N ints
      neck: f2                      # none | f1 | f2
      neck_channels: 64
      classes: [Car, Pedestrian, Cyclist]
      plif: {init_decay: 0.5, threshold: 1.0, surrogate_alpha: 2.0}
      head: {channels: 64, top_k: 100, score_threshold: 0.1, ...}
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PLIFConfig(_Strict):
    """PLIF settings shared by all backbone blocks (Eq. 2-4)."""

    init_decay: float = Field(0.5, gt=0.0, lt=1.0)
    threshold: float = Field(1.0, gt=0.0)
    surrogate_alpha: float = Field(2.0, gt=0.0)


class HeadConfig(_Strict):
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


class ModelConfig(_Strict):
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
