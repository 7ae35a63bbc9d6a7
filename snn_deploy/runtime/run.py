"""``run_deployment``: frames of a KITTI tree through the split deployment, with the dense
full-scan reference timed beside it; what ``snn-deploy run`` and ``demo`` call.

Writes into ``out_dir`` (claimed first, built in a temporary sibling and swapped into place when
complete, see ``snn_deploy.fsutil``; never a path that is, holds or lies in an input):

    data/NNNNNN.txt          detections, KITTI result format (label lines + score)
    bev_NNNNNN.png           BEV scene: points, true boxes, predicted boxes
    latency_pipeline.png     Fig. 3-style time line of the first frame, streaming vs full scan
    run.json                 per-frame times (median, min and max of ``repeats`` timed runs),
                             the ratio to the dense reference, missed slots, load, notes
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from snn_deploy.data.labels import Object3D, write_label_file
from snn_deploy.errors import UserError
from snn_deploy.fsutil import atomic_write, claim_output_dir
from snn_deploy.parallel import Workers, absolute, map_frames
from snn_deploy.runtime.full_scan import FullScanReference
from snn_deploy.runtime.plots import LatencyRow, plot_bev, plot_latency_pipeline
from snn_deploy.runtime.session import open_deployment
from snn_deploy.runtime.stream import SplitRuntime
from snn_deploy.wording import columns, plural

DEFAULT_REPEATS = 3
"""How often ``run`` times each frame; it reports the median with min to max."""

DEFAULT_THREADS = 1
"""torch CPU threads while ``run`` times: on a shared machine a second thread is waited for, and
the streaming T_Tot swung by several times (docs/cost-model.md)."""


def spread(values) -> dict:
    """``{"median", "min", "max"}`` of timed samples."""
    v = np.asarray(values, dtype=np.float64)
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}


def missed_wording(realtime: bool) -> str:
    """What a missed slot means in a run: measured only when ``--realtime`` paced the scanlines;
    otherwise the sensor's time line is laid over updates run back to back."""
    if realtime:
        return "missed the sensor's slot (scanlines paced at the sensor's rate, --realtime)"
    return "would miss at the sensor's rate (scanlines not paced; --realtime paces them)"


def load_average() -> dict:
    """The 1-minute load average against the cores this process may use; ``high`` when other
    work competes for them (the wall times then include waiting for a core)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0
    return {"load_1min": round(load, 2), "cores": int(cores or 1), "high": load >= (cores or 1)}


@dataclass
class RunSummary:
    """What ``run_deployment`` measured: per frame the median and min to max of ``repeats``
    timed runs (milliseconds in ``frames``)."""

    out_dir: Path
    backend: str
    device: str
    repeats: int = DEFAULT_REPEATS
    realtime: bool = False
    frames: list[dict] = field(default_factory=list)
    scanline_period_s: float = 0.0
    period_source: str = ""
    num_scanlines: int = 0
    load: dict = field(default_factory=dict)
    threads: int = DEFAULT_THREADS

    def _over_frames(self, key: str) -> dict:
        """Median of the frames' medians; min and max over every repeat of every frame."""
        fs = [f[key] for f in self.frames]
        return {
            "median": float(np.median([f["median"] for f in fs])),
            "min": min(f["min"] for f in fs),
            "max": max(f["max"] for f in fs),
        }

    @property
    def streaming_t_tot_s(self) -> float:
        return self._over_frames("T_Tot_ms")["median"] / 1e3

    @property
    def dense_t_tot_s(self) -> float:
        return self._over_frames("dense_T_Tot_ms")["median"] / 1e3

    @property
    def missed_slots(self) -> int:
        return sum(len(f["missed_slots"]) for f in self.frames)

    @property
    def ratio(self) -> float:
        """Median T_Tot streaming / median T_Tot of the dense full-scan reference (< 1: the
        streaming one is faster)."""
        return self.streaming_t_tot_s / self.dense_t_tot_s if self.dense_t_tot_s else float("nan")

    def as_dict(self) -> dict:
        doc = {
            "backend": self.backend,
            "device": self.device,
            "repeats": self.repeats,
            "torch_threads": self.threads,
            "statistic": "median with min and max over the repeats of each frame; over frames: "
            "the median of the frames' medians, min and max over every repeat",
            "scanline_period_ms": self.scanline_period_s * 1e3,
            "scanline_period_source": self.period_source,
            "num_scanlines": self.num_scanlines,
            "update_mean_ms": self._over_frames("update_mean_ms"),
            "T_Tot_streaming_ms": self._over_frames("T_Tot_ms"),
            "T_Tot_dense_reference_ms": self._over_frames("dense_T_Tot_ms"),
            "T_Tot_ratio_streaming_over_dense": self.ratio,
            "missed_slots": self.missed_slots,
            "missed_slots_meaning": missed_wording(self.realtime),
            "realtime": self.realtime,
            "load_average": self.load,
            "basis": "measured on this machine (wall clock); scan time from the sensor period",
            "frames": self.frames,
        }
        doc["notes"] = latency_notes(doc)
        return doc


def latency_notes(doc: dict, modelled: tuple[str, float, int] | None = None) -> list[str]:
    """Sentences that explain a run's latency figures (a ``run.json`` document).

    ``modelled``: (target, modelled update per scanline in ms, missed slots) from the cost
    model (``snn-deploy energy``), where the caller has it."""
    notes = []
    slot = doc["scanline_period_ms"]
    update = doc["update_mean_ms"]["median"]
    streaming = doc["T_Tot_streaming_ms"]["median"]
    dense = doc["T_Tot_dense_reference_ms"]["median"]
    if streaming > dense:
        if update > slot:
            late = streaming - doc["num_scanlines"] * slot
            notes.append(
                f"Streaming T_Tot exceeds the dense reference's: measured on this CPU, the "
                f"per-scanline update takes {update:.2f} ms (median) against its {slot:.2f} ms "
                f"slot, so the updates queue behind the scan and T_Tot ends {late:.1f} ms after "
                "it; the dense reference runs once, after the scan."
            )
        else:
            notes.append(
                f"Streaming T_Tot exceeds the dense reference's although the per-scanline update "
                f"({update:.2f} ms, median) fits its {slot:.2f} ms slot: the final update and "
                "neck + head take longer than the dense backbone and its neck + head."
            )
        if modelled is None:
            notes.append(
                "On Loihi 2 the update is modelled, not measured: `snn-deploy energy DEPLOY` "
                "gives its T_Bb per frame and whether the update fits its slot."
            )
    if modelled is not None:
        target, m_update, m_missed = modelled
        fits = "fits" if m_update <= slot and not m_missed else "does not fit"
        notes.append(
            f"Modelled on {target} (snn-deploy energy), the update takes {m_update:.3f} ms per "
            f"scanline and {fits} its {slot:.2f} ms slot ({m_missed} missed)."
        )
    note = load_note(doc.get("load_average") or {})
    if note:
        notes.append(note)
    return notes


def load_note(load: dict) -> str | None:
    """The sentence that goes with times taken under a high load (``load_average()``), else
    None."""
    if not load.get("high"):
        return None
    return (
        f"The load average was {load['load_1min']:.1f} on {plural(load['cores'], 'core')} "
        "while timing: other processes shared the CPU, so the wall times include waiting "
        "for it."
    )


def spread_note(what: str, runs_s, load: dict) -> str:
    """One measured figure's note: its median with min to max over the timed runs (ms), and
    the load it was taken at (``load_average()``)."""
    ms = spread([r * 1e3 for r in runs_s])
    text = (
        f"{what} timed {plural(len(runs_s), 'time')} on this CPU: median {ms['median']:.3f} ms, "
        f"min {ms['min']:.3f} to max {ms['max']:.3f} ms (the row gives the median); load "
        f"average {load.get('load_1min', 0.0):.1f} on {plural(load.get('cores', 1), 'core')}."
    )
    note = load_note(load)
    return f"{text} {note}" if note else text


def run_deployment(
    deploy_dir: str | os.PathLike,
    data: str | os.PathLike,
    out_dir: str | os.PathLike,
    frames: int | None = None,
    backend: str = "emulator",
    device: str = "cpu",
    realtime: bool = False,
    split: str = "all",
    force: bool = False,
    progress: bool = True,
    dense_checkpoint: str | None = None,
    checkpoint: str | None = None,
    score_threshold: float | None = None,
    repeats: int = DEFAULT_REPEATS,
    threads: int | None = DEFAULT_THREADS,
    workers: Workers | None = None,
) -> RunSummary:
    """Stream ``frames`` frames of ``data`` through the deployment, each timed ``repeats``
    times on ``threads`` torch CPU threads (None: torch's default); see the module docstring.
    ``workers``: where the frames run (``snn_deploy.parallel``; not with ``realtime``, whose
    pacing is the sensor's, one frame after another)."""
    if realtime and workers is not None and workers.backend != "serial":
        raise UserError("--realtime paces one frame after another: no --workers or --cluster")
    if not 1 <= int(repeats) <= 100:
        raise UserError(f"--repeats must be 1 to 100, got {repeats}")
    if threads is not None and not 1 <= int(threads) <= 256:
        raise UserError(f"--threads must be 1 to 256, got {threads}")
    inputs = (deploy_dir, data, checkpoint, dense_checkpoint)
    with claim_output_dir(
        out_dir, "run", force, inputs, option="-o OUT", what="a run's output (snn-deploy run)"
    ) as claim:
        session = open_deployment(deploy_dir, data, split=split, device=device)
        ids = session.frame_ids(frames, exact=True)  # --frames N given: N frames or refused
        with torch_threads(threads):
            summary = _run(session, ids, claim, backend, device, realtime, dense_checkpoint,
                           checkpoint, progress, score_threshold, int(repeats), workers,
                           threads)  # fmt: skip
        atomic_write(claim.tmp / "run.json", json.dumps(summary.as_dict(), indent=2) + "\n")
        claim.install()
    return summary


@contextlib.contextmanager
def torch_threads(threads: int | None):
    """torch's intra-op threads set to ``threads`` inside, restored after."""
    import torch

    before = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(int(threads))
    try:
        yield
    finally:
        if torch.get_num_threads() != before:
            torch.set_num_threads(before)


class RunFrame:
    """One frame of ``run``: encoded, streamed and timed ``repeats`` times, the dense
    reference beside it -> :class:`FrameOutput`. The deployment, the backbone backend and the
    reference are opened at the first frame, in the process that runs it (a worker receives this
    object, not its state); the files are written by the caller."""

    def __init__(self, deploy_dir, data, split, backend, device, realtime, dense_checkpoint,
                 checkpoint, score_threshold, repeats, threads) -> None:  # fmt: skip
        self.args = dict(deploy_dir=absolute(deploy_dir), data=absolute(data), split=split,
                         backend=backend, device=device, realtime=realtime,
                         dense_checkpoint=absolute(dense_checkpoint),
                         checkpoint=checkpoint if checkpoint is None or not os.path.exists(
                             checkpoint) else absolute(checkpoint),
                         score_threshold=score_threshold, repeats=repeats,
                         threads=threads)  # fmt: skip

    def __getstate__(self) -> dict:
        return {"args": self.args}  # never the opened backend: each worker opens its own

    @cached_property
    def _opened(self):
        a = self.args
        if a["threads"] is not None:  # a worker process times on the run's torch threads
            import torch

            torch.set_num_threads(int(a["threads"]))
        session = open_deployment(a["deploy_dir"], a["data"], split=a["split"], device=a["device"])
        dep = session.deployment
        dt, _ = session.scanline_period
        options = {"checkpoint": a["checkpoint"]} if a["backend"] == "torch" else {}
        backbone = session.backend(a["backend"], **options)
        runtime = SplitRuntime(dep, backbone, session.host, session.encoding, session.decode, dt,
                               realtime=a["realtime"])  # fmt: skip
        reference = FullScanReference(dep.recipe, a["device"], a["dense_checkpoint"])
        score_threshold = a["score_threshold"]
        if score_threshold is None:  # the pictures' threshold: the recipe's
            score_threshold = float(dep.recipe.model.head.display_score_threshold)
        return session, backbone, runtime, reference, score_threshold

    def close(self) -> None:
        if "_opened" in self.__dict__:
            self._opened[1].close()

    def __call__(self, fid: str) -> FrameOutput:
        import tempfile

        session, _, runtime, reference, score_threshold = self._opened
        a = self.args
        backend, device, repeats = a["backend"], a["device"], a["repeats"]
        dep, encoding, decode_config = session.deployment, session.encoding, session.decode
        num_scanlines = dep.schedule.num_scanlines
        dt, _ = session.scanline_period
        scan_s = num_scanlines * dt
        frame = session.dataset.load(fid)
        encode_s = []
        for _ in range(repeats):
            t_enc = time.perf_counter()
            cloud = runtime.encode(frame)
            encode_s.append(time.perf_counter() - t_enc)
        runs = [runtime.run_frame(frame, cloud) for _ in range(repeats)]
        dense, _, _ = reference.run(cloud, repeats=repeats)
        dense_tbbtot = [scan_s + b for b in dense.backbone_runs_s]
        dense_ttot = [t + h for t, h in zip(dense_tbbtot, dense.head_runs_s, strict=True)]
        # the repeat whose T_Tot is the median (the lower one of an even count) gives the
        # per-scanline times, the missed slots, the boxes and the pictures
        fr = runs[int(np.argsort([r.t_tot_s for r in runs], kind="stable")[(repeats - 1) // 2])]
        truth = [o.to_lidar_box(frame.calib) for o in frame.objects if o.cls != "DontCare"]
        with tempfile.TemporaryDirectory(prefix="snn-deploy-run-") as scratch:
            # written here and sent back as bytes: a worker on another machine writes nothing
            labels, png = Path(scratch) / f"{fid}.txt", Path(scratch) / f"bev_{fid}.png"
            write_label_file(
                labels,
                [Object3D.from_lidar_box(d.box, frame.calib, score=d.score, cls_name=d.cls)
                 for d in fr.detections],
            )  # fmt: skip
            plot_bev(
                png, frame.points, fr.detections, truth,
                encoding.grid.x_range, encoding.grid.y_range,
                title=f"frame {fid} ({backend} backbone, host.onnx); green = ground truth",
                score_threshold=score_threshold, peaks=fr.peaks, top_k=decode_config.top_k,
            )  # fmt: skip
            label_text, bev_png = labels.read_text(), png.read_bytes()

        def ms(values):
            return spread([v * 1e3 for v in values])

        summary = {
            "frame": fid,
            "detections": len(fr.detections),
            "heatmap_peaks": fr.peaks,
            "top_k": decode_config.top_k,
            "tap_spikes": [int(s.sum()) for s in fr.spike_sums],
            "encode_ms": ms(encode_s),
            "update_mean_ms": ms([float(np.mean(r.update_s)) for r in runs]),
            "final_update_ms": ms([r.final_s for r in runs]),
            "neck_head_ms": ms([r.head_s for r in runs]),
            "T_BbTot_ms": ms([r.pipeline.t_bbtot_s for r in runs]),
            "T_Tot_ms": ms([r.t_tot_s for r in runs]),
            "update_ms": [u * 1e3 for u in fr.update_s],
            "missed_slots": list(fr.missed_slots),
            "realtime": fr.realtime,
            "timed_per_step": fr.timed_per_step,
            "steps": fr.steps,
            "flush_steps": fr.steps - num_scanlines * dep.schedule.steps_per_scanline,
            "dense_backbone_ms": ms(dense.backbone_runs_s),
            "dense_neck_head_ms": ms(dense.head_runs_s),
            "dense_T_Tot_ms": ms(dense_ttot),
        }
        p = fr.pipeline
        d_bb, d_tot = float(np.median(dense_tbbtot)), float(np.median(dense_ttot))
        rows = [
            LatencyRow(
                f"SpikeCloudNet ({backend}, {device})", p.scan_time_s,
                list(zip(p.start_s, p.finish_s, strict=True)),
                (p.final_start_s, p.final_finish_s),
                (p.t_bbtot_s, p.t_bbtot_s + fr.head_s),
            ),
            LatencyRow(
                f"dense full-scan reference ({device})", scan_s, [],
                (scan_s, d_bb), (d_bb, d_tot), full_scan=True,
            ),
        ]  # fmt: skip
        return FrameOutput(summary, label_text, bev_png, rows)


@dataclass
class FrameOutput:
    """What one frame of ``run`` gives: its ``run.json`` entry, its KITTI result lines, its BEV
    picture (PNG bytes) and its latency rows (the picture of the first frame)."""

    summary: dict
    result_text: str
    bev_png: bytes
    latency_rows: list


def _run(
    session,
    ids,
    claim,
    backend,
    device,
    realtime,
    dense_checkpoint,
    checkpoint,
    progress,
    score_threshold,
    repeats,
    workers=None,
    threads=DEFAULT_THREADS,
):
    dep = session.deployment
    num_scanlines = dep.schedule.num_scanlines
    dt, dt_source = session.scanline_period
    tmp = claim.make_tmp()  # removed by the claim on any failure
    (tmp / "data").mkdir()
    import torch

    summary = RunSummary(claim.out, backend, device, repeats=repeats, realtime=realtime,
                         threads=torch.get_num_threads(),
                         scanline_period_s=dt, period_source=dt_source,
                         num_scanlines=num_scanlines)  # fmt: skip
    work = RunFrame(session.deployment.path, session.dataset.root, session.dataset.split,
                    backend, device, realtime, dense_checkpoint, checkpoint, score_threshold,
                    repeats, threads)  # fmt: skip
    load = load_average()
    rows_first = None

    def write(index: int, out: FrameOutput) -> None:  # as each frame finishes
        fid = ids[index]
        atomic_write(tmp / "data" / f"{fid}.txt", out.result_text)
        atomic_write(tmp / f"bev_{fid}.png", out.bev_png)

    try:
        outputs = map_frames(work, ids, workers, f"run ({backend}, {plural(repeats, 'repeat')})",
                             progress, on_result=write)  # fmt: skip
    finally:
        work.close()
    for out in outputs:
        summary.frames.append(out.summary)
        rows_first = rows_first or out.latency_rows
    after = load_average()
    summary.load = after if after["load_1min"] > load["load_1min"] else load
    plot_latency_pipeline(
        tmp / "latency_pipeline.png", rows_first,
        title=f"end-to-end latency of frame {ids[0]} (its median of {plural(repeats, 'repeat')}), "
        "measured "
        f"on this machine\nscan: {num_scanlines} scanlines x {dt * 1e3:.2f} ms ({dt_source})"
        f"\nmedian T_Tot streaming / dense full scan = {summary.ratio:.3f} over "
        f"{plural(len(ids), 'frame')}; {plural(summary.missed_slots, 'scanline update')} "
        f"{missed_wording(realtime).split(' (')[0]}",
    )  # fmt: skip
    return summary


def _mm(f: dict, digits: int = 1) -> str:
    """A spread as 'median (min-max)'."""
    return f"{f['median']:.{digits}f} ({f['min']:.{digits}f}-{f['max']:.{digits}f})"


def run_table(doc: dict, modelled: tuple[str, float, int] | None = None) -> str:
    """The per-frame table of a ``run.json`` document, its summary line and its notes (with
    ``modelled`` as in :func:`latency_notes`); each column as wide as its widest value."""
    slot, k = doc["scanline_period_ms"], doc["num_scanlines"]
    miss = "would miss" if not doc["realtime"] else "missed"
    lines = [
        f"median (min-max) of {plural(doc['repeats'], 'timed run')} per frame, ms; "
        f"{plural(k, 'scanline')}, slot {slot:.2f} ms ({doc['scanline_period_source']}); boxes: "
        f"decoded from the top {doc['frames'][0]['top_k']} of the heatmap's peaks",
    ]
    head = ["frame", "boxes", "peaks", "update/scanline", "final", "neck+head",
            "T_Tot streaming", "T_Tot dense full scan", f"slots {miss}"]  # fmt: skip
    rows = [head] + [
        [
            str(f["frame"]),
            str(f["detections"]),
            str(f["heatmap_peaks"]),
            _mm(f["update_mean_ms"], 2),
            f"{f['final_update_ms']['median']:.2f}",
            f"{f['neck_head_ms']['median']:.2f}",
            _mm(f["T_Tot_ms"]),
            _mm(f["dense_T_Tot_ms"]),
            f"{len(f['missed_slots'])} of {k}",
        ]  # fmt: skip
        for f in doc["frames"]
    ]
    lines += columns(rows, "<>><>><<<")
    lines.append(
        f"T_Tot streaming {_mm(doc['T_Tot_streaming_ms'])} ms vs dense full scan "
        f"{_mm(doc['T_Tot_dense_reference_ms'])} ms: ratio of the medians "
        f"{doc['T_Tot_ratio_streaming_over_dense']:.3f} (measured, {doc['backend']} on "
        f"{doc['device']}); {plural(doc['missed_slots'], 'scanline update')} "
        f"{doc['missed_slots_meaning']}"
    )
    notes = latency_notes(doc, modelled) if modelled is not None else doc.get("notes", [])
    return "\n".join(lines + [f"note: {n}" for n in notes])
