"""``verify_deployment``: the same SpikeCloud frames through Lava and the emulator, compared.

Per frame (the deployment's own recipe and schedule, opened by
``snn_deploy.runtime.session.open_deployment``)::

    SpikeCloud = encode_points(points, recipe.encoding, scanline)
    graded input (x, y, c, T) = deployment.graded_input(SpikeCloud)  (T = scanlines + flush steps)
    Lava:     netx.hdf5.Network(backbone.net, input_shape, input_message_bits, reset_interval,
              reset_offset) on Loihi2SimCfg(fixed_pt), RingBuffer input      -> u, v, s
    emulator: Emulator.from_network(the deployment's NetxNetwork).run(T, graded) -> u, v, s
    compare every layer's s, u, v at every step; the taps' spike sums over their windows;
    host.onnx(spike sums) -> decoded boxes, for both

Any difference is a mismatch; the report keeps counts per layer and in total, and the first
divergence (layer, step, neuron).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from snn_deploy.emulator.trace import Trace
from snn_deploy.errors import UserError
from snn_deploy.lava import run as lava_run  # by module: the tests replace run_netx there
from snn_deploy.models.decode import decode_head_outputs
from snn_deploy.parallel import Workers, absolute, map_frames
from snn_deploy.runtime.session import open_deployment
from snn_deploy.verify.compare import Divergence, compare_traces


@dataclass
class FrameReport:
    """One frame's comparison (counts of differing elements)."""

    frame: str
    num_steps: int
    layer_mismatches: list[dict[str, int]]
    layer_spikes: list[dict[str, int]]
    spike_sum_mismatches: list[int]
    box_mismatches: int
    detections: dict[str, int]
    first: Divergence | None
    lava_s: float
    emulator_s: float

    @property
    def total(self) -> int:
        return (
            sum(sum(m.values()) for m in self.layer_mismatches)
            + sum(self.spike_sum_mismatches)
            + self.box_mismatches
        )

    def as_dict(self) -> dict:
        return {
            "frame": self.frame,
            "num_steps": self.num_steps,
            "layers": [
                {"layer": i, "mismatches": m, **s}
                for i, (m, s) in enumerate(
                    zip(self.layer_mismatches, self.layer_spikes, strict=True)
                )
            ],
            "spike_sum_mismatches": self.spike_sum_mismatches,
            "box_mismatches": self.box_mismatches,
            "detections": self.detections,
            "total_mismatches": self.total,
            "first_divergence": None if self.first is None else self.first.as_dict(),
            "lava_seconds": round(self.lava_s, 3),
            "emulator_seconds": round(self.emulator_s, 3),
        }


@dataclass
class VerifyReport:
    deploy: str
    data: str
    variables: tuple[str, ...]
    frames: list[FrameReport] = field(default_factory=list)

    @property
    def total(self) -> int:
        return sum(f.total for f in self.frames)

    @property
    def first(self) -> tuple[str, Divergence] | None:
        for f in self.frames:
            if f.first is not None:
                return f.frame, f.first
        return None

    def per_layer(self) -> dict[str, int]:
        totals: dict[str, int] = {}
        for f in self.frames:
            for i, m in enumerate(f.layer_mismatches):
                totals[str(i)] = totals.get(str(i), 0) + sum(m.values())
        return totals

    def as_dict(self) -> dict:
        first = self.first
        return {
            "deploy": self.deploy,
            "data": self.data,
            "compared": list(self.variables) + ["spike_sums", "boxes"],
            "mismatches": self.per_layer(),
            "spike_sum_mismatches": sum(sum(f.spike_sum_mismatches) for f in self.frames),
            "box_mismatches": sum(f.box_mismatches for f in self.frames),
            "total_mismatches": self.total,
            "first_divergence": None
            if first is None
            else {"frame": first[0], **first[1].as_dict()},
            "frames": [f.as_dict() for f in self.frames],
        }


def tap_sums(trace: Trace, deployment) -> list[np.ndarray]:
    """Spike sums of every tap over its window of the schedule (Lava's (x, y, c) order)."""
    sums = []
    for tap, (a, b) in zip(deployment.taps, deployment.schedule.tap_windows, strict=True):
        s = trace.layers[tap.layer].s
        sums.append(np.asarray(s[..., a:b], np.int64).sum(axis=-1))
    return sums


def _box_mismatches(ref: list, cand: list) -> int:
    count = abs(len(ref) - len(cand))
    for d1, d2 in zip(ref, cand, strict=True):
        same = d1.cls == d2.cls and d1.score == d2.score and np.array_equal(d1.box, d2.box)
        count += 0 if same else 1
    return count


def verify_deployment(
    deploy_dir,
    data,
    frames: int | None = 1,
    split: str = "all",
    device: str = "cpu",
    mode: str = "dense",
    variables: tuple[str, ...] = ("u", "v", "s"),
    progress: bool = True,
    workers: Workers | None = None,
) -> VerifyReport:
    """Verify ``frames`` frames of ``data`` (see the module docstring); ``workers``: where the
    frames run (``snn_deploy.parallel``), the report in frame order whatever they are."""
    if "s" not in variables:
        raise UserError("verify compares spikes at least: variables must include 's'")
    session = open_deployment(deploy_dir, data, split=split, device=device)
    ids = session.frame_ids(frames, exact=True)  # --frames N past the split: refused
    report = VerifyReport(str(deploy_dir), str(data), tuple(variables))
    # Lava's per-step bar only where one process runs the frames (workers share one bar)
    serial = workers is None or workers.backend == "serial"
    work = VerifyFrame(deploy_dir, data, split, device, mode, tuple(variables),
                       progress and serial)  # fmt: skip
    report.frames.extend(map_frames(work, ids, workers, "verify", progress))
    return report


class VerifyFrame:
    """One frame through Lava and the emulator, compared -> its :class:`FrameReport`. The
    deployment, its emulator and host.onnx are opened at the first frame, in the process that
    runs it (a worker receives this object, not its state)."""

    def __init__(self, deploy_dir, data, split, device, mode, variables, progress=False) -> None:
        self.args = (absolute(deploy_dir), absolute(data), split, device, mode, variables)
        self.progress = progress

    def __getstate__(self) -> dict:
        return {"args": self.args, "progress": self.progress}

    @cached_property
    def _opened(self):
        deploy_dir, data, split, device, mode, _ = self.args
        session = open_deployment(deploy_dir, data, split=split, device=device)
        return session, session.deployment.emulator(device, mode)

    def __call__(self, fid: str) -> FrameReport:
        from tqdm import tqdm

        session, emulator = self._opened
        variables, progress = self.args[-1], self.progress
        deployment = session.deployment
        kwargs = deployment.netx_network_kwargs()  # the compiler's schedule: shape, bits, reset
        netx_path = kwargs.pop("net_config")
        frame = session.dataset.load(fid)
        cloud = session.encode(frame)
        graded = deployment.graded_input(cloud)  # (x, y, c, T) on the schedule's steps
        num_steps = graded.shape[-1]
        t0 = time.perf_counter()
        # Lava builds, compiles and starts its processes before the first step (the longest
        # part of a small frame), then steps: its own bar shows the steps and the time taken
        # (every report drawn: they come from run_netx's watcher, a few per second at most)
        with tqdm(total=num_steps, desc=f"  lava, frame {fid}", unit="step", file=sys.stderr,
                  leave=False, disable=not progress, mininterval=0) as steps:  # fmt: skip
            lava = lava_run.run_netx(
                netx_path, num_steps, input_spikes=graded, record=variables,
                on_step=lambda n, bar=steps: bar.update(n - bar.n), **kwargs,
            )  # fmt: skip
        t1 = time.perf_counter()
        emu = emulator.run(num_steps, input_spikes=graded, record=variables)
        t2 = time.perf_counter()
        comp = compare_traces(lava.trace, emu, variables)
        sums_lava, sums_emu = tap_sums(lava.trace, deployment), tap_sums(emu, deployment)
        sum_mismatch = [
            int(np.count_nonzero(a != b)) for a, b in zip(sums_lava, sums_emu, strict=True)
        ]
        dets = {}
        for name, sums in (("lava", sums_lava), ("emulator", sums_emu)):
            head = session.host([s.transpose(2, 0, 1) for s in sums])  # (x, y, c) -> (C, X, Y)
            dets[name] = decode_head_outputs(head, session.decode)[0]
        return FrameReport(
            frame=fid,
            num_steps=num_steps,
            layer_mismatches=[c.mismatches for c in comp.layers],
            layer_spikes=[
                {"spikes_lava": c.spikes_reference, "spikes_emulator": c.spikes_candidate}
                for c in comp.layers
            ],
            spike_sum_mismatches=sum_mismatch,
            box_mismatches=_box_mismatches(dets["lava"], dets["emulator"]),
            detections={k: len(v) for k, v in dets.items()},
            first=comp.first,
            lava_s=t1 - t0,
            emulator_s=t2 - t1,
        )


def describe_failure(report: VerifyReport) -> str:
    """The one-line reason of a failed verification (first divergence first)."""
    first = report.first
    where = ""
    if first is not None:
        where = f"; first divergence in frame {first[0]}: {first[1].describe()}"
    return f"{report.total} mismatch(es) between Lava and the emulator{where}"
