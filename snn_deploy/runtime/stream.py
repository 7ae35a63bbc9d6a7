"""The split runtime: scanlines stream through the backbone, spike sums go to the host per scan.

Per frame::

    encode the points into a SpikeCloud (the deployment's recipe)
    backbone.reset()
    for each time step t of the schedule (scanline k's packet at step k * steps_per_scanline):
        spikes = backbone.step(payload_t)          # timed per scanline: the update
        for each tap: if t in its window: sums += spikes      (host side, streamed)
    after the last scanline: the flush steps        # the final update (Lava's delay only)
    host.onnx(spike sums) -> head outputs -> boxes  # neck + head, once per scan

Timing is wall-clock on this machine. Without ``realtime`` the scanlines arrive as fast as the
backbone takes them and the sensor's time line (``snn_deploy.timeline.streaming_pipeline``) is
laid over the measured update times; with ``realtime`` the runtime waits for each scanline's slot
(``(k + 1) * dt`` after the scan starts) and reports the updates that end after their slot.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from snn_deploy.deploy import Deployment
from snn_deploy.encoding.spikecloud import encode_points
from snn_deploy.errors import UserError
from snn_deploy.models.decode import decode_head_outputs, max_pool_keep, sigmoid
from snn_deploy.runtime.backends import Backbone, to_numpy
from snn_deploy.timeline import Pipeline, streaming_pipeline
from snn_deploy.wording import plural


class HostNetwork:
    """``host.onnx`` on onnxruntime: spike sums of the taps -> the six head outputs."""

    def __init__(self, path, threads: int = 1, classes: Sequence[str] | None = None) -> None:
        """``classes``: the decoder's (the recipe's ``model.classes``), one per heatmap channel
        of the graph; a graph with another count is refused."""
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(
                str(path), sess_options=opts, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own exception types
            raise UserError(f"{path}: onnxruntime cannot load it ({exc})") from None
        self.inputs = [i.name for i in self.session.get_inputs()]
        self.outputs = [o.name for o in self.session.get_outputs()]
        if classes is not None:
            _check_heatmap_classes(path, self.session.get_outputs(), classes)

    def __call__(self, spike_sums: Sequence[np.ndarray]) -> dict[str, np.ndarray]:
        if len(spike_sums) != len(self.inputs):
            raise UserError(f"host.onnx takes {len(self.inputs)} inputs, got {len(spike_sums)}")
        feeds = {
            name: np.ascontiguousarray(s, dtype=np.float32)[None]
            for name, s in zip(self.inputs, spike_sums, strict=True)
        }
        return dict(zip(self.outputs, self.session.run(None, feeds), strict=True))


def _check_heatmap_classes(path, outputs, classes: Sequence[str]) -> None:
    """The graph's heatmap has one channel per class the decoder names."""
    shape = next((o.shape for o in outputs if o.name == "heatmap"), None)
    if shape is None:
        raise UserError(f"{path}: the graph has no 'heatmap' output")
    channels = shape[1] if len(shape) == 4 else None
    if isinstance(channels, int) and channels != len(classes):
        raise UserError(
            f"{path}: the head's heatmap has {plural(channels, 'class channel')}, the deployment's "
            f"recipe.model.classes (manifest.json) names {len(classes)}: {', '.join(classes)}"
        )


@dataclass
class FrameRun:
    """One frame through the split deployment (times in seconds)."""

    frame_id: str
    detections: list
    spike_sums: list[np.ndarray]  # per tap, host layout (C, X, Y)
    update_s: list[float]  # per scanline: its backbone steps
    final_s: float  # the flush steps after the last scanline (0 without Lava's delay)
    head_s: float  # host.onnx + decoding
    encode_s: float
    pipeline: Pipeline
    realtime: bool = False
    timed_per_step: bool = True  # False: a whole-frame backend's time spread evenly over steps
    peaks: int = 0  # heatmap peaks the decoder took its top_k from
    steps: int = 0  # time steps the backbone ran (``frame_steps``)

    @property
    def t_tot_s(self) -> float:
        """End-to-end: scan accumulation + final update + neck and head (paper IV-C)."""
        return self.pipeline.t_bbtot_s + self.head_s

    @property
    def missed_slots(self) -> tuple[int, ...]:
        return self.pipeline.missed_slots


def frame_steps(deployment: Deployment, backbone: Backbone) -> int:
    """Time steps ``backbone`` runs per frame: the manifest's schedule with its flush steps
    where it keeps Lava's one step of delay per layer; without that delay every layer sees a
    scanline in the step that carries it, so the frame ends with the last scanline's steps and
    the final update is that scanline's one update (no flush steps)."""
    sched = deployment.schedule
    if backbone.delay_per_layer:
        return sched.num_steps
    return sched.num_scanlines * sched.steps_per_scanline


def tap_windows(deployment: Deployment, backbone: Backbone) -> list[tuple[int, int]]:
    """Steps each tap sums: the manifest's windows (Lava's delay), or, for a delay-free
    backbone, the steps that carry scanlines."""
    sched = deployment.schedule
    if backbone.delay_per_layer:
        return [tuple(w) for w in sched.tap_windows]
    return [(0, frame_steps(deployment, backbone))] * len(deployment.taps)


class SplitRuntime:
    """Streams frames through ``backbone`` and ``host``; see the module docstring.

    ``observer(payload, outputs)`` (optional) sees every step, e.g. a cost
    ``ActivityCounter``'s ``observe``.
    """

    def __init__(
        self,
        deployment: Deployment,
        backbone: Backbone,
        host: HostNetwork,
        encoding,
        decode_config,
        scanline_period_s: float,
        realtime: bool = False,
        observer=None,
    ) -> None:
        self.deployment = deployment
        self.backbone = backbone
        self.host = host
        self.encoding = encoding
        self.decode_config = decode_config
        self.dt = float(scanline_period_s)
        self.realtime = realtime
        self.observer = observer
        self.windows = tap_windows(deployment, backbone)
        # a whole-frame backbone records only the taps' spikes, unless an observer looks at
        # every layer: a KITTI-range frame's other records would be 2 GB
        self.read_layers = (
            None if observer is not None else sorted({t.layer for t in deployment.taps})
        )
        if realtime and not backbone.streams:
            raise UserError(f"the {backbone.name} backend cannot stream: drop --realtime")

    def encode(self, frame):
        return encode_points(frame.points, self.encoding, frame.scanline)

    def run_frame(self, frame, cloud=None) -> FrameRun:
        """One frame; ``cloud`` its SpikeCloud when the caller encoded it already."""
        t0 = time.perf_counter()
        if cloud is None:
            cloud = self.encode(frame)
        encode_s = time.perf_counter() - t0
        dep, sched = self.deployment, self.deployment.schedule
        payloads = dep.frame_payloads(cloud)[: frame_steps(dep, self.backbone)]
        sums = [np.zeros(t.shape, np.int64) for t in dep.taps]
        spl, k_lines = sched.steps_per_scanline, sched.num_scanlines
        step_end = np.zeros(len(payloads))  # wall time at the end of each step
        start_wall = {}

        def consume(t: int, outputs) -> None:
            if self.observer is not None:
                self.observer(payloads[t], [to_numpy(o) for o in outputs])
            for n, (tap, (a, b)) in enumerate(zip(dep.taps, self.windows, strict=True)):
                if a <= t < b:
                    sums[n] += to_numpy(outputs[tap.layer]).reshape(tap.shape).astype(np.int64)
            step_end[t] = time.perf_counter()

        self.backbone.reset()
        scan_start = time.perf_counter()
        if self.backbone.streams:
            for t, p in enumerate(payloads):
                k = t // spl
                if t % spl == 0 and k < k_lines:
                    if self.realtime:  # wait until scanline k is complete
                        _sleep_until(scan_start + (k + 1) * self.dt)
                    start_wall[k] = time.perf_counter()
                elif t == k_lines * spl:
                    start_wall["final"] = time.perf_counter()
                consume(t, self.backbone.step(p))
        else:
            self.backbone.run_frame(payloads, on_step=consume, layers=self.read_layers)
            # no per-step timing from a whole-frame run: spread its wall time over the steps
            total = time.perf_counter() - scan_start
            step_end = scan_start + total * np.arange(1, len(payloads) + 1) / len(payloads)
            for k in range(k_lines):
                start_wall[k] = scan_start + total * k * spl / len(payloads)
            start_wall["final"] = scan_start + total * k_lines * spl / len(payloads)
        update_s = [float(step_end[(k + 1) * spl - 1] - start_wall[k]) for k in range(k_lines)]
        # the steps after the last scanline's (none for a delay-free backbone)
        flushed = len(payloads) > k_lines * spl
        final_s = float(step_end[-1] - start_wall["final"]) if flushed else 0.0

        h0 = time.perf_counter()
        head = self.host(
            [s.reshape(t.shape).transpose(2, 0, 1) for s, t in zip(sums, dep.taps, strict=True)]
        )
        detections = decode_head_outputs(head, self.decode_config)[0]
        head_s = time.perf_counter() - h0
        peaks = count_peaks(head["heatmap"], self.decode_config.nms_kernel)

        if self.realtime:
            starts = tuple(start_wall[k] - scan_start for k in range(k_lines))
            finishes = tuple(step_end[(k + 1) * spl - 1] - scan_start for k in range(k_lines))
            final_start = start_wall.get("final", scan_start + finishes[-1]) - scan_start
            pipe = Pipeline(self.dt, k_lines, starts, finishes, final_start,
                            float(step_end[-1] - scan_start))  # fmt: skip
        else:
            pipe = streaming_pipeline(update_s, final_s, self.dt)
        return FrameRun(
            frame_id=frame.frame_id,
            detections=detections,
            spike_sums=[
                s.reshape(t.shape).transpose(2, 0, 1) for s, t in zip(sums, dep.taps, strict=True)
            ],
            update_s=update_s,
            final_s=final_s,
            head_s=head_s,
            encode_s=encode_s,
            pipeline=pipe,
            realtime=self.realtime,
            timed_per_step=self.backbone.streams,
            peaks=peaks,
            steps=len(payloads),
        )


def count_peaks(heatmap: np.ndarray, nms_kernel: int) -> int:
    """Cells of a [1, K, H, W] heatmap the decoder ranks for its ``top_k``: the local maxima of
    its max-pool NMS with a nonzero class probability (``decode_head_outputs``)."""
    prob = sigmoid(np.asarray(heatmap, dtype=np.float32))
    return int((max_pool_keep(prob, nms_kernel) & (prob > 0)).sum())


def _sleep_until(deadline: float) -> None:
    while True:
        left = deadline - time.perf_counter()
        if left <= 0:
            return
        time.sleep(min(left, 0.002) if left < 0.004 else left - 0.002)
