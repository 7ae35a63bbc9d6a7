"""``energy DEPLOY`` prices the board the deployment was compiled for, unless told otherwise."""

from __future__ import annotations

import pytest
import torch

RECIPE = {
    "name": "board-tiny",
    "encoding": {
        "grid": {"x_range": [0.0, 4.0], "y_range": [-2.0, 2.0], "z_range": [-3.0, 1.0],
                 "dx": 0.25, "dy": 0.25},
        "encoding": "density",
        "dz": 0.5,
    },
    "model": {"num_blocks": 2, "channels": 4, "neck": "f2", "neck_channels": 4,
              "head": {"channels": 4}, "classes": ["Car", "Pedestrian"]},
}  # fmt: skip


@pytest.fixture(scope="module")
def board_deploy(tmp_path_factory):
    from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint
    from snn_deploy.data.simulator import simulate_dataset
    from snn_deploy.models.checkpoint import build_model, save_checkpoint
    from snn_deploy.recipe import load_recipe

    base = tmp_path_factory.mktemp("board")
    torch.manual_seed(0)
    ckpt = save_checkpoint(base / "tiny.pt", build_model(load_recipe(RECIPE)).eval(), RECIPE)
    out = base / "deploy"
    compile_checkpoint(str(ckpt), out, CompileOptions(target="oheo-gulch", progress=False))
    data = base / "sim"
    simulate_dataset(data, 1, seed=3)
    return out, data


def test_energy_of_a_deployment_prices_its_own_board(board_deploy):
    from snn_deploy.app.energy import deployment_report

    deploy, data = board_deploy
    doc = deployment_report(deploy, data, 1, progress=False)
    assert set(doc["targets"]) == {"oheo-gulch", "agx-orin-15w", "rtx2080", "cpu"}
    assert doc["network"]["board"] == "oheo-gulch"
    assert doc["layers_target"] == "oheo-gulch"
    # --target still decides, and says the core map is another board's
    doc = deployment_report(deploy, data, 1, ("kapoho-point",), progress=False)
    assert set(doc["targets"]) == {"kapoho-point"}
    assert any("compiled for oheo-gulch" in n for n in doc["targets"]["kapoho-point"]["notes"])


def test_a_board_the_core_map_does_not_fit_is_refused_naming_the_cores(board_deploy, tmp_path):
    """Another board is priced on the DEPLOY's own core map only where that map fits it; else
    a refusal naming the cores, as compile and partition refuse, before any work."""
    from snn_deploy.app.energy import deployment_report
    from snn_deploy.errors import UserError

    deploy, data = board_deploy
    small = tmp_path / "small.yaml"
    small.write_text("name: small\nbase: oheo-gulch\nchip: {usable_neuro_cores: 1}\n")
    with pytest.raises(UserError, match=r"uses \d+ neuro cores on 1 chip, up to \d+ on one, "
                       r"but target small has 1 chip x 1 usable cores = 1"):  # fmt: skip
        deployment_report(deploy, data, 1, (str(small),), progress=False)


def test_measured_rows_give_the_median_with_min_to_max_and_the_load(board_deploy):
    """As `run`: each time measured on this CPU is timed --repeats times; the row is the
    median, its note the min to max and the load, the JSON and the Markdown every figure's
    spread."""
    from snn_deploy.app.energy import deployment_report
    from snn_deploy.cost.tables import render_markdown

    deploy, data = board_deploy
    doc = deployment_report(deploy, data, 1, ("cpu",), progress=False, repeats=4)
    timed = doc["network"]["measured_times"]
    assert set(timed) == {"dense_update", "dense_reference_backbone"}
    for figure in timed.values():
        assert figure["runs"] == 4 and set(figure["ms"]) == {"median", "min", "max"}
        assert figure["ms"]["min"] <= figure["ms"]["median"] <= figure["ms"]["max"]
        assert "load_1min" in figure["load_average"]
    median = timed["dense_update"]["ms"]["median"]
    assert doc["network"]["dense_update_measured_ms"] == pytest.approx(median)
    for row in (doc["targets"]["cpu"], doc["dense_reference"]["cpu"]):
        assert row["T_Bb"]["basis"] == "measured"
        assert any("timed 4 times on this CPU: median" in n and "load average" in n
                   for n in row["notes"])  # fmt: skip
    text = render_markdown(doc)
    for figure in timed.values():
        ms = figure["ms"]
        assert (f"- {figure['what']}: median {ms['median']:.3f} ms, min {ms['min']:.3f} to max "
                f"{ms['max']:.3f} ms over 4 runs; load average") in text  # fmt: skip


def test_frames_asked_for_beyond_the_split_are_refused(board_deploy):
    """--frames N on a tree with fewer frames is refused; the default (2) runs what there is
    and says how many."""
    from snn_deploy.app.energy import deployment_report
    from snn_deploy.errors import UserError

    deploy, data = board_deploy
    with pytest.raises(UserError, match=r"--frames 2: split 'all' of .* has 1 frame;"):
        deployment_report(deploy, data, 2, ("oheo-gulch",), progress=False, exact_frames=True)
    doc = deployment_report(deploy, data, 2, ("oheo-gulch",), progress=False, repeats=1)
    assert doc["network"]["frames"] == 1
