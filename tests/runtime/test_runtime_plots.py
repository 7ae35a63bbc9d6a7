"""BEV pictures: only boxes above the display threshold are drawn, and the title says so."""

from __future__ import annotations

import numpy as np

from snn_deploy.models.decode import Detection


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
    assert "shown 2 of 4 decoded boxes (score >= 0.3)" in ax.get_title()
    red = [ln for ln in ax.get_lines() if ln.get_color() == "tab:red" and len(ln.get_xdata())]
    assert len(red) == 2
    labels = [t.get_text() for t in ax.texts]
    assert labels == ["Car 0.90", "Car 0.50"]
