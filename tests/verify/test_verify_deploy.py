"""``snn-deploy verify`` end to end on a small compiled deployment, its mismatch report, and the
comparison it rests on."""

from __future__ import annotations

import json
import multiprocessing

import numpy as np
import pytest
import yaml

from snn_deploy.cli.main import main
from snn_deploy.emulator.trace import LayerTrace, Trace
from snn_deploy.errors import UserError
from snn_deploy.lava import env as lava_env
from snn_deploy.lava import run as lava_run
from snn_deploy.verify.compare import compare_traces
from snn_deploy.verify.deployment import describe_failure, verify_deployment


@pytest.fixture(scope="module")
def deployment(tmp_path_factory):
    """A 32 x 32 SpikeCloudNet (random weights) compiled for loihi2, and one simulated frame."""
    import torch

    from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint
    from snn_deploy.models.checkpoint import build_model, save_checkpoint
    from snn_deploy.recipe import load_recipe, packaged_recipe

    root = tmp_path_factory.mktemp("verify")
    recipe = yaml.safe_load(packaged_recipe("synthetic-tiny").read_text())
    recipe["encoding"]["grid"].update(x_range=[0.0, 8.0], y_range=[-4.0, 4.0], dx=0.25, dy=0.25)
    recipe["model"].update(channels=4, neck_channels=8)
    recipe["model"]["head"]["channels"] = 8
    torch.manual_seed(0)
    rec = load_recipe(recipe)
    save_checkpoint(root / "small.pt", build_model(rec), rec)
    compile_checkpoint(str(root / "small.pt"), root / "deploy", CompileOptions(progress=False))
    main(["simulate", "-o", str(root / "data"), "--frames", "1", "--seed", "3"])
    return root / "deploy", root / "data"


def _run_cli(args, capsys):
    try:
        main(args)
        code = 0
    except SystemExit as exc:
        code = exc.code or 0
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.lava
@pytest.mark.slow
def test_verify_finds_zero_mismatches(deployment, capsys):
    deploy, data = deployment
    code, out, err = _run_cli(
        ["verify", str(deploy), "--data", str(data), "--frames", "1", "--json", "--quiet"], capsys
    )
    assert code == 0, err
    report = json.loads(out)
    assert report["total_mismatches"] == 0 and report["first_divergence"] is None
    assert set(report["mismatches"]) == {"0", "1", "2", "3", "4"}
    frame = report["frames"][0]
    assert frame["num_steps"] == 21 and frame["layers"][0]["spikes_lava"] > 0
    assert frame["detections"]["lava"] == frame["detections"]["emulator"]
    assert not multiprocessing.active_children()


def test_verify_reports_the_first_divergence(deployment, capsys, monkeypatch):
    """A "Lava" that is the emulator with one spike flipped: verify must count it, name it and
    exit 1."""
    from snn_deploy.emulator import Emulator

    deploy, data = deployment

    def fake_run_netx(path, num_steps, input_spikes=None, record=("u", "v", "s"), on_step=None,
                      **kw):  # fmt: skip
        trace = Emulator.from_netx(path, **kw).run(num_steps, input_spikes=input_spikes,
                                                   record=record)  # fmt: skip
        trace.layers[1].s[2, 3, 1, 6] ^= 1
        return lava_run.LavaRun(trace, 0.0, 0.0, 0.0)

    monkeypatch.setattr(lava_run, "run_netx", fake_run_netx)
    monkeypatch.setattr(lava_env, "require_lava", lambda what: None)  # the fake needs no Lava
    report = verify_deployment(deploy, data, frames=1, progress=False)
    assert report.per_layer()["1"] == 1 and report.total >= 1
    frame, first = report.first
    assert (first.layer, first.step, first.neuron, first.variable) == (1, 6, (2, 3, 1), "s")
    assert "layer1, step 6, neuron (2, 3, 1)" in describe_failure(report)
    code, out, err = _run_cli(
        ["verify", str(deploy), "--data", str(data), "--json", "--quiet"], capsys
    )
    assert code == 1 and "layer1, step 6" in err
    assert json.loads(out)["total_mismatches"] == report.total


def test_verify_bad_deploy_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="not a deployment directory"):
        verify_deployment(tmp_path / "missing", tmp_path, progress=False)


def test_compare_traces_counts_and_locates():
    rng = np.random.default_rng(0)
    ref = Trace(4, [LayerTrace(u=rng.integers(-9, 9, (3, 2, 4)), v=rng.integers(-9, 9, (3, 2, 4)),
                               s=rng.integers(0, 2, (3, 2, 4)).astype(np.int8))
                    for _ in range(2)])  # fmt: skip
    cand = Trace(4, [LayerTrace(u=la.u.copy(), v=la.v.copy(), s=la.s.copy()) for la in ref.layers])
    assert compare_traces(ref, cand).total == 0
    cand.layers[1].v[2, 1, 1] += 1  # layer 1, step 1
    cand.layers[0].u[0, 0, 3] += 5  # layer 0, step 3
    cand.layers[0].u[1, 0, 3] += 5
    comp = compare_traces(ref, cand)
    assert [c.mismatches for c in comp.layers] == [{"u": 2, "v": 0, "s": 0},
                                                   {"u": 0, "v": 1, "s": 0}]  # fmt: skip
    first = comp.first
    assert (first.layer, first.step, first.neuron, first.variable) == (1, 1, (2, 1), "v")
    assert first.candidate == first.reference + 1


@pytest.mark.lava
def test_lava_runtime_is_stopped_on_interrupt(tmp_path, monkeypatch):
    from snn_deploy.netx.testing import conv_layer, write_layers

    path = tmp_path / "net.net"
    write_layers(path, [conv_layer(np.full((2, 1, 3, 3), 8), (4, 4, 2), padding=(1, 1))])
    netx, run_steps, cfg, lava_io = lava_run._lava_imports()

    def interrupted(**kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(lava_run, "_lava_imports", lambda: (netx, interrupted, cfg, lava_io))
    with pytest.raises(KeyboardInterrupt):
        lava_run.run_netx(path, 4, input_spikes=np.ones((4, 4, 1, 4)), input_shape=(4, 4, 1))
    assert not multiprocessing.active_children()
    monkeypatch.undo()
    run = lava_run.run_netx(path, 4, input_spikes=np.ones((4, 4, 1, 4)), input_shape=(4, 4, 1))
    assert run.trace.layers[0].u[..., 0].max() == 0 and run.trace.layers[0].u[1, 1, 0, 1] == 72 * 64
    assert not multiprocessing.active_children()


def test_verify_shows_lavas_steps_and_time(deployment, capsys, monkeypatch):
    """While Lava runs a frame, verify shows a bar of its steps (what ``run_netx`` reports
    through ``on_step``) with the elapsed time, not only "0/1 frames"."""
    from snn_deploy.emulator import Emulator

    deploy, data = deployment
    seen = []

    def fake_run_netx(path, num_steps, input_spikes=None, record=("u", "v", "s"), on_step=None,
                      **kw):  # fmt: skip
        for done in (0, num_steps // 2, num_steps):
            on_step(done)
            seen.append(done)
        trace = Emulator.from_netx(path, **kw).run(num_steps, input_spikes=input_spikes,
                                                   record=record)  # fmt: skip
        return lava_run.LavaRun(trace, 0.0, 0.0, 0.0)

    monkeypatch.setattr(lava_run, "run_netx", fake_run_netx)
    monkeypatch.setattr(lava_env, "require_lava", lambda what: None)
    capsys.readouterr()
    report = verify_deployment(deploy, data, frames=1, progress=True)
    err = capsys.readouterr().err
    steps = report.frames[0].num_steps
    assert seen == [0, steps // 2, steps]
    assert f"lava, frame {report.frames[0].frame}: " in err
    assert f"{steps // 2}/{steps} [00:0" in err and "step" in err  # steps done, time taken


@pytest.mark.lava
def test_run_netx_reports_the_steps_lava_has_run(tmp_path):
    """``on_step`` gets the steps Lava's recorder wrote, in order, ending with all of them."""
    from snn_deploy.netx.testing import conv_layer, write_layers

    path = tmp_path / "net.net"
    write_layers(path, [conv_layer(np.full((2, 1, 3, 3), 8), (4, 4, 2), padding=(1, 1))])
    calls = []
    run = lava_run.run_netx(path, 60, input_spikes=np.ones((4, 4, 1, 60)), input_shape=(4, 4, 1),
                            record=("s",), on_step=calls.append)  # fmt: skip
    assert run.trace.num_steps == 60
    assert calls and calls[-1] == 60 and calls == sorted(set(calls))
    assert not multiprocessing.active_children()
