"""Scoring a deployment: the deployed integer model through the emulator backend and the host
network, frame by frame as ``snn-deploy run`` streams it, scored by the KITTI devkit's rules."""

from __future__ import annotations

import os
import sys

from snn_deploy.evaluation.kitti_ap import (
    Evaluation,
    detections_to_objects,
    evaluate_objects,
    ground_truth_from_frame,
)
from snn_deploy.runtime.session import open_deployment
from snn_deploy.runtime.stream import SplitRuntime


def evaluate_deployment(
    deploy_dir: str | os.PathLike,
    data_root: str | os.PathLike,
    split: str = "val",
    frames: int | None = None,
    device: str = "cpu",
    progress: bool = False,
    score_threshold: float | None = None,
    **options,
) -> tuple[Evaluation, int]:
    """Run the deployed integer model (emulator backend + host.onnx, the streaming path of
    ``snn-deploy run``) over ``split`` and score its detections; returns (evaluation, frames).

    ``score_threshold`` replaces the recipe's decoder threshold (``head.score_threshold``)."""
    from tqdm import tqdm

    session = open_deployment(deploy_dir, data_root, split=split, device=device,
                              score_threshold=score_threshold)  # fmt: skip
    dep = session.deployment
    ids = session.frame_ids(frames)
    dt, _ = session.scanline_period
    grid = session.encoding.grid
    bev_range = (tuple(grid.x_range), tuple(grid.y_range))
    truth, dets = [], []
    with session.backend("emulator", whole_frame=True) as bb:  # no per-scanline timing here
        runtime = SplitRuntime(dep, bb, session.host, session.encoding, session.decode, dt)
        for fid in tqdm(ids, desc="eval (emulator)", unit="frame", file=sys.stderr,
                        disable=not progress):  # fmt: skip
            frame = session.dataset.load(fid)
            run = runtime.run_frame(frame, runtime.encode(frame))
            truth.append(ground_truth_from_frame(frame, bev_range))
            dets.append(detections_to_objects(run.detections, frame.calib))
    classes = list(dep.recipe.model.classes)
    return evaluate_objects(truth, dets, classes=classes, **options), len(ids)
