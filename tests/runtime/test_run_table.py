"""``run``'s table keeps its columns aligned whatever the width of a value."""

from __future__ import annotations

from snn_deploy.runtime.run import run_table


def _spread(v):
    return {"median": v, "min": v, "max": v}


def _frame(fid, t_tot, peaks):
    return {"frame": fid, "detections": 60, "heatmap_peaks": peaks, "top_k": 60,
            "update_mean_ms": _spread(4.0), "final_update_ms": _spread(16.0),
            "neck_head_ms": _spread(9.5), "T_Tot_ms": _spread(t_tot),
            "dense_T_Tot_ms": _spread(110.0), "missed_slots": [0]}  # fmt: skip


def _doc(frames, repeats=3, missed=1):
    return {"scanline_period_ms": 6.25, "num_scanlines": 16, "realtime": False,
            "scanline_period_source": "sensor.json", "repeats": repeats, "frames": frames,
            "T_Tot_streaming_ms": _spread(130.0), "T_Tot_dense_reference_ms": _spread(110.0),
            "T_Tot_ratio_streaming_over_dense": 1.2, "backend": "emulator", "device": "cpu",
            "missed_slots": missed, "missed_slots_meaning": "would miss at the sensor's rate",
            "notes": []}  # fmt: skip


def test_run_table_columns_line_up_when_a_value_widens():
    doc = _doc([_frame("000000", 131.5, 295), _frame("000001", 123456.7, 1234567)])
    lines = run_table(doc).splitlines()
    header, rows = lines[1], lines[2:4]
    # the column after the widened one ("T_Tot dense full scan") starts where its header does
    start = header.index("T_Tot dense full scan")
    assert all(r[start:].startswith("110.0 (110.0-110.0)") for r in rows), lines
    # a right-aligned column ends where its header ends
    end = header.index("peaks") + len("peaks")
    assert rows[0][:end].endswith(" 295") and rows[1][:end].endswith("1234567"), lines


def test_run_table_counts_read_in_their_number():
    one = run_table(_doc([_frame("0", 1.0, 1)], repeats=1, missed=1))
    assert "of 1 timed run per frame" in one and "; 1 scanline update would miss" in one
    many = run_table(_doc([_frame("0", 1.0, 1)], repeats=3, missed=2))
    assert "of 3 timed runs per frame" in many and "; 2 scanline updates would miss" in many
