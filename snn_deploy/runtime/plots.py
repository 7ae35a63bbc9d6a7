"""Pictures of a run: the BEV scene with predicted and true boxes, and the latency pipeline
(paper Fig. 3: scan time, per-scanline backbone updates, the final update, neck and head)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from snn_deploy.data.labels import box_corners_lidar
from snn_deploy.fsutil import save_figure
from snn_deploy.wording import plural


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


MAX_LABELS = 12
"""Score labels on a BEV picture: the best boxes' only, so the scene stays readable."""

LABEL_FONT_PT = 8
LEADER_PT = 10  # a label's distance from its box on the page, whatever the scene's scale
LEADER_COLOUR = "darkred"  # the line from a label to its box (boxes are "tab:red")


def in_view(box: np.ndarray, x_range: tuple[float, float], y_range: tuple[float, float]) -> bool:
    """Whether a LiDAR box's centre lies in the drawn window (the BEV grid): what the picture
    shows and counts."""
    return x_range[0] <= box[0] < x_range[1] and y_range[0] <= box[1] < y_range[1]


def boxes_of(detections: Sequence) -> list[list]:
    """Detections grouped by their box, best score first: the decoder keeps every class's peak
    at a cell (top K over class x position, as CenterPoint decodes), and the regression at one
    cell is one box, so a pedestrian and a cyclist peak at the same cell lie on one box."""
    groups: dict[bytes, list] = {}
    for det in detections:
        groups.setdefault(np.asarray(det.box, np.float64).tobytes(), []).append(det)
    return list(groups.values())


def box_label(group: Sequence) -> str:
    """``Ped 0.41 | Cyc 0.33``: every class decoded on one box, each with its score."""
    return " | ".join(f"{d.cls[:3]} {d.score:.2f}" for d in group)


def bev_counts(
    predicted: Sequence,
    truth: Sequence[np.ndarray],
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    score_threshold: float,
) -> dict:
    """What a BEV picture draws and says: the detections at or above ``score_threshold``, the
    boxes they lie on, and the true boxes in view (of all in the frame)."""
    shown = [d for d in predicted if d.score >= score_threshold]
    return {
        "decoded": len(predicted),
        "shown": shown,
        "boxes": boxes_of(shown),
        "truth_in_view": [b for b in truth if in_view(b, x_range, y_range)],
        "truth_total": len(truth),
    }


def _title_count(counts: dict, score_threshold: float) -> str:
    shown, boxes = len(counts["shown"]), len(counts["boxes"])
    text = (
        f"shown {shown} of {plural(counts['decoded'], 'detection')} (score >= {score_threshold:g})"
    )
    if boxes < shown:
        text += (
            f"\non {plural(boxes, 'box', 'boxes')}: classes that peak at one cell share its box, "
            "labelled with each class and score"
        )
    return text


def _truth_legend(counts: dict) -> str:
    n, total = len(counts["truth_in_view"]), counts["truth_total"]
    return f"ground truth ({n})" if n == total else f"ground truth ({n} in view of {total})"


def _place_label(ax, renderer, group, placed: list) -> None:
    """Label a box beside it, joined to it by a leader line; on its other side where the first
    would cover another label or leave the scene; not at all where both would."""
    corners = box_corners_lidar(group[0].box)[:4]
    u, v = -corners[:, 1], corners[:, 0]  # the picture's axes: -y across, x up
    scene = ax.get_window_extent(renderer)
    to_page, from_page = ax.transData, ax.transData.inverted()
    for side in (1, -1):
        tip = int(np.argmax(side * u))
        page = to_page.transform((u[tip], v[tip])) + (side * LEADER_PT * ax.figure.dpi / 72, 0)
        at = tuple(float(c) for c in from_page.transform(page))
        text = ax.text(*at, box_label(group), color="tab:red", fontsize=LABEL_FONT_PT,
                       va="center", ha="left" if side > 0 else "right",
                       bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "tab:red",
                             "lw": 0.5, "alpha": 0.85})  # fmt: skip
        extent = text.get_window_extent(renderer).padded(3)
        inside = scene.x0 <= extent.x0 and extent.x1 <= scene.x1
        inside = inside and scene.y0 <= extent.y0 and extent.y1 <= scene.y1
        if inside and not any(extent.overlaps(e) for e in placed):
            placed.append(extent)
            ax.plot([u[tip], at[0]], [v[tip], at[1]], color=LEADER_COLOUR, lw=0.7)
            return
        text.remove()


def plot_bev(
    path: str | os.PathLike,
    points: np.ndarray,
    predicted: Sequence,
    truth: Sequence[np.ndarray],
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    title: str = "",
    score_threshold: float = 0.0,
    peaks: int | None = None,
    top_k: int | None = None,
) -> None:
    """Top view (LiDAR x up, y left): points coloured by height, true boxes (green),
    predictions (red, labelled with class and score); the legend and the colourbar outside the
    scene.

    ``predicted``: ``Detection``s (``.box``, ``.score``, ``.cls``), drawn where the score is at
    least ``score_threshold``; detections on one box (two classes at one heatmap cell) are one
    box whose label lists each class and score, and the title counts detections and boxes;
    ``peaks`` and ``top_k``: the heatmap peaks the decoder ranked and how many of them it kept
    (the title says "top K of N"); ``truth``: LiDAR boxes [x, y, z, l, w, h, yaw], drawn and
    counted where their centre lies in the window (the legend gives the frame's total too).
    """
    counts = bev_counts(predicted, truth, x_range, y_range, score_threshold)
    count = _title_count(counts, score_threshold)
    if peaks is not None and top_k is not None:
        ranked = f"the top {top_k} of {peaks}" if peaks > top_k else f"all {peaks}"
        count = f"decoded {ranked} heatmap peaks: {count}"
    title = f"{title}\n{count}" if title else count

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.6, 7.4))
    pts = np.asarray(points)
    keep = (
        (pts[:, 0] >= x_range[0]) & (pts[:, 0] < x_range[1])
        & (pts[:, 1] >= y_range[0]) & (pts[:, 1] < y_range[1])
    )  # fmt: skip
    pts = pts[keep]
    # BEV with x forward: plot -y on the horizontal axis so the left of the car is on the left
    cloud = ax.scatter(-pts[:, 1], pts[:, 0], s=0.3, c=pts[:, 2], cmap="viridis")
    for box in counts["truth_in_view"]:
        c = box_corners_lidar(box)[[0, 1, 2, 3, 0]]
        ax.plot(-c[:, 1], c[:, 0], color="tab:green", lw=1.5)
    for group in counts["boxes"]:  # best score first
        c = box_corners_lidar(group[0].box)[[0, 1, 2, 3, 0]]
        ax.plot(-c[:, 1], c[:, 0], color="tab:red", lw=1.2)
    ax.plot([], [], color="tab:green", label=_truth_legend(counts))
    boxes = len(counts["boxes"])
    on = "" if boxes == len(counts["shown"]) else f" on {plural(boxes, 'box', 'boxes')}"
    ax.plot([], [], color="tab:red", label=f"predicted, score >= {score_threshold:g} "
            f"({len(counts['shown'])}{on})")  # fmt: skip
    ax.set_xlim(-y_range[1], -y_range[0])
    ax.set_ylim(*x_range)
    ax.set_aspect("equal")
    ax.set_xlabel("-y (left <- -> right) [m]")
    ax.set_ylabel("x (forward) [m]")
    # below the axes, never over the scene
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize=8, frameon=False)
    fig.colorbar(cloud, ax=ax, shrink=0.8, pad=0.02, label="point height z [m] (LiDAR frame)")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    # labels last, once the layout is fixed, so that their extents on the page are final
    renderer = fig.canvas.get_renderer()
    placed: list = []
    for group in counts["boxes"][:MAX_LABELS]:
        _place_label(ax, renderer, group, placed)
    if len(placed) < boxes:  # the best scores that had room carry a label: say how many
        entry = ax.get_legend().get_texts()[1]
        entry.set_text(f"{entry.get_text()[:-1]}; {len(placed)} labelled)")
    try:
        save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)


@dataclass(frozen=True)
class LatencyRow:
    """One detector's time line in seconds from the start of the scan."""

    label: str
    scan_s: float
    updates: Sequence[tuple[float, float]]  # (start, finish) of each backbone update
    final: tuple[float, float]  # the final backbone update, or the full-scan backbone
    head: tuple[float, float]  # neck + head
    full_scan: bool = False  # ``final`` is a backbone run once over the whole scan


PIPELINE_COLOURS = {
    "scan (accumulation)": "tab:red",
    "backbone update": "tab:blue",
    "final update": "navy",
    "full-scan backbone (dense reference)": "tab:purple",
    "neck + head": "tab:green",
}
"""Legend entry -> colour of the latency pipeline's bars."""


def pipeline_legend(rows: Sequence[LatencyRow]) -> list[str]:
    """The legend entries of the bars ``rows`` draw, in the order of the time line."""
    drawn = {"scan (accumulation)", "neck + head"}
    drawn |= {"backbone update" for r in rows if r.updates}
    drawn |= {"final update" for r in rows if not r.full_scan}
    drawn |= {"full-scan backbone (dense reference)" for r in rows if r.full_scan}
    return [label for label in PIPELINE_COLOURS if label in drawn]


def plot_latency_pipeline(path: str | os.PathLike, rows: Sequence[LatencyRow], title: str) -> None:
    """Fig. 3-style pipeline: red scan, blue backbone updates, dark blue final update, purple
    full-scan backbone, green neck + head."""
    colour = PIPELINE_COLOURS
    plt = _plt()
    fig, ax = plt.subplots(figsize=(10, 1.0 + 1.1 * len(rows)))
    for i, r in enumerate(rows):
        y = len(rows) - 1 - i
        backbone = "full-scan backbone (dense reference)" if r.full_scan else "final update"
        ax.broken_barh([(0, r.scan_s)], (y + 0.55, 0.3), color=colour["scan (accumulation)"],
                       alpha=0.7)  # fmt: skip
        ax.broken_barh([(s, f - s) for s, f in r.updates], (y + 0.15, 0.3),
                       color=colour["backbone update"])  # fmt: skip
        ax.broken_barh([(r.final[0], r.final[1] - r.final[0])], (y + 0.15, 0.3),
                       color=colour[backbone])  # fmt: skip
        ax.broken_barh([(r.head[0], r.head[1] - r.head[0])], (y + 0.15, 0.3),
                       color=colour["neck + head"])  # fmt: skip
        ax.text(r.head[1], y + 0.3, f"  T_Tot {r.head[1] * 1e3:.1f} ms", va="center", fontsize=8)
    ax.set_yticks([len(rows) - 1 - i + 0.5 for i in range(len(rows))])
    ax.set_yticklabels([r.label for r in rows], fontsize=8)
    ax.set_xlabel("time from the start of the scan [s]")
    end = max(r.head[1] for r in rows)
    ax.set_xlim(0, end * 1.18)
    legend = pipeline_legend(rows)
    for label in legend:
        ax.broken_barh([], (0, 0), color=colour[label], label=label)
    ax.legend(loc="upper left", fontsize=7, ncol=len(legend))
    ax.set_ylim(0, len(rows) + 0.4)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    try:
        save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)
