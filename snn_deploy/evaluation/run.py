"""Run a detector over a split and score it: frames -> SpikeClouds -> model -> boxes -> AP."""

from __future__ import annotations

import os

from snn_deploy.evaluation.kitti_ap import evaluate, ground_truth_from_frame


def predict(model, frames, batch_size: int = 4, device: str = "cpu", score_threshold=None):
    """Detections (one list per frame) of ``model`` over a ``FrameSet`` (no augmentation)."""
    import torch

    from snn_deploy.encoding.spikecloud import spikeclouds_to_dense_tensor

    was_training = model.training
    model.eval()
    detections = []
    try:
        with torch.no_grad():
            for start in range(0, len(frames), batch_size):
                clouds = [
                    frames.sample(i)[0] for i in range(start, min(start + batch_size, len(frames)))
                ]
                x = spikeclouds_to_dense_tensor(clouds, device=device)
                detections += model.decode(model(x), score_threshold)
    finally:
        model.train(was_training)
    return detections


def evaluate_model(model, frames, batch_size: int = 4, device: str = "cpu", score_threshold=None):
    """KITTI AP dict of ``model`` on ``frames`` (see ``kitti_ap.evaluate``)."""
    dets = predict(model, frames, batch_size, device, score_threshold)
    gts = [ground_truth_from_frame(r.frame, frames.bev_range) for r in frames.records]
    return evaluate(gts, dets, classes=frames.classes)


def evaluate_checkpoint(
    checkpoint: str | os.PathLike,
    data_root: str | os.PathLike,
    split: str = "val",
    device: str = "cpu",
    batch_size: int = 4,
    score_threshold: float | None = None,
    progress: bool = False,
):
    """Load a checkpoint (path or ``default``) and return its AP dict on ``data_root``/``split``."""
    from snn_deploy.dataset import FrameSet
    from snn_deploy.models.checkpoint import load_checkpoint

    ckpt = load_checkpoint(checkpoint, architecture=None)
    frames = FrameSet(data_root, split, ckpt.recipe, augment=False, progress=progress)
    model = ckpt.model.to(device)
    return evaluate_model(model, frames, batch_size, device, score_threshold)
