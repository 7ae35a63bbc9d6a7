"""``run`` / ``energy`` on a tiny deployment: outputs, the Table VII JSON, and bad input."""

from __future__ import annotations

import json
import shutil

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
    assert f0["T_Tot_ms"] >= scan_ms and f0["dense_T_Tot_ms"] >= scan_ms
    # an existing, non-empty output is never merged into, only replaced with force
    with pytest.raises(UserError, match="--force"):
        run_deployment(tiny_deploy, sim_data, out, frames=1, progress=False)
    run_deployment(tiny_deploy, sim_data, out, frames=1, progress=False, force=True)
    assert [p.name for p in (out / "data").iterdir()] == ["000000.txt"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp dirs left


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
