"""Pictures that read right: BEV boxes above the display threshold, "top K of N" in the title, a
colourbar and a legend outside the scene; energy.png's T_BbTot on a linear axis from 0."""

from __future__ import annotations

import numpy as np

from snn_deploy.data.labels import box_corners_lidar
from snn_deploy.models.decode import Detection


def _saved(monkeypatch):
    import matplotlib.figure

    saved = []
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda fig, *a, **k: saved.append(fig))
    return saved


def test_bev_draws_boxes_above_the_threshold_and_counts_them(tmp_path, monkeypatch):
    import matplotlib.figure

    from snn_deploy.runtime.plots import plot_bev

    saved = []
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda fig, *a, **k: saved.append(fig))
    dets = [Detection("Car", s, np.array([10.0 + 5 * i, 0.0, -1.0, 4.0, 1.8, 1.5, 0.0]))
            for i, s in enumerate((0.9, 0.5, 0.2, 0.1))]  # fmt: skip
    truth = [np.array([10.0, 0.0, -1.0, 4.0, 1.8, 1.5, 0.0])]
    points = np.zeros((5, 4), np.float32)
    plot_bev(tmp_path / "b.png", points, dets, truth, (0, 70), (-40, 40), title="frame 0",
             score_threshold=0.3)  # fmt: skip
    ax = saved[-1].axes[0]
    assert "shown 2 of 4 detections (score >= 0.3)" in ax.get_title()
    assert "boxes" not in ax.get_title()  # one detection per box: nothing to tell apart
    red = [ln for ln in ax.get_lines() if ln.get_color() == "tab:red" and len(ln.get_xdata())]
    assert len(red) == 2
    labels = [t.get_text() for t in ax.texts]
    assert labels == ["Car 0.90", "Car 0.50"]


def test_bev_title_says_top_k_of_n_with_a_colourbar_and_the_legend_outside(tmp_path, monkeypatch):
    from snn_deploy.runtime.plots import plot_bev

    saved = _saved(monkeypatch)
    dets = [Detection("Car", 0.9, np.array([10.0, 0.0, -1.0, 4.0, 1.8, 1.5, 0.0]))]
    rng = np.random.default_rng(0)
    points = np.c_[rng.uniform(0, 70, (500, 2)) - [0, 35], rng.uniform(-2, 1, (500, 2))]
    plot_bev(tmp_path / "b.png", points, dets, [], (0, 70), (-40, 40), score_threshold=0.3,
             peaks=412, top_k=60)  # fmt: skip
    fig = saved[-1]
    ax = fig.axes[0]
    assert ax.get_title().startswith("decoded the top 60 of 412 heatmap peaks: shown 1 of 1")
    bars = [a for a in fig.axes if a is not ax]
    assert len(bars) == 1 and bars[0].get_ylabel().startswith("point height z [m]")
    fig.canvas.draw()
    legend = ax.get_legend().get_window_extent()
    scene = ax.get_window_extent()
    assert legend.y1 <= scene.y0  # below the scene, hiding nothing
    plot_bev(tmp_path / "b.png", points, dets, [], (0, 70), (-40, 40), peaks=12, top_k=60)
    assert saved[-1].axes[0].get_title().startswith("decoded all 12 heatmap peaks")


def _report(rows):
    def fig(v, basis):
        return {"value": v, "unit": "", "basis": basis}

    out = {}
    for name, e, t, scan, basis in rows:
        out[name] = {"backbone": name, "target": "t", "E_dyn": fig(e, basis),
                     "T_BbTot": fig(t, basis), "pipeline": {"scan_ms": scan}}  # fmt: skip
    return {"targets": out, "dense_reference": {}, "baselines": {}}


def test_energy_png_shows_what_follows_the_scan_and_says_what_is_measured(tmp_path, monkeypatch):
    """The Loihi rows end a fraction of a millisecond after a 100 ms scan, a CPU row seconds
    later: the T_BbTot panel draws what follows the scan on a log axis (the scan in its
    labels and title); bars are hatched where modelled, with a legend and error bars from a
    figure's range; a netx file (no scan) and an assumed activity say so."""
    from snn_deploy.cost.tables import plot_report

    saved = _saved(monkeypatch)
    report = _report([("a", 0.2, 100.14, 100.0, "modelled"), ("b", 280.0, 101.55, 100.0,
                      "measured")])  # fmt: skip
    report["targets"]["a"]["E_dyn"]["range"] = [0.1, 0.3]
    plot_report(report, tmp_path / "e.png")
    fig = saved[-1]
    ax_e, ax_t = fig.axes
    assert ax_t.get_yscale() == "log" and ax_e.get_yscale() == "log"
    assert "log scale" in ax_e.get_ylabel() and "T_scan" in ax_t.get_ylabel()
    bars = ax_t.patches
    assert [round(b.get_height(), 6) for b in bars] == [0.14, 1.55]
    assert bars[0].get_hatch() == "//" and not bars[1].get_hatch()  # modelled vs measured
    assert [t.get_text() for t in ax_t.texts] == ["100 + 0.14", "100 + 1.55"]
    assert "scan (100 ms)" in ax_t.get_title()
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend == ["measured", "modelled"]
    caps = [line for line in ax_e.lines if len(line.get_ydata())]  # error bar caps
    assert sorted(round(float(y), 6) for c in caps for y in c.get_ydata()) == [0.1, 0.3, 280, 280]
    netx = _report([("n", 0.2, 2.4, 0.0, "modelled")])
    netx["network"] = {"activity": {"description": "0.1 of every layer's neurons"}}
    plot_report(netx, tmp_path / "n.png")
    fig = saved[-1]
    assert "scan" not in fig.axes[1].get_title() and "ASSUMED" in fig.texts[0].get_text()


def test_count_peaks_is_what_the_decoder_ranks_its_top_k_from():
    from snn_deploy.models.decode import DecodeConfig, decode_head_outputs
    from snn_deploy.runtime.stream import count_peaks

    rng = np.random.default_rng(1)
    shape = (1, 2, 12, 12)
    heads = {"heatmap": rng.normal(size=shape).astype(np.float32),
             "offset": np.zeros(shape, np.float32), "z": np.zeros((1, 1, 12, 12), np.float32),
             "dims": np.zeros((1, 3, 12, 12), np.float32),
             "rot": np.stack([np.zeros((12, 12)), np.ones((12, 12))])[None].astype(np.float32),
             "iou": np.zeros((1, 1, 12, 12), np.float32)}  # fmt: skip
    n = count_peaks(heads["heatmap"], 3)
    everything = DecodeConfig(("Car", "Ped"), 0.0, 0.0, 1.0, 1.0, top_k=10_000, score_threshold=0)
    assert 0 < n < 2 * 12 * 12
    assert len(decode_head_outputs(heads, everything)[0]) == n


def test_bev_labels_are_readable_beside_their_box_and_cover_no_other_label(tmp_path, monkeypatch):
    from snn_deploy.runtime.plots import LABEL_FONT_PT, LEADER_COLOUR, plot_bev

    saved = _saved(monkeypatch)
    box = np.array([10.0, 0.0, -1.0, 0.8, 0.8, 1.7, 0.0])
    shift = np.array([1.0, 0, 0, 0, 0, 0, 0])
    # three boxes on top of each other: a label right of the first, left of the second, none
    # for the third (both its places are taken); a fourth box well away gets its own
    dets = [Detection("Pedestrian", 0.6, box), Detection("Pedestrian", 0.5, box + 0.3 * shift),
            Detection("Pedestrian", 0.45, box + 0.1 * shift),
            Detection("Pedestrian", 0.4, box + 6.0 * shift)]  # fmt: skip
    plot_bev(tmp_path / "b.png", np.zeros((3, 4)), dets, [], (0, 70), (-40, 40))
    fig = saved[-1]
    ax = fig.axes[0]
    texts = ax.texts
    assert [t.get_text() for t in texts] == ["Ped 0.60", "Ped 0.50", "Ped 0.40"]
    legend = ax.get_legend().get_texts()[1].get_text()
    assert legend == "predicted, score >= 0 (4; 3 labelled)"
    assert all(t.get_fontsize() >= LABEL_FONT_PT >= 8 for t in texts)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    # a canvas of its own: a closed figure keeps no Agg canvas on every matplotlib version
    renderer = FigureCanvasAgg(fig).get_renderer()
    extents = [t.get_window_extent(renderer) for t in texts]
    scene = ax.get_window_extent(renderer)
    assert all(scene.x0 <= e.x0 and e.x1 <= scene.x1 for e in extents)
    assert not any(a.overlaps(b) for i, a in enumerate(extents) for b in extents[i + 1 :])
    # each label is joined to a corner of its own box by a leader line
    leaders = [ln for ln in ax.get_lines() if ln.get_color() == LEADER_COLOUR]
    assert len(leaders) == 3
    for det, line, text in zip([dets[0], dets[1], dets[3]], leaders, texts, strict=True):
        c = box_corners_lidar(det.box)[:4]
        start = (line.get_xdata()[0], line.get_ydata()[0])
        assert any(np.allclose(start, (-y, x)) for x, y in c[:, :2])
        assert np.allclose((line.get_xdata()[1], line.get_ydata()[1]), text.get_position())


def test_bev_counts_the_true_boxes_it_draws_and_says_the_frames_total(tmp_path, monkeypatch):
    from snn_deploy.runtime.plots import bev_counts, plot_bev

    saved = _saved(monkeypatch)
    inside = np.array([10.0, 0.0, -1.0, 4.0, 1.8, 1.5, 0.0])
    behind = np.array([-5.0, 0.0, -1.0, 4.0, 1.8, 1.5, 0.0])  # x < 0: outside the window
    far_left = np.array([20.0, 45.0, -1.0, 4.0, 1.8, 1.5, 0.0])  # y > 40
    counts = bev_counts([], [inside, behind, far_left], (0, 70), (-40, 40), 0.3)
    assert len(counts["truth_in_view"]) == 1 and counts["truth_total"] == 3
    plot_bev(tmp_path / "b.png", np.zeros((3, 4)), [], [inside, behind, far_left], (0, 70),
             (-40, 40))  # fmt: skip
    ax = saved[-1].axes[0]
    green = [ln for ln in ax.get_lines() if ln.get_color() == "tab:green" and len(ln.get_xdata())]
    assert len(green) == 1
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[0] == "ground truth (1 in view of 3)"
    plot_bev(tmp_path / "b.png", np.zeros((3, 4)), [], [inside], (0, 70), (-40, 40))
    assert saved[-1].axes[0].get_legend().get_texts()[0].get_text() == "ground truth (1)"


def test_bev_draws_two_classes_at_one_cell_as_one_box_with_both_labels(tmp_path, monkeypatch):
    from snn_deploy.runtime.plots import plot_bev

    saved = _saved(monkeypatch)
    person = np.array([12.0, 3.0, -1.0, 0.8, 0.7, 1.7, 0.0])
    car = np.array([30.0, -5.0, -1.0, 4.0, 1.8, 1.5, 0.0])
    dets = [Detection("Pedestrian", 0.6, person), Detection("Car", 0.55, car),
            Detection("Cyclist", 0.5, person.copy()), Detection("Car", 0.1, car + 10)]  # fmt: skip
    plot_bev(tmp_path / "b.png", np.zeros((3, 4)), dets, [], (0, 70), (-40, 40),
             score_threshold=0.3, peaks=50, top_k=4)  # fmt: skip
    ax = saved[-1].axes[0]
    red = [ln for ln in ax.get_lines() if ln.get_color() == "tab:red" and len(ln.get_xdata())]
    assert len(red) == 2  # the person's box once, the car's
    assert [t.get_text() for t in ax.texts] == ["Ped 0.60 | Cyc 0.50", "Car 0.55"]
    title = ax.get_title()
    assert "shown 3 of 4 detections (score >= 0.3)" in title
    assert "on 2 boxes: classes that peak at one cell share its box" in title
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend[1] == "predicted, score >= 0.3 (3 on 2 boxes)"


def test_latency_pipeline_gives_the_full_scan_backbone_its_own_colour(tmp_path, monkeypatch):
    from matplotlib.colors import to_rgba

    from snn_deploy.runtime.plots import PIPELINE_COLOURS, LatencyRow, plot_latency_pipeline

    saved = _saved(monkeypatch)
    rows = [LatencyRow("streaming", 0.1, [(0.006, 0.01), (0.012, 0.016)], (0.1, 0.11),
                       (0.11, 0.12)),
            LatencyRow("dense", 0.1, [], (0.1, 0.102), (0.102, 0.115), full_scan=True)]  # fmt: skip
    plot_latency_pipeline(tmp_path / "l.png", rows, "t")
    ax = saved[-1].axes[0]
    bars = [c for c in ax.collections if len(c.get_paths())]
    # per row: scan, updates (none drawn for the dense row), backbone, neck + head
    final, dense_backbone = bars[2], bars[5]
    assert tuple(final.get_facecolor()[0]) == to_rgba(PIPELINE_COLOURS["final update"])
    full = PIPELINE_COLOURS["full-scan backbone (dense reference)"]
    assert tuple(dense_backbone.get_facecolor()[0]) == to_rgba(full)
    assert full != PIPELINE_COLOURS["final update"]
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == ["scan (accumulation)", "backbone update", "final update",
                      "full-scan backbone (dense reference)", "neck + head"]  # fmt: skip
