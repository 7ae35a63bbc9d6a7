"""Score detectors and result files with the devkit rules of ``kitti_ap``.

- ``evaluate_model`` / ``evaluate_checkpoint``: a float (or quantised) torch detector over a
  ``FrameSet``; its LiDAR boxes become the KITTI lines ``snn-deploy run`` writes.
- ``evaluate_results``: a KITTI results directory (``NNNNNN.txt`` per frame) against a tree.
- ``evaluate_deployment``: the deployed integer model, through the emulator backend and the
  host network, frame by frame as ``snn-deploy run`` streams it.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from snn_deploy.errors import UserError
from snn_deploy.evaluation.kitti_ap import (
    Evaluation,
    detections_to_objects,
    evaluate_objects,
    ground_truth_from_frame,
)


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


def score_model(
    model, frames, batch_size: int = 4, device: str = "cpu", score_threshold=None, **options
) -> Evaluation:
    """The ``Evaluation`` of ``model`` on ``frames`` (options: see ``evaluate_objects``)."""
    dets = predict(model, frames, batch_size, device, score_threshold)
    truth = [r.ground_truth for r in frames.records]
    results = [detections_to_objects(d, t.calib) for d, t in zip(dets, truth)]
    return evaluate_objects(truth, results, classes=frames.classes, **options)


def evaluate_model(model, frames, batch_size: int = 4, device: str = "cpu", score_threshold=None):
    """KITTI AP_R40 table of ``model`` on ``frames`` (``{class: {metric: {difficulty: AP}}}``)."""
    return score_model(model, frames, batch_size, device, score_threshold).table("R40")


def evaluate_checkpoint(
    checkpoint: str | os.PathLike,
    data_root: str | os.PathLike,
    split: str = "val",
    device: str = "cpu",
    batch_size: int = 4,
    score_threshold: float | None = None,
    progress: bool = False,
    **options,
) -> Evaluation:
    """A checkpoint (path or ``default``) scored on ``data_root``/``split``."""
    from snn_deploy.models.checkpoint import load_checkpoint
    from snn_deploy.training.data import FrameSet

    ckpt = load_checkpoint(checkpoint, architecture=None)
    frames = FrameSet(data_root, split, ckpt.recipe, augment=False, progress=progress)
    model = ckpt.model.to(device)
    return score_model(model, frames, batch_size, device, score_threshold, **options)


def _truth(ds, fid: str, bev_range=None):
    return ground_truth_from_frame(ds.load(fid), bev_range)


def evaluate_results(
    results_dir: str | os.PathLike,
    data_root: str | os.PathLike,
    split: str = "all",
    **options,
) -> tuple[Evaluation, int, int]:
    """Score the KITTI result files in ``results_dir`` against ``data_root``'s labels.

    As the devkit's offline evaluator, the frames of ``split`` that have a result file are
    scored. Returns the evaluation, the frames scored and the frames of the split.
    """
    from snn_deploy.data.kitti import KittiDataset
    from snn_deploy.data.labels import parse_label_file

    results_dir = Path(results_dir)
    if not results_dir.is_dir():
        raise UserError(f"{results_dir}: results directory not found")
    ds = KittiDataset(data_root, split=split)
    ids = [fid for fid in ds.frame_ids if (results_dir / f"{fid}.txt").is_file()]
    if not ids:
        raise UserError(
            f"{results_dir}: no result file (NNNNNN.txt) for any frame of split '{split}' of "
            f"{data_root}"
        )
    if options.get("region") == "bev-grid":
        raise UserError("--region bev-grid needs a model's grid: use it with CHECKPOINT or DEPLOY")
    truth = [_truth(ds, fid) for fid in ids]
    dets = []
    for fid in ids:
        objs = parse_label_file(results_dir / f"{fid}.txt")
        missing = [i for i, o in enumerate(objs, start=1) if o.score is None]
        if missing:
            raise UserError(
                f"{results_dir / f'{fid}.txt'}:{missing[0]}: result line has no score (16th field)"
            )
        dets.append(objs)
    return evaluate_objects(truth, dets, **options), len(ids), len(ds.frame_ids)


def evaluate_deployment(
    deploy_dir: str | os.PathLike,
    data_root: str | os.PathLike,
    split: str = "val",
    frames: int | None = None,
    device: str = "cpu",
    progress: bool = False,
    **options,
) -> tuple[Evaluation, int]:
    """Run the deployed integer model (emulator backend + host.onnx, the streaming path of
    ``snn-deploy run``) over ``split`` and score its detections; returns (evaluation, frames)."""
    from tqdm import tqdm

    from snn_deploy.data.kitti import KittiDataset
    from snn_deploy.deploy import load_deployment
    from snn_deploy.encoding.config import EncodingConfig
    from snn_deploy.models.decode import DecodeConfig
    from snn_deploy.runtime.backends import get_backend
    from snn_deploy.runtime.run import scanline_period_s, select_frames
    from snn_deploy.runtime.spec import StreamSpec
    from snn_deploy.runtime.stream import HostNetwork, SplitRuntime

    spec = StreamSpec.from_deployment(load_deployment(deploy_dir))
    ds = KittiDataset(data_root, split=split)
    ids = select_frames(ds, frames)
    encoding = EncodingConfig.model_validate(spec.recipe["encoding"])
    decode_config = DecodeConfig.from_recipe(spec.recipe)
    dt, _ = scanline_period_s(ds.sensor, spec.num_scanlines)
    grid = encoding.grid
    bev_range = (tuple(grid.x_range), tuple(grid.y_range))
    truth, dets = [], []
    with get_backend("emulator", spec, device) as bb:
        runtime = SplitRuntime(spec, bb, HostNetwork(spec.host_path), encoding, decode_config, dt)
        for fid in tqdm(ids, desc="eval (emulator)", unit="frame", file=sys.stderr,
                        disable=not progress):  # fmt: skip
            frame = ds.load(fid)
            run = runtime.run_frame(frame, runtime.encode(frame))
            truth.append(ground_truth_from_frame(frame, bev_range))
            dets.append(detections_to_objects(run.detections, frame.calib))
    classes = list(spec.recipe["model"]["classes"])
    return evaluate_objects(truth, dets, classes=classes, **options), len(ids)
