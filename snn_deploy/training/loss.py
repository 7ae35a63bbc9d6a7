"""L_SC (paper Eq. 5): ``cls * L_cls + iou * L_iou + bbox * L_bbox + lambda_reg * L_reg`` (+ an
IoU regression term ``iou_reg * L_iou_reg``, as PillarNet's loss).

- ``L_cls``: CenterNet's penalty-reduced focal loss on the sigmoid heatmap (alpha 2, beta 4),
  normalised by the number of objects.
- ``L_bbox``: L1 between the head outputs at each object's centre cell and its targets
  (offset, z, log l/w/h, sin/cos yaw), summed over the 8 values, averaged over objects. The yaw
  term is the smaller of the L1 to (sin, cos) and to (-sin, -cos): a box is the same box turned
  by pi, and a nearly symmetric object (a car seen as points) does not show its front, so
  regressing one direction would average the two into a random angle.
- ``L_iou``: the IoU branch, binary cross-entropy of its logit against the rotated 3D IoU
  (shapely, no gradient) between the decoded box and the object.
- ``L_iou_reg``: ``1 - IoU`` of the decoded box with the object, differentiable, computed in the
  object's frame with both boxes aligned to its heading: an axis-aligned approximation that
  leaves the yaw error to the sin/cos L1 term.
- ``L_reg``: activity regulariser, the mean over spiking layers of their mean spike rate.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from snn_deploy.evaluation.iou import paired_iou_3d


def focal_heatmap_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """CenterNet focal loss: positives where ``target == 1``, negatives down-weighted near them."""
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    pos = target.eq(1).float()
    neg_weight = (1 - target).pow(4)
    pos_loss = (torch.log(p) * (1 - p).pow(2) * pos).sum()
    neg_loss = (torch.log(1 - p) * p.pow(2) * neg_weight * (1 - pos)).sum()
    return -(pos_loss + neg_loss) / pos.sum().clamp(min=1.0)


def gather_cells(x: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``x`` [B, C, H, W] at flat cell indices ``index`` [B, M] -> [B, M, C]."""
    b, c = x.shape[:2]
    flat = x.reshape(b, c, -1)
    return flat.gather(2, index.unsqueeze(1).expand(b, c, index.shape[1])).transpose(1, 2)


def decode_boxes(
    reg_pred: torch.Tensor, index: torch.Tensor, width: int, grid: tuple[float, float, float, float]
) -> torch.Tensor:
    """Boxes [.., 7] from gathered predictions [.., 8] (offset, z, log dims, sin, cos)."""
    x_min, y_min, cell_x, cell_y = grid
    i = torch.div(index, width, rounding_mode="floor").to(reg_pred.dtype)
    j = (index % width).to(reg_pred.dtype)
    x = x_min + (i + reg_pred[..., 0]) * cell_x
    y = y_min + (j + reg_pred[..., 1]) * cell_y
    dims = reg_pred[..., 3:6].clamp(-5, 5).exp()
    yaw = torch.atan2(reg_pred[..., 6], reg_pred[..., 7]).detach()  # atan2 grad NaN at (0,0)
    return torch.cat([x[..., None], y[..., None], reg_pred[..., 2:3], dims, yaw[..., None]], -1)


def aligned_iou_3d(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """IoU of boxes [N, 7] taking both as aligned with the ground truth's heading (see module)."""
    c, s = torch.cos(gt[:, 6]), torch.sin(gt[:, 6])
    dx, dy = pred[:, 0] - gt[:, 0], pred[:, 1] - gt[:, 1]
    rel = torch.stack([c * dx + s * dy, -s * dx + c * dy, pred[:, 2] - gt[:, 2]], dim=1)
    half_p, half_g = pred[:, 3:6] / 2, gt[:, 3:6] / 2
    lo = torch.maximum(rel - half_p, -half_g)
    hi = torch.minimum(rel + half_p, half_g)
    inter = (hi - lo).clamp(min=0).prod(dim=1)
    union = pred[:, 3:6].prod(dim=1) + gt[:, 3:6].prod(dim=1) - inter
    return inter / union.clamp(min=1e-6)


class SpikeCloudLoss(torch.nn.Module):
    """L_SC with the weights of ``TrainConfig`` (``loss_weights``, ``lambda_reg``)."""

    def __init__(
        self,
        weights,
        lambda_reg: float,
        grid: tuple[float, float, float, float],
    ) -> None:
        super().__init__()
        self.weights = weights
        self.lambda_reg = float(lambda_reg)
        self.grid = grid  # x_min, y_min, cell_x, cell_y of the head grid

    def forward(
        self,
        outputs: dict[str, torch.Tensor],
        targets: dict[str, torch.Tensor],
        spikes: list[torch.Tensor],
    ) -> tuple[torch.Tensor, dict[str, float]]:
        w = self.weights
        heat = outputs["heatmap"]
        width = heat.shape[-1]
        l_cls = focal_heatmap_loss(heat, targets["heatmap"])
        index, mask = targets["index"], targets["mask"]
        reg_pred = torch.cat(
            [gather_cells(outputs[n], index) for n in ("offset", "z", "dims", "rot")], dim=2
        )
        num = mask.sum().clamp(min=1).to(reg_pred.dtype)
        l1 = F.l1_loss(reg_pred, targets["reg"], reduction="none")
        # yaw and yaw + pi give the same box: take the closer of (sin, cos) and its negation
        rot_flipped = F.l1_loss(reg_pred[..., 6:8], -targets["reg"][..., 6:8], reduction="none")
        rot = torch.minimum(l1[..., 6:8].sum(-1), rot_flipped.sum(-1))
        per_object = l1[..., :6].sum(-1) + rot
        l_bbox = (per_object * mask.to(reg_pred.dtype)).sum() / num
        zero = heat.new_zeros(())
        l_iou = l_iou_reg = zero
        if bool(mask.any()):
            pred_box = decode_boxes(reg_pred[mask], index[mask], width, self.grid)
            gt_box = targets["box"][mask]
            iou_target = paired_iou_3d(
                pred_box.detach().cpu().double().numpy(), gt_box.detach().cpu().double().numpy()
            )
            iou_target = torch.as_tensor(iou_target.astype(np.float32), device=heat.device)
            iou_logit = gather_cells(outputs["iou"], index)[..., 0][mask]
            l_iou = F.binary_cross_entropy_with_logits(iou_logit, iou_target)
            l_iou_reg = (1 - aligned_iou_3d(pred_box, gt_box)).mean()
        l_reg = torch.stack([s.mean() for s in spikes]).mean() if spikes else zero
        total = (
            w.cls * l_cls
            + w.bbox * l_bbox
            + w.iou * l_iou
            + w.iou_reg * l_iou_reg
            + self.lambda_reg * l_reg
        )
        parts = {
            "cls": float(l_cls.detach()),
            "bbox": float(l_bbox.detach()),
            "iou": float(l_iou.detach()),
            "iou_reg": float(l_iou_reg.detach()),
            "reg": float(l_reg.detach()),
        }
        return total, parts
