"""``run`` / ``energy`` on a tiny deployment: outputs, the Table VII JSON, and bad input."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from cli_runner import cli

from snn_deploy.errors import UserError


def test_run_writes_kitti_results_pngs_and_the_latency_ratio(tiny_deploy, sim_data, tmp_path):
    from snn_deploy.data.labels import parse_label_file
    from snn_deploy.runtime.run import run_deployment

    out = tmp_path / "run"
    s = run_deployment(tiny_deploy, sim_data, out, frames=2, progress=False)
    assert sorted(p.name for p in (out / "data").iterdir()) == ["000000.txt", "000001.txt"]
    for p in (out / "data").iterdir():
        for obj in parse_label_file(p):
            assert obj.score is not None and obj.cls in ("Car", "Pedestrian")
    assert (out / "bev_000000.png").stat().st_size > 0
    assert (out / "latency_pipeline.png").stat().st_size > 0
    doc = json.loads((out / "run.json").read_text())
    assert doc["T_Tot_ratio_streaming_over_dense"] == pytest.approx(s.ratio)
    f0 = doc["frames"][0]
    assert len(f0["update_ms"]) == 8
    scan_ms = 8 * doc["scanline_period_ms"]
    assert f0["T_Tot_ms"]["min"] >= scan_ms and f0["dense_T_Tot_ms"]["min"] >= scan_ms
    # an existing, non-empty output is never merged into, only replaced with force
    with pytest.raises(UserError, match="--force"):
        run_deployment(tiny_deploy, sim_data, out, frames=1, progress=False)
    run_deployment(tiny_deploy, sim_data, out, frames=1, progress=False, force=True)
    assert [p.name for p in (out / "data").iterdir()] == ["000000.txt"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp dirs left


def test_run_times_each_frame_repeats_times_and_reports_median_min_max(
    tiny_deploy, sim_data, tmp_path, monkeypatch
):
    from snn_deploy.runtime import run as run_mod
    from snn_deploy.runtime.stream import SplitRuntime

    calls = []
    real = SplitRuntime.run_frame
    monkeypatch.setattr(
        SplitRuntime, "run_frame", lambda self, *a, **k: calls.append(1) or real(self, *a, **k)
    )
    s = run_mod.run_deployment(tiny_deploy, sim_data, tmp_path / "r", frames=2, repeats=4,
                               progress=False)  # fmt: skip
    assert len(calls) == 2 * 4
    doc = json.loads((tmp_path / "r" / "run.json").read_text())
    assert doc["repeats"] == 4
    timed = ("encode_ms", "update_mean_ms", "final_update_ms", "neck_head_ms", "T_BbTot_ms",
             "T_Tot_ms", "dense_backbone_ms", "dense_neck_head_ms", "dense_T_Tot_ms")  # fmt: skip
    for f in doc["frames"]:
        for key in timed:
            assert set(f[key]) == {"median", "min", "max"}, key
            assert f[key]["min"] <= f[key]["median"] <= f[key]["max"], key
    top = doc["T_Tot_streaming_ms"]
    assert top["median"] == pytest.approx(
        np.median([f["T_Tot_ms"]["median"] for f in doc["frames"]])
    )
    assert top["min"] == min(f["T_Tot_ms"]["min"] for f in doc["frames"])
    assert top["max"] == max(f["T_Tot_ms"]["max"] for f in doc["frames"])
    assert doc["T_Tot_ratio_streaming_over_dense"] == pytest.approx(
        top["median"] / doc["T_Tot_dense_reference_ms"]["median"]
    )
    assert s.ratio == pytest.approx(doc["T_Tot_ratio_streaming_over_dense"])
    assert set(doc["load_average"]) == {"load_1min", "cores", "high"}
    assert doc["torch_threads"] == 1


def test_run_times_on_the_threads_asked_and_restores_torch_s(tiny_deploy, sim_data, tmp_path):
    import torch

    from snn_deploy.runtime.run import run_deployment

    before = torch.get_num_threads()
    torch.set_num_threads(3)
    try:
        run_deployment(tiny_deploy, sim_data, tmp_path / "r", frames=1, repeats=1, threads=2,
                       progress=False)  # fmt: skip
        assert json.loads((tmp_path / "r" / "run.json").read_text())["torch_threads"] == 2
        assert torch.get_num_threads() == 3
    finally:
        torch.set_num_threads(before)
    with pytest.raises(UserError, match="--threads"):
        run_deployment(tiny_deploy, sim_data, tmp_path / "q", frames=1, threads=0, progress=False)
    assert not (tmp_path / "q").exists()


def test_spread_is_the_median_with_min_and_max():
    from snn_deploy.runtime.run import spread

    assert spread([3.0, 1.0, 10.0]) == {"median": 3.0, "min": 1.0, "max": 10.0}
    assert spread([4.0, 1.0, 2.0, 10.0])["median"] == 3.0


def test_repeats_out_of_range_is_refused(tiny_deploy, sim_data, tmp_path, capsys):
    code, _, err = cli(["run", tiny_deploy, "--data", sim_data, "--repeats", 0, "-o",
                        tmp_path / "o"], capsys)  # fmt: skip
    assert code != 0 and "--repeats" in err
    assert not (tmp_path / "o").exists()


def _doc(streaming, dense, update, load=None, realtime=False):
    return {"scanline_period_ms": 6.25, "num_scanlines": 16, "update_mean_ms": {"median": update},
            "T_Tot_streaming_ms": {"median": streaming},
            "T_Tot_dense_reference_ms": {"median": dense}, "realtime": realtime,
            "load_average": load or {"load_1min": 0.2, "cores": 2, "high": False}}  # fmt: skip


def test_notes_explain_a_streaming_t_tot_above_the_dense_reference():
    from snn_deploy.runtime.run import latency_notes

    assert latency_notes(_doc(101.0, 102.0, 0.5)) == []  # faster: nothing to explain
    slow = latency_notes(_doc(365.0, 127.0, 20.5))
    assert "measured on this CPU" in slow[0] and "20.50 ms (median) against its 6.25 ms" in slow[0]
    assert "queue" in slow[0] and "265.0 ms after" in slow[0]
    assert "snn-deploy energy" in slow[1]
    fits = latency_notes(_doc(110.0, 102.0, 2.0))
    assert "fits its 6.25 ms slot" in fits[0] and "final update" in fits[0]
    modelled = latency_notes(_doc(365.0, 127.0, 20.5), modelled=("Loihi 2", 0.04, 0))
    assert len(modelled) == 2
    assert "Modelled on Loihi 2" in modelled[1] and "0.040 ms per scanline and fits" in modelled[1]
    late = latency_notes(_doc(365.0, 127.0, 20.5), modelled=("Loihi 2", 9.0, 3))
    assert "does not fit" in late[1]
    busy = latency_notes(_doc(101.0, 102.0, 0.5, {"load_1min": 5.3, "cores": 2, "high": True}))
    assert busy == [
        "The load average was 5.3 on 2 cores while timing: other processes shared the CPU, "
        "so the wall times include waiting for it."
    ]


def test_load_average_is_high_from_one_process_per_core(monkeypatch):
    from snn_deploy.runtime import run as run_mod

    monkeypatch.setattr(run_mod.os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    monkeypatch.setattr(run_mod.os, "getloadavg", lambda: (1.9, 0.0, 0.0))
    assert run_mod.load_average() == {"load_1min": 1.9, "cores": 2, "high": False}
    monkeypatch.setattr(run_mod.os, "getloadavg", lambda: (2.0, 0.0, 0.0))
    assert run_mod.load_average()["high"]


@pytest.mark.parametrize("realtime", [False, True])
def test_missed_slots_say_would_miss_unless_paced(tiny_deploy, sim_data, tmp_path, capsys,
                                                  realtime):  # fmt: skip
    args = ["run", tiny_deploy, "--data", sim_data, "--frames", 1, "--repeats", 1, "-o",
            tmp_path / "o"] + (["--realtime"] if realtime else [])  # fmt: skip
    code, out, err = cli(args, capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "o" / "run.json").read_text())
    if realtime:
        assert "would miss" not in out and "missed the sensor's slot (scanlines paced" in out
        assert doc["missed_slots_meaning"].startswith("missed the sensor's slot")
    else:
        assert "would miss at the sensor's rate (scanlines not paced" in out
        assert "scanline slots" not in out  # an update misses a slot; a slot misses nothing
        assert "missed slot" not in out
        assert doc["missed_slots_meaning"].startswith("would miss at the sensor's rate")
    assert "median (min-max) of 1 timed run per frame" in out


def test_energy_json_has_table_vii_rows(tiny_deploy, sim_data, tmp_path, capsys):
    png = tmp_path / "e.png"
    code, out, err = cli(
        ["energy", tiny_deploy, "--data", sim_data, "--frames", 1, "--format", "json",
         "--plot", png], capsys,
    )  # fmt: skip
    assert code == 0, err
    doc = json.loads(out)  # only JSON on stdout
    rows = doc["targets"]
    assert set(rows) == {"loihi2", "agx-orin-15w", "rtx2080", "cpu"}
    for row in rows.values():
        for key in ("T_Bb", "T_BbTot", "E_dyn", "EDP", "SynOps"):
            assert row[key]["basis"] in ("measured", "modelled", "n/a"), key
        assert row["EDP"]["value"] == pytest.approx(
            row["E_dyn"]["value"] * row["T_BbTot"]["value"] / 1e3
        )
    assert rows["cpu"]["T_Bb"]["basis"] == "measured"
    assert rows["loihi2"]["T_Bb"]["basis"] == "modelled"
    # the spiking backbone costs less on Loihi 2 than run densely on the GPUs
    assert rows["loihi2"]["E_dyn"]["value"] < rows["agx-orin-15w"]["E_dyn"]["value"]
    assert set(doc["dense_reference"]) == {"agx-orin-15w", "rtx2080", "cpu"}
    layers = doc["layers"]
    assert len(layers) == 4
    assert sum(lc["synops"] for lc in layers) == pytest.approx(rows["loihi2"]["SynOps"]["value"])
    assert layers[0]["macs"] > 0 and layers[0]["acs"] == 0  # graded input: MACs
    assert all(lc["macs"] == 0 for lc in layers[1:])  # binary spikes: ACs only
    vi = doc["table_vi"]["SCNet (streaming)"]
    assert vi["m_sensor_bytes"] < doc["table_vi"]["dense full-scan reference"]["m_sensor_bytes"]
    assert png.stat().st_size > 0


def test_energy_markdown_and_csv(tiny_deploy, sim_data, capsys):
    code, out, _ = cli(["energy", tiny_deploy, "--data", sim_data, "--frames", 1, "--format",
                        "csv", "--target", "loihi2", "--target", "cpu"], capsys)  # fmt: skip
    assert code == 0
    lines = out.strip().splitlines()
    assert lines[0].startswith("section,backbone,target,T_Bb_ms")
    assert {ln.split(",")[2] for ln in lines[1:]} == {"loihi2", "cpu"}


@pytest.fixture
def broken_copy(tiny_deploy, tmp_path):
    dst = tmp_path / "deploy"
    shutil.copytree(tiny_deploy, dst)
    return dst


@pytest.mark.parametrize("command", ["run", "energy"])
def test_changed_file_is_a_hash_error(broken_copy, sim_data, tmp_path, capsys, command):
    with open(broken_copy / "host.onnx", "ab") as fh:
        fh.write(b"\0")
    extra = ["-o", tmp_path / "o"] if command == "run" else []
    code, _, err = cli([command, broken_copy, "--data", sim_data, "--frames", 1, *extra], capsys)
    assert code == 1
    assert "host.onnx" in err and "sha256" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["run", "energy"])
def test_missing_file_is_named(broken_copy, sim_data, tmp_path, capsys, command):
    (broken_copy / "backbone.net").unlink()
    extra = ["-o", tmp_path / "o"] if command == "run" else []
    code, _, err = cli([command, broken_copy, "--data", sim_data, "--frames", 1, *extra], capsys)
    assert code == 1
    assert "backbone.net" in err and "missing" in err


def test_target_file_with_a_missing_field(tiny_deploy, sim_data, tmp_path, capsys):
    from snn_deploy.targets import load_target

    bad = tmp_path / "orin.yaml"
    text = load_target("agx-orin-15w").path.read_text()
    bad.write_text(text.replace("  dynamic_w:", "  dynamic_watts:"))
    code, _, err = cli(["energy", tiny_deploy, "--data", sim_data, "--target", bad], capsys)
    assert code == 1
    assert "power.dynamic_w" in err and str(bad) in err


def test_energy_json_shaped_alike_for_a_deploy_and_a_netx_file(tiny_deploy, sim_data, tmp_path,
                                                               capsys):  # fmt: skip
    """One schema for ``energy``: every target row has the same keys, and T_Bb, T_BbTot, E_dyn,
    EDP and SynOps are ``{value, unit, basis}``, for a DEPLOY and for its backbone.net alike."""
    from snn_deploy.deploy import load_deployment
    from snn_deploy.runtime.session import open_deployment

    session = open_deployment(tiny_deploy, sim_data)
    dep = load_deployment(tiny_deploy)
    npy = tmp_path / "in.npy"
    np.save(npy, dep.graded_input(session.encode(session.dataset.load(session.frame_ids(1)[0]))))
    docs = []
    for args in (
        [tiny_deploy, "--data", sim_data, "--frames", 1],
        [dep.backbone, "--input", npy, "--input-message-bits", dep.input_message_bits],
    ):
        code, out, err = cli(["energy", *args, "--target", "loihi2", "--format", "json"], capsys)
        assert code == 0, err
        docs.append(json.loads(out)["targets"]["loihi2"])
    deploy_row, netx_row = docs
    assert sorted(deploy_row) == sorted(netx_row)
    modelled = ["basis", "range", "unit", "value"]  # a modelled figure carries its range
    for key, fields in (("T_Bb", modelled), ("T_BbTot", modelled), ("E_dyn", modelled),
                        ("EDP", modelled), ("SynOps", ["basis", "unit", "value"])):  # fmt: skip
        assert sorted(deploy_row[key]) == sorted(netx_row[key]) == fields, key
        assert deploy_row[key]["unit"] == netx_row[key]["unit"], key


def test_run_device_checked_at_the_cli(tiny_deploy, sim_data, tmp_path, capsys, monkeypatch):
    """``run --device cuda:1`` on a machine with one CUDA device: refused by the CLI's one
    ``check_device`` before any work, nothing written."""
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    out = tmp_path / "o"
    code, _, err = cli(["run", tiny_deploy, "--data", sim_data, "-o", out, "--device", "cuda:1"],
                       capsys)  # fmt: skip
    assert code == 1 and "--device cuda:1: this machine has 1 CUDA device" in err
    assert not out.exists()
