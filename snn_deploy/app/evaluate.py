"""Scoring a deployment: the deployed integer model through the emulator backend and the host
network, each frame one whole-frame emulator run (the integers ``snn-deploy run`` streams, with no
per-scanline timing to take), scored by the KITTI devkit's rules.

Frames run on the backend of ``snn_deploy.parallel`` (one process, local workers, a Ray
cluster). Each frame becomes one JSON record (:class:`EvalFrame`): its labels and its detections
as KITTI objects. The report is scored from the records in frame order, and a record is the same
text wherever its frame ran, so the report is the same bytes whatever the workers.

With ``out_dir`` (``eval -o OUT``) the run is resumable::

    OUT/resume.json          what the run scores: the fingerprint a resume must match
    OUT/frames/NNNNNN.json   one record per frame, written atomically as its frame finishes
    OUT/eval.json            the report, written only once every frame is scored

``resume`` keeps the records already in OUT and runs the other frames; a resume of another
deployment, data tree, split, frame list or option is refused, naming what differs.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from functools import cached_property
from pathlib import Path

from snn_deploy.data.kitti import KittiDataset
from snn_deploy.data.labels import Object3D
from snn_deploy.errors import UserError
from snn_deploy.evaluation.kitti_ap import (
    Evaluation,
    FrameTruth,
    detections_to_objects,
    evaluate_objects,
    ground_truth_from_frame,
)
from snn_deploy.fsutil import (
    atomic_write,
    claim_output_dir,
    read_text,
    sha256_file,
    signals_held,
    write_record,
)
from snn_deploy.parallel import Workers, absolute, map_frames
from snn_deploy.runtime.session import open_deployment
from snn_deploy.runtime.stream import SplitRuntime

OUTPUT_KIND = "eval"
OUTPUT_WHAT = "an evaluation (snn-deploy eval -o)"
RESUME_FILE = "resume.json"
REPORT_FILE = "eval.json"
FRAMES_DIR = "frames"
RESUME_FORMAT = "snn-deploy.eval-resume/1"

_OBJECT_FIELDS = ("cls", "truncation", "occlusion", "alpha", "bbox2d", "dims_hwl",
                  "location_cam", "rotation_y", "score")  # fmt: skip


def object_record(obj: Object3D) -> dict:
    """A KITTI object as JSON (floats written exactly: Python's ``repr`` round-trips)."""
    doc = {}
    for name in _OBJECT_FIELDS:
        value = getattr(obj, name)
        doc[name] = value.tolist() if hasattr(value, "tolist") else value
    return doc


def object_from_record(doc: dict) -> Object3D:
    return Object3D(**{name: doc[name] for name in _OBJECT_FIELDS})


class EvalFrame:
    """One frame of a deployment's evaluation -> its record, as JSON text. The deployment, the
    emulator backend and host.onnx are opened at the first frame, in the process that runs it
    (a worker receives this object, not its state)."""

    def __init__(self, deploy_dir, data_root, split, device, score_threshold) -> None:
        self.args = (absolute(deploy_dir), absolute(data_root), split, device, score_threshold)

    def __getstate__(self) -> dict:
        return {"args": self.args}  # never the opened session: each worker opens its own

    @cached_property
    def _opened(self):
        deploy_dir, data_root, split, device, score_threshold = self.args
        session = open_deployment(deploy_dir, data_root, split=split, device=device,
                                  score_threshold=score_threshold)  # fmt: skip
        dt, _ = session.scanline_period
        backbone = session.backend("emulator", whole_frame=True)  # no per-scanline timing: one run
        runtime = SplitRuntime(session.deployment, backbone, session.host, session.encoding,
                               session.decode, dt)  # fmt: skip
        grid = session.encoding.grid
        return session, runtime, (tuple(grid.x_range), tuple(grid.y_range))

    def __call__(self, frame_id: str) -> str:
        session, runtime, bev_range = self._opened
        frame = session.dataset.load(frame_id)
        run = runtime.run_frame(frame, runtime.encode(frame))
        truth = ground_truth_from_frame(frame, bev_range)
        record = {
            "frame": frame_id,
            "labels": [object_record(o) for o in truth.objects],
            "in_grid": None if truth.in_grid is None else [bool(v) for v in truth.in_grid],
            "detections": [object_record(o)
                           for o in detections_to_objects(run.detections, frame.calib)],
        }  # fmt: skip
        return json.dumps(record) + "\n"


def parse_record(text: str, frame_id: str, where: str) -> tuple[FrameTruth, list[Object3D]]:
    """A frame's record -> (its ground truth, its detections); a damaged one named."""
    try:
        doc = json.loads(text)
        if doc["frame"] != frame_id:
            raise ValueError(f"holds frame {doc['frame']!r}, not {frame_id}")
        labels = [object_from_record(o) for o in doc["labels"]]
        dets = [object_from_record(o) for o in doc["detections"]]
        in_grid = doc["in_grid"]
    except (ValueError, KeyError, TypeError) as exc:
        raise UserError(f"{where}: not a frame record of snn-deploy eval ({exc})") from None
    import numpy as np

    grid = None if in_grid is None else np.asarray(in_grid, dtype=bool)
    return FrameTruth(labels, None, grid), dets


def evaluate_deployment(
    deploy_dir: str | os.PathLike,
    data_root: str | os.PathLike,
    split: str = "val",
    frames: int | None = None,
    device: str = "cpu",
    progress: bool = False,
    score_threshold: float | None = None,
    workers: Workers | None = None,
    out_dir: str | os.PathLike | None = None,
    resume: bool = False,
    force: bool = False,
    report: Callable[[Evaluation, int], str] | None = None,
    **options,
) -> tuple[Evaluation, int]:
    """Run the deployed integer model (the emulator backend's whole-frame runs + host.onnx, the
    same integers as ``snn-deploy run`` streams) over ``split`` and score its detections;
    returns (evaluation, frames).

    ``score_threshold`` replaces the recipe's decoder threshold (``head.score_threshold``).
    ``workers``: where the frames run (``snn_deploy.parallel``). ``out_dir``: the resumable
    output of the module doc; ``report(evaluation, frames)`` gives the text of its eval.json."""
    session = open_deployment(deploy_dir, data_root, split=split, device=device,
                              score_threshold=score_threshold)  # fmt: skip
    ids = session.frame_ids(frames, exact=True)  # --frames N past the split: refused
    classes = list(session.deployment.recipe.model.classes)
    work = EvalFrame(deploy_dir, data_root, split, device, score_threshold)
    desc = "eval (emulator)"
    if out_dir is None:
        if resume:
            raise UserError("--resume needs -o OUT (the evaluation to resume)")
        texts = map_frames(work, ids, workers, desc, progress)
        records = [parse_record(t, fid, f"frame {fid}") for t, fid in zip(texts, ids, strict=True)]
        return _score(records, classes, options), len(ids)
    stamp = fingerprint(deploy_dir, session.dataset, ids, score_threshold, options)
    inputs = (deploy_dir, data_root)
    with _open_output(Path(out_dir), stamp, resume, force, inputs) as out:
        done = {fid for fid in ids if (out.out / FRAMES_DIR / f"{fid}.json").is_file()}
        todo = [fid for fid in ids if fid not in done]

        def save(index: int, text: str) -> None:
            with signals_held():  # the record file and the output's list of files together
                atomic_write(out.out / FRAMES_DIR / f"{todo[index]}.json", text)
                write_record(out.out, OUTPUT_KIND, OUTPUT_WHAT)

        map_frames(work, todo, workers, desc, progress, on_result=save, done=len(done))
        records = []
        for fid in ids:
            path = out.out / FRAMES_DIR / f"{fid}.json"
            records.append(parse_record(read_text(path, "frame record"), fid, str(path)))
        evaluation = _score(records, classes, options)
        if report is not None:
            with signals_held():
                atomic_write(out.out / REPORT_FILE, report(evaluation, len(ids)))
                write_record(out.out, OUTPUT_KIND, OUTPUT_WHAT)
    return evaluation, len(ids)


def _score(records, classes, options) -> Evaluation:
    truth = [t for t, _ in records]
    dets = [d for _, d in records]
    return evaluate_objects(truth, dets, classes=classes, **options)


# --- the resumable output ---------------------------------------------------------------------


def fingerprint(deploy_dir, dataset: KittiDataset, ids: list[str], score_threshold,
                options: dict) -> dict:  # fmt: skip
    """What an evaluation's records depend on, each part by name (a resume must match it):
    the deployment (its manifest, which holds the hashes of its files), the data tree and split,
    the frames and their files (size and modification time), and the options."""
    import hashlib

    files = hashlib.sha256()
    for fid in ids:
        for path in (dataset.velodyne_path(fid), dataset.label_path(fid),
                     dataset.calib_path(fid), dataset.scanline_path(fid)):  # fmt: skip
            st = path.stat() if path.exists() else None
            files.update(f"{path.name} {st and st.st_size} {st and st.st_mtime_ns}\n".encode())
    return {
        "format": RESUME_FORMAT,
        "deployment": sha256_file(Path(deploy_dir) / "manifest.json"),
        "data": os.path.realpath(dataset.root),
        "split": dataset.split,
        "frames": ids,
        "frame files": files.hexdigest(),
        "score_threshold": score_threshold,
        **{k: options[k] for k in sorted(options)},
    }


def _open_output(out: Path, stamp: dict, resume: bool, force: bool, inputs):
    """Claim OUT: a new evaluation (``resume.json`` and an empty ``frames/`` swapped into place),
    or, with ``resume``, an earlier one whose fingerprint matches."""
    if not resume:
        claim = claim_output_dir(out, OUTPUT_KIND, force, inputs, option="-o OUT",
                                 what=OUTPUT_WHAT)  # fmt: skip
        try:
            tmp = claim.make_tmp()
            (tmp / FRAMES_DIR).mkdir()
            atomic_write(tmp / RESUME_FILE, json.dumps(stamp, indent=1) + "\n")
            claim.install()
        except BaseException:
            claim.close()
            raise
        return claim
    if not (out / RESUME_FILE).is_file():
        raise UserError(
            f"{out}: no evaluation to resume (no {RESUME_FILE}); run without --resume to start one"
        )
    claim = claim_output_dir(out, OUTPUT_KIND, True, inputs, option="-o OUT", what=OUTPUT_WHAT)
    try:
        try:
            earlier = json.loads(read_text(out / RESUME_FILE, "resume file"))
        except ValueError as exc:
            raise UserError(f"{out / RESUME_FILE}: damaged ({exc})") from None
        differs = [k for k in stamp if not isinstance(earlier, dict) or earlier.get(k) != stamp[k]]
        if differs:
            raise UserError(
                f"{out}: was started with another {', '.join(differs)} than this run's; "
                "--resume continues the same evaluation only (give the same DEPLOY, --data, "
                "--split, --frames and options, or start anew with --force)"
            )
        (out / FRAMES_DIR).mkdir(exist_ok=True)
    except BaseException:
        claim.close()
        raise
    return claim
