"""The people-detection experiment of paper 001 (its Table 2) on KITTI-format data.

Stages per frame (each timed): ground removal -> segmentation -> features (75-d) -> classifier.
The shared stages run once per frame and are cached (``FrameSegments``); the five seeded runs
only re-split frames and re-train. The split is by *frame* (80 % train, 20 % test, a new seeded
permutation per run): segments of one frame are strongly correlated (the same person seen by
neighbouring lines, the same table), so a segment-level split would leak them across the split.

``ms_per_frame`` of a model is its inference latency for one test frame: ground removal +
segmentation + features (PointNet: point resampling instead) + classification of that frame's
segments, averaged over the test frames of all runs; ``stages_ms`` splits it by stage and sums to
it. ``cpu_ms_per_frame`` / ``stages_cpu_ms`` are the same in CPU time (``time.process_time``, all
threads), which a machine shared with other work inflates far less. ``train_s`` is the fit time
of one run. Precision, recall and F1 count people (``metrics``); ``segment`` has the
classifier-only, per-segment figures.
"""

from __future__ import annotations

import sys
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from snn_deploy.baselines.classifiers import ForestConfig, MlpConfig, make_forest, make_mlp
from snn_deploy.baselines.features import FeatureConfig, frame_features
from snn_deploy.baselines.ground import GroundConfig, remove_ground
from snn_deploy.baselines.labels import instance_of_points, segment_instances
from snn_deploy.baselines.metrics import Counts, instance_counts, segment_counts
from snn_deploy.baselines.pointnet import PointNetClassifier, PointNetConfig, canonical_points
from snn_deploy.baselines.segmentation import SegmentationConfig, segment
from snn_deploy.data.kitti import KittiDataset
from snn_deploy.errors import UserError
from snn_deploy.wording import plural

MODELS = ("rfc", "mlp", "pointnet")
STAGES = ("ground_removal", "segmentation", "features", "pointnet_input")
_MODEL_TITLES = {"rfc": "RFC", "mlp": "MLP", "pointnet": "PointNet"}


@dataclass(frozen=True)
class PeopleRfcConfig:
    """Every parameter of the experiment; the stage configs carry the paper's values."""

    ground: GroundConfig = field(default_factory=GroundConfig)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    features: FeatureConfig = field(default_factory=FeatureConfig)
    forest: ForestConfig = field(default_factory=ForestConfig)
    mlp: MlpConfig = field(default_factory=MlpConfig)
    pointnet: PointNetConfig = field(default_factory=PointNetConfig)
    person_classes: tuple[str, ...] = ("Pedestrian", "Person_sitting")
    min_person_points: int = 10
    majority: float = 0.5
    test_fraction: float = 0.2
    #: points farther than this (or not finite) are dropped before the ground grid, whose size
    #: follows the cloud's extent: the range of KITTI's Velodyne HDL-64E and of the simulator
    max_range_m: float = 120.0

    def __post_init__(self) -> None:
        if not self.max_range_m > 0:
            raise ValueError(f"max_range_m must be > 0, got {self.max_range_m}")
        if not 0.0 < self.test_fraction < 1.0:
            raise ValueError(f"test_fraction must be in (0, 1), got {self.test_fraction}")
        if not 0.0 <= self.majority < 1.0 or self.min_person_points < 1:
            raise ValueError("majority must be in [0, 1) and min_person_points >= 1")


@dataclass
class FrameSegments:
    """One frame after the shared stages: what the classifiers see, and the ground truth.

    ``features`` (K, 75) and ``clouds`` (K, P, 4) describe segments 0..K-1; ``instance`` (K,) is
    each segment's ground-truth person (-1 none); ``counted`` (M,) marks the person boxes in the
    support; ``stage_ms`` / ``stage_cpu_ms`` the wall-clock / CPU time of each stage on this frame.
    """

    frame_id: str
    features: np.ndarray
    clouds: np.ndarray
    instance: np.ndarray
    counted: np.ndarray
    stage_ms: dict[str, float]
    stage_cpu_ms: dict[str, float]
    num_points: int
    num_ground: int

    def __post_init__(self) -> None:
        k = len(self.features)
        if self.clouds.shape[0] != k or self.instance.shape != (k,):
            raise ValueError(f"frame {self.frame_id}: features, clouds, instance disagree on K")

    @property
    def num_segments(self) -> int:
        return len(self.features)

    @property
    def is_person(self) -> np.ndarray:
        return self.instance >= 0


class _StageTimer:
    """Wall-clock (``perf_counter``) and CPU (``process_time``, all threads) ms of a block."""

    def __init__(self, wall: dict[str, float], cpu: dict[str, float], name: str) -> None:
        self.wall, self.cpu, self.name = wall, cpu, name

    def __enter__(self) -> _StageTimer:
        self.t0, self.c0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc) -> None:
        self.wall[self.name] = 1e3 * (time.perf_counter() - self.t0)
        self.cpu[self.name] = 1e3 * (time.process_time() - self.c0)


def in_detection_range(points: np.ndarray, max_range_m: float) -> np.ndarray:
    """Mask of the finite points within ``max_range_m`` of the sensor: one outlier 30 km away
    (or at float32's maximum) would otherwise stretch the ground grid to gigabytes."""
    xyz = np.asarray(points, dtype=np.float64)[:, :3]
    with np.errstate(over="ignore", invalid="ignore"):
        ok = np.isfinite(xyz).all(axis=1)
        ok &= np.einsum("ij,ij->i", xyz, xyz) <= max_range_m**2
    return ok


def process_points(
    points: np.ndarray,
    person_boxes: np.ndarray,
    config: PeopleRfcConfig = PeopleRfcConfig(),
    frame_id: str = "<frame>",
    seed: int = 0,
) -> FrameSegments:
    """Run the shared stages on one cloud ((N, 4) x, y, z, r; LiDAR frame, sensor at the origin).

    ``person_boxes`` (M, 7) are the frame's ground-truth people ``[x, y, z, l, w, h, yaw]``.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 4)
    points = points[in_detection_range(points, config.max_range_m)]
    boxes = np.asarray(person_boxes, dtype=np.float64).reshape(-1, 7)
    ms: dict[str, float] = {}
    cpu_ms: dict[str, float] = {}

    with _StageTimer(ms, cpu_ms, "ground_removal"):
        ground, height = remove_ground(points[:, :3], config.ground)
        keep = np.flatnonzero(~ground)
    with _StageTimer(ms, cpu_ms, "segmentation"):
        labels = segment(points[keep, :3], config.segmentation)
        num_segments = int(labels.max()) + 1 if labels.size else 0
    obj, obj_height = points[keep], height[keep]
    with _StageTimer(ms, cpu_ms, "features"):
        features = frame_features(obj, obj_height, labels, num_segments, config.features)
    with _StageTimer(ms, cpu_ms, "pointnet_input"):
        num_pts = config.pointnet.num_points
        clouds = np.zeros((num_segments, num_pts, 4), dtype=np.float32)
        order = np.argsort(labels, kind="stable")
        bounds = np.searchsorted(labels[order], np.arange(num_segments + 1))
        for k in range(num_segments):
            idx = order[bounds[k] : bounds[k + 1]]
            clouds[k] = canonical_points(
                obj[idx, :3], obj[idx, 3], obj_height[idx], num_pts, seed + k
            )

    # Ground truth (not timed: it is not part of inference).
    point_instance = instance_of_points(points[:, :3], boxes)
    counted = np.bincount(point_instance[point_instance >= 0], minlength=len(boxes))
    counted = counted >= config.min_person_points
    instance = segment_instances(point_instance[keep], labels, num_segments, config.majority)
    return FrameSegments(
        frame_id=frame_id,
        features=np.nan_to_num(features),
        clouds=clouds,
        instance=instance,
        counted=counted,
        stage_ms=ms,
        stage_cpu_ms=cpu_ms,
        num_points=len(points),
        num_ground=int(ground.sum()),
    )


def warm_imports() -> None:
    """Import the stage libraries up front so that the first frame's stage times exclude them."""
    import open3d  # noqa: F401
    import scipy.sparse.csgraph  # noqa: F401
    import scipy.spatial  # noqa: F401
    import sklearn.cluster  # noqa: F401


def camera_view_mask(points: np.ndarray, calib) -> np.ndarray:
    """Points that project into the left colour camera's image (KITTI labels cover only those)."""
    cam = calib.velo_to_cam(points[:, :3])
    uv, depth = calib.project_to_image(cam)
    width, height = calib.image_size
    with np.errstate(invalid="ignore"):
        return (
            (depth > 0.1)
            & (uv[:, 0] >= 0)
            & (uv[:, 0] < width)
            & (uv[:, 1] >= 0)
            & (uv[:, 1] < height)
        )


def load_frames(
    root: str | Path,
    config: PeopleRfcConfig = PeopleRfcConfig(),
    split: str = "all",
    fov: str = "auto",
    max_frames: int | None = None,
    progress: bool = True,
) -> list[FrameSegments]:
    """Read a KITTI-format tree and run the shared stages on every frame.

    ``fov``: ``camera`` keeps the points inside the camera image (real KITTI labels cover only
    those), ``all`` keeps every point, ``auto`` picks ``camera`` for a tree without
    ``sensor.json`` (real KITTI) and ``all`` for the simulator's trees, which label all around.
    """
    return _load_frames(root, config, split, fov, max_frames, progress)


def _load_frames(root, config, split, fov, max_frames, progress) -> list[FrameSegments]:
    from tqdm import tqdm

    if fov not in ("auto", "camera", "all"):
        raise UserError(f"fov must be auto, camera or all, got {fov!r}")
    dataset = KittiDataset(root, split=split)
    ids = dataset.frame_ids[:max_frames] if max_frames else dataset.frame_ids
    if len(ids) < 2:
        raise UserError(
            f"{root}: {plural(len(ids), 'frame')} in split {split!r}; an 80/20 frame split needs "
            "at least 2"
        )
    crop = fov == "camera" or (fov == "auto" and dataset.sensor is None)
    warm_imports()
    frames = []
    for i, fid in enumerate(tqdm(ids, desc="people-rfc frames", disable=not progress)):
        frame = dataset.load(fid)
        pts = frame.points
        if crop:
            pts = pts[camera_view_mask(pts, frame.calib)]
        boxes = [
            o.to_lidar_box(frame.calib) for o in frame.objects if o.cls in config.person_classes
        ]
        fs = process_points(pts, np.array(boxes).reshape(-1, 7), config, frame_id=fid, seed=i)
        if fs.num_points == fs.num_ground:
            tqdm.write(
                f"warning: frame {fid} ({dataset.velodyne_path(fid)}): no points left after ground "
                "removal; it has no segments and its people count as missed",
                file=sys.stderr,
            )
        frames.append(fs)
    if sum(f.num_segments for f in frames) == 0:
        raise UserError(f"{root}: no frame has any segment after ground removal and clustering")
    return frames


def _model(name: str, config: PeopleRfcConfig, seed: int):
    if name == "rfc":
        return make_forest(config.forest, seed)
    if name == "mlp":
        return make_mlp(config.mlp, seed)
    return PointNetClassifier(config.pointnet, seed)


def _inputs(name: str, frame: FrameSegments) -> np.ndarray:
    return frame.clouds if name == "pointnet" else frame.features


def split_frames(num_frames: int, test_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(train, test) frame indices: a seeded permutation, the first ``round(f * n)`` (>= 1) test."""
    perm = np.random.default_rng(seed).permutation(num_frames)
    n_test = min(max(1, int(round(test_fraction * num_frames))), num_frames - 1)
    return np.sort(perm[n_test:]), np.sort(perm[:n_test])


def run_experiment(
    frames: list[FrameSegments],
    models: tuple[str, ...] = MODELS,
    runs: int = 5,
    seed: int = 0,
    config: PeopleRfcConfig = PeopleRfcConfig(),
    progress: bool = True,
) -> dict:
    """Train and test every model ``runs`` times (seeds ``seed + run``); the report as a dict."""
    return _run_experiment(frames, models, runs, seed, config, progress)


def _run_experiment(frames, models, runs, seed, config, progress) -> dict:
    from tqdm import tqdm

    unknown = [m for m in models if m not in MODELS]
    if unknown or not models:
        raise UserError(f"unknown model(s) {', '.join(unknown) or '(none)'}; choose from {MODELS}")
    if runs < 1:
        raise UserError(f"runs must be >= 1, got {runs}")
    if len(frames) < 2:
        raise UserError(f"{plural(len(frames), 'frame')}: an 80/20 frame split needs at least 2")
    per_run: dict[str, list[dict]] = {m: [] for m in models}
    for run in tqdm(range(runs), desc="people-rfc runs", disable=not progress):
        train, test = split_frames(len(frames), config.test_fraction, seed + run)
        y = np.concatenate([frames[i].is_person for i in train]).astype(np.int64)
        if len(np.unique(y)) < 2:
            only = "person" if y.size and y[0] == 1 else "non-person"
            ids = ", ".join(frames[i].frame_id for i in train)
            raise UserError(
                f"run {run}: the training split (frames {ids}) has only {only} segments "
                f"({y.size} in all); a classifier needs both classes"
            )
        for name in models:
            x = np.concatenate([_inputs(name, frames[i]) for i in train])
            model = _model(name, config, seed + run)
            fit_wall, fit_cpu = {}, {}
            with _StageTimer(fit_wall, fit_cpu, "fit"), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # MLP convergence notices: max_iter is a config
                model.fit(x, y)
            inst, seg = Counts(), Counts()
            walls, cpus = [], []
            for i in test:
                f = frames[i]
                wall = {s: f.stage_ms[s] for s in _model_stages(name)}
                cpu = {s: f.stage_cpu_ms[s] for s in _model_stages(name)}
                with _StageTimer(wall, cpu, "classification"):
                    pred = model.predict(_inputs(name, f)) if f.num_segments else np.zeros(0, int)
                walls.append(wall)
                cpus.append(cpu)
                inst += instance_counts(pred == 1, f.instance, f.counted)
                seg += segment_counts(pred == 1, f.is_person)
            stages = {k: float(np.mean([w[k] for w in walls])) for k in walls[0]}
            stages_cpu = {k: float(np.mean([c[k] for c in cpus])) for k in cpus[0]}
            per_run[name].append(
                {
                    **inst.scores(),
                    "segment": seg.scores(),
                    "ms_per_frame": sum(stages.values()),
                    "cpu_ms_per_frame": sum(stages_cpu.values()),
                    "stages_ms": stages,
                    "stages_cpu_ms": stages_cpu,
                    "train_s": fit_wall["fit"] / 1e3,
                    "train_cpu_s": fit_cpu["fit"] / 1e3,
                    "train_segments": int(y.size),
                    "test_frames": [frames[i].frame_id for i in test],
                }
            )
    return _report(frames, per_run, runs, seed, config)


def _model_stages(name: str) -> tuple[str, ...]:
    """The shared stages a model's inference runs before its classification."""
    return (
        "ground_removal",
        "segmentation",
        "pointnet_input" if name == "pointnet" else "features",
    )


def _mean(rows: list[dict], key: str) -> float:
    return float(np.mean([r[key] for r in rows]))


def _report(frames, per_run, runs, seed, config) -> dict:
    models = {}
    for name, rows in per_run.items():
        models[name] = {
            "ms_per_frame": _mean(rows, "ms_per_frame"),
            "cpu_ms_per_frame": _mean(rows, "cpu_ms_per_frame"),
            "precision": _mean(rows, "precision"),
            "recall": _mean(rows, "recall"),
            "f1": _mean(rows, "f1"),
            "f1_std": float(np.std([r["f1"] for r in rows])),
            "support": _mean(rows, "support"),
            "train_s": _mean(rows, "train_s"),
            "train_cpu_s": _mean(rows, "train_cpu_s"),
            "stages_ms": {
                k: float(np.mean([r["stages_ms"][k] for r in rows])) for k in rows[0]["stages_ms"]
            },
            "stages_cpu_ms": {
                k: float(np.mean([r["stages_cpu_ms"][k] for r in rows]))
                for k in rows[0]["stages_cpu_ms"]
            },
            "segment": {
                k: float(np.mean([r["segment"][k] for r in rows]))
                for k in ("precision", "recall", "f1", "support")
            },
            "runs": rows,
        }
    return {
        "models": models,
        "stages_ms": {s: float(np.mean([f.stage_ms[s] for f in frames])) for s in STAGES},
        "stages_cpu_ms": {s: float(np.mean([f.stage_cpu_ms[s] for f in frames])) for s in STAGES},
        "num_frames": len(frames),
        "runs": runs,
        "seed": seed,
        "split": f"frame-level, {1 - config.test_fraction:.0%} train / {config.test_fraction:.0%} "
        "test, new seeded permutation per run",
        "points_per_frame": float(np.mean([f.num_points for f in frames])),
        "ground_points_per_frame": float(np.mean([f.num_ground for f in frames])),
        "segments_per_frame": float(np.mean([f.num_segments for f in frames])),
        "people_per_frame": float(np.mean([f.counted.sum() for f in frames])),
        "person_segments_per_frame": float(np.mean([f.is_person.sum() for f in frames])),
        "config": asdict(config),
    }


def format_table(report: dict, dataset: str = "data") -> str:
    """The report as the paper's Table 2 (plus the per-stage times and the segment-level F1)."""
    head = (
        f"{'Method':<9} {'Dataset':<10} {'Support':>8} {'Precision':>9} {'Recall':>7} "
        f"{'F1-score':>8} {'Inference (ms)':>14} {'Train (s)':>9} {'seg. F1':>7}"
    )
    lines = [head, "-" * len(head)]
    for name, m in report["models"].items():
        lines.append(
            f"{_MODEL_TITLES[name]:<9} {dataset[:10]:<10} {m['support']:>8.1f} "
            f"{m['precision']:>9.3f} {m['recall']:>7.3f} {m['f1']:>8.3f} "
            f"{m['ms_per_frame']:>14.1f} {m['train_s']:>9.2f} {m['segment']['f1']:>7.3f}"
        )
    st = report["stages_ms"]
    lines.append("")
    lines.append(
        "stages (ms/frame): "
        + ", ".join(f"{k.replace('_', ' ')} {v:.1f}" for k, v in st.items())
        + "; classification: "
        + ", ".join(
            f"{_MODEL_TITLES[n]} {m['stages_ms']['classification']:.1f}"
            for n, m in report["models"].items()
        )
    )
    lines.append(
        f"{report['num_frames']} frames, {report['points_per_frame']:.0f} points, "
        f"{report['segments_per_frame']:.1f} segments and {report['people_per_frame']:.1f} people "
        f"per frame; {report['runs']} runs, {report['split']}"
    )
    return "\n".join(lines)


@dataclass(frozen=True)
class CpuFrameCost:
    """Per-frame CPU cost of the classical pipeline, for the energy/latency tables.

    ``ms_per_frame`` is the wall-clock latency of one frame, ``cpu_ms_per_frame`` the CPU time
    it consumed (``time.process_time``: all threads of the process). On an idle machine and one
    thread the two agree; on a shared machine the wall time also counts waiting for other
    processes, so the CPU time is the better basis for energy. ``stages_ms`` /
    ``stages_cpu_ms`` split them into ground removal, segmentation, features (PointNet:
    point resampling) and classification.
    """

    model: str
    ms_per_frame: float
    cpu_ms_per_frame: float
    stages_ms: dict[str, float]
    stages_cpu_ms: dict[str, float]
    num_frames: int

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"CpuFrameCost.model must be one of {MODELS}, got {self.model!r}")
        if self.ms_per_frame < 0 or self.cpu_ms_per_frame < 0 or self.num_frames < 1:
            raise ValueError("CpuFrameCost needs non-negative times and num_frames >= 1")

    def energy_mj(self, watts: float, basis: str = "cpu") -> float:
        """Energy per frame (mJ) at an average power of ``watts``: P [W] * t [ms] = mJ, with t
        the CPU time (``basis="cpu"``) or the wall-clock latency (``"wall"``)."""
        if basis not in ("cpu", "wall"):
            raise ValueError(f"basis must be 'cpu' or 'wall', got {basis!r}")
        return watts * (self.cpu_ms_per_frame if basis == "cpu" else self.ms_per_frame)


def cpu_cost_from_report(report: dict, model: str = "rfc") -> CpuFrameCost:
    """The ``CpuFrameCost`` of one model of a finished report (``run_experiment`` or its JSON)."""
    try:
        m = report["models"][model]
        return CpuFrameCost(
            model,
            float(m["ms_per_frame"]),
            float(m["cpu_ms_per_frame"]),
            {k: float(v) for k, v in m["stages_ms"].items()},
            {k: float(v) for k, v in m["stages_cpu_ms"].items()},
            int(report["num_frames"]),
        )
    except (KeyError, TypeError, AttributeError) as exc:
        raise UserError(f"people-rfc report lacks model {model!r} or its field {exc}") from exc


def per_frame_cpu_ms(
    data: str | Path,
    model: str = "rfc",
    runs: int = 1,
    seed: int = 0,
    config: PeopleRfcConfig = PeopleRfcConfig(),
    split: str = "all",
    fov: str = "auto",
    max_frames: int | None = None,
    progress: bool = False,
) -> CpuFrameCost:
    """Measure the classical pipeline's per-frame CPU latency on a KITTI-format tree.

    Runs the shared stages on every frame, trains ``model`` on 80 % of the frames and times
    inference on the rest (``runs`` seeded splits); returns stage and total ms per frame.
    """
    frames = load_frames(
        data, config, split=split, fov=fov, max_frames=max_frames, progress=progress
    )
    report = run_experiment(
        frames, (model,), runs=runs, seed=seed, config=config, progress=progress
    )
    return cpu_cost_from_report(report, model)
