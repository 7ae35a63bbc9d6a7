"""Head outputs -> 3D boxes, in numpy (no torch needed, so a runtime can decode onnxruntime output).

The host network (bridge + neck + head) returns six tensors, always in this order and under these
names (``HEAD_OUTPUTS``; the ONNX exporter names the graph outputs after them). All are raw
(pre-activation) values on the head grid of ``H x W`` cells, H along LiDAR x and W along y, each
cell ``cell_x x cell_y`` metres (the grid cell times the fine tap's stride)::

    heatmap [B, K, H, W]  class-centre logits (K = len(classes)); sigmoid -> centre probability
    offset  [B, 2, H, W]  sub-cell centre offset (dx, dy) in cells, in [0, 1) when trained
    z       [B, 1, H, W]  box centre height z in metres (LiDAR frame)
    dims    [B, 3, H, W]  log of (l, w, h) in metres
    rot     [B, 2, H, W]  (sin yaw, cos yaw)
    iou     [B, 1, H, W]  IoU-branch logit; sigmoid -> predicted 3D IoU of the box with its object

Decoding: ``p = sigmoid(heatmap)``; keep the local maxima of a ``nms_kernel`` max-pool (CenterNet's
max-pool NMS, per class); take the ``top_k`` of them over class x position (CenterPoint's rule:
two classes peaking at one cell are two detections on one box, each scored on its own, as KITTI
evaluates classes apart; docs/model.md); the box at cell (i, j) is::

    x = x_min + (i + offset_x) * cell_x      y = y_min + (j + offset_y) * cell_y
    (l, w, h) = exp(dims)                   yaw = atan2(sin, cos)

and its score is the IoU-rectified ``p^(1 - iou_alpha) * sigmoid(iou)^iou_alpha``. Boxes are
``[x, y, z, l, w, h, yaw]`` in the LiDAR frame (z at the box centre), as
``Object3D.to_lidar_box`` writes them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from snn_deploy.models.backbone import cumulative_strides
from snn_deploy.recipe import HeadConfig, Recipe, load_recipe

_HEAD = HeadConfig.model_fields

HEAD_OUTPUTS: tuple[str, ...] = ("heatmap", "offset", "z", "dims", "rot", "iou")
"""Names and order of the host network's outputs."""

REGRESSION_CHANNELS: dict[str, int] = {"offset": 2, "z": 1, "dims": 3, "rot": 2, "iou": 1}
"""Channels of each non-heatmap head output."""


@dataclass(frozen=True)
class Detection:
    """One detected object: class name, score in [0, 1], box ``[x, y, z, l, w, h, yaw]``."""

    cls: str
    score: float
    box: np.ndarray

    def __post_init__(self) -> None:
        box = np.asarray(self.box, dtype=np.float64).reshape(-1)
        if box.shape != (7,):
            raise ValueError(f"Detection box needs 7 values [x,y,z,l,w,h,yaw], got {box.shape}")
        if not np.all(np.isfinite(box)):
            raise ValueError(f"Detection box is not finite: {box}")
        object.__setattr__(self, "box", box)
        object.__setattr__(self, "score", float(self.score))


@dataclass(frozen=True)
class DecodeConfig:
    """Where the head grid lies and how to pick boxes from it.

    ``x_min``, ``y_min``: LiDAR coordinates of the grid corner (metres); ``cell_x``, ``cell_y``:
    head cell size (grid cell x fine-tap stride).
    """

    classes: tuple[str, ...]
    x_min: float
    y_min: float
    cell_x: float
    cell_y: float
    top_k: int = _HEAD["top_k"].default  # the defaults are the recipe's (HeadConfig)
    score_threshold: float = _HEAD["score_threshold"].default
    nms_kernel: int = _HEAD["nms_kernel"].default
    iou_alpha: float = _HEAD["iou_alpha"].default

    def __post_init__(self) -> None:
        if not self.classes:
            raise ValueError("DecodeConfig needs at least one class")
        if self.cell_x <= 0 or self.cell_y <= 0:
            raise ValueError(f"head cell size must be positive: {self.cell_x} x {self.cell_y}")
        if self.nms_kernel < 1 or self.nms_kernel % 2 == 0:
            raise ValueError(f"nms_kernel must be odd and positive, got {self.nms_kernel}")
        object.__setattr__(self, "classes", tuple(self.classes))

    @classmethod
    def from_recipe(cls, recipe: Recipe | dict, score_threshold: float | None = None):
        """From a ``Recipe`` or its primitive dict (as stored in a checkpoint); the head's
        ``score_threshold`` replaced by ``score_threshold`` where given."""
        typed = load_recipe(recipe)
        grid, model = typed.encoding.grid, typed.model
        stride = cumulative_strides(model.num_blocks)[model.num_blocks - 2]
        head = model.head
        threshold = head.score_threshold if score_threshold is None else float(score_threshold)
        return cls(
            classes=tuple(model.classes),
            x_min=float(grid.x_range[0]),
            y_min=float(grid.y_range[0]),
            cell_x=float(grid.dx) * stride,
            cell_y=float(grid.dy) * stride,
            top_k=head.top_k,
            score_threshold=threshold,
            nms_kernel=head.nms_kernel,
            iou_alpha=head.iou_alpha,
        )


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # overflow-free logistic


def max_pool_keep(p: np.ndarray, kernel: int) -> np.ndarray:
    """Mask of cells that equal the max of their ``kernel x kernel`` neighbourhood (last 2 axes)."""
    if kernel == 1:
        return np.ones(p.shape, dtype=bool)
    r = kernel // 2
    pad = [(0, 0)] * (p.ndim - 2) + [(r, r), (r, r)]
    padded = np.pad(p, pad, mode="constant", constant_values=-np.inf)
    windows = np.lib.stride_tricks.sliding_window_view(padded, (kernel, kernel), axis=(-2, -1))
    return p == windows.max(axis=(-2, -1))


def _as_named(outputs: Mapping[str, Any] | Sequence[Any]) -> dict[str, np.ndarray]:
    if isinstance(outputs, Mapping):
        missing = [n for n in HEAD_OUTPUTS if n not in outputs]
        if missing:
            raise ValueError(f"head outputs lack {missing}; expected {list(HEAD_OUTPUTS)}")
        items = [(n, outputs[n]) for n in HEAD_OUTPUTS]
    else:
        if len(outputs) != len(HEAD_OUTPUTS):
            raise ValueError(
                f"expected {len(HEAD_OUTPUTS)} head outputs {list(HEAD_OUTPUTS)}, got "
                f"{len(outputs)}"
            )
        items = list(zip(HEAD_OUTPUTS, outputs, strict=True))
    named = {}
    for name, value in items:
        if hasattr(value, "detach"):  # a torch tensor
            value = value.detach().cpu().numpy()
        named[name] = np.asarray(value, dtype=np.float32)
    return named


def decode_head_outputs(
    outputs: Mapping[str, Any] | Sequence[Any],
    config: DecodeConfig | Any,
    score_threshold: float | None = None,
) -> list[list[Detection]]:
    """Decode raw head outputs (dict by name or tuple in ``HEAD_OUTPUTS`` order, numpy or torch)
    into one list of ``Detection`` per batch element, best score first.

    ``config`` is a ``DecodeConfig`` or a recipe (object or dict); ``score_threshold`` overrides
    the config's.
    """
    if not isinstance(config, DecodeConfig):
        config = DecodeConfig.from_recipe(config)
    thr = config.score_threshold if score_threshold is None else float(score_threshold)
    o = _as_named(outputs)
    heat = o["heatmap"]
    if heat.ndim != 4 or heat.shape[1] != len(config.classes):
        raise ValueError(
            f"heatmap must be [B, {len(config.classes)}, H, W] for classes "
            f"{list(config.classes)}, got {heat.shape}"
        )
    b, k, h, w = heat.shape
    for name, ch in REGRESSION_CHANNELS.items():
        if o[name].shape != (b, ch, h, w):
            raise ValueError(f"head output {name} must be {(b, ch, h, w)}, got {o[name].shape}")
    prob = sigmoid(heat)
    peaks = np.where(max_pool_keep(prob, config.nms_kernel), prob, 0.0)
    results: list[list[Detection]] = []
    for bi in range(b):
        flat = peaks[bi].reshape(-1)
        n = min(config.top_k, flat.size)
        # stable order on ties: sort by (-score, index)
        idx = np.argsort(-flat, kind="stable")[:n]
        idx = idx[flat[idx] > 0]
        cls_i, rem = np.divmod(idx, h * w)
        xi, yi = np.divmod(rem, w)
        p = flat[idx].astype(np.float64)
        iou = sigmoid(o["iou"][bi, 0, xi, yi]).astype(np.float64)
        score = p ** (1.0 - config.iou_alpha) * np.clip(iou, 0.0, 1.0) ** config.iou_alpha
        x = config.x_min + (xi + o["offset"][bi, 0, xi, yi]) * config.cell_x
        y = config.y_min + (yi + o["offset"][bi, 1, xi, yi]) * config.cell_y
        z = o["z"][bi, 0, xi, yi]
        dims = np.exp(np.clip(o["dims"][bi][:, xi, yi], -5.0, 5.0))
        yaw = np.arctan2(o["rot"][bi, 0, xi, yi], o["rot"][bi, 1, xi, yi])
        boxes = np.stack([x, y, z, dims[0], dims[1], dims[2], yaw], axis=1).astype(np.float64)
        order = np.argsort(-score, kind="stable")
        dets = [
            Detection(config.classes[int(cls_i[j])], float(score[j]), boxes[j])
            for j in order
            if score[j] >= thr and np.all(np.isfinite(boxes[j]))
        ]
        results.append(dets)
    return results
