"""``snn-deploy verify NET.net --input X.npy``: Lava's fixed_pt models against the emulator."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_runner import cli

from snn_deploy.emulator import integer, native
from snn_deploy.emulator.trace import RECORDABLE
from snn_deploy.netx.testing import random_sdnn_case


@pytest.fixture
def sdnn_net(tmp_path):
    net = tmp_path / "net.net"
    _, inputs = random_sdnn_case(net, 1, "input", delays=True, columns=4)
    np.save(tmp_path / "x.npy", inputs["input_spikes"])
    return net, tmp_path / "x.npy"


def test_net_and_deploy_options_do_not_mix(tmp_path, capsys, sdnn_net):
    net, x = sdnn_net
    code, _, err = cli(["verify", net], capsys)
    assert code == 1 and "needs --input" in err
    code, _, err = cli(["verify", net, "--input", x, "--data", tmp_path], capsys)
    assert code == 1 and "--data is for a DEPLOY" in err
    # a DEPLOY refuses exactly the NET options it was given, by name (no --reset-interval here)
    code, _, err = cli(["verify", tmp_path, "--input", x], capsys)
    assert code == 1 and "error: --input is for a netx file;" in err
    assert "--reset-interval" not in err and "is a DEPLOY directory" in err
    code, _, err = cli(["verify", tmp_path, "--steps", 3, "--reset-offset", 2], capsys)
    assert code == 1 and "error: --steps, --reset-offset are for a netx file;" in err
    code, _, err = cli(["verify", net, "--input", x, "--frames", 2, "--split", "val"], capsys)
    assert code == 1 and "error: --frames, --split are for a DEPLOY directory" in err


@pytest.mark.lava
def test_verify_net_finds_no_mismatch_and_names_a_planted_one(capsys, monkeypatch, sdnn_net):
    net, x = sdnn_net
    code, out, err = cli(["verify", net, "--input", x, "--steps", 6, "--json"], capsys)
    assert code == 0, err
    report = json.loads(out)
    assert report["total_mismatches"] == 0 and report["steps"] == 6
    assert report["layers"][0]["mismatches"].keys() == {"s", "act", "residue"}
    assert all(layer["nonzero_lava"] for layer in report["layers"])

    # the emulator's delta encoder one too high, on the numpy (CPU) and the torch path alike
    # (the C kernels off, so that the emulator steps its neurons through them)
    monkeypatch.setattr(native, "available", lambda: False)
    for name in ("sigma_delta_step", "sigma_delta_step_numpy"):
        step = getattr(integer, name)

        def off_by_one(state, a_in, params, *rest, step=step):
            s = step(state, a_in, params, *rest)
            return s + 1 if params.process == "delta" else s

        monkeypatch.setattr(integer, name, off_by_one)
    code, out, err = cli(["verify", net, "--input", x, "--steps", 6], capsys)
    assert code == 1
    assert "first divergence: layer0, step 0" in err and "in Lava" in err


@pytest.mark.parametrize("kind", ["lif", "sdnn"])
def test_verify_net_names_only_the_variables_the_file_has(tmp_path, monkeypatch, kind):
    from snn_deploy.emulator.inputs import load_netx_input, run_input
    from snn_deploy.lava import run as lava_run
    from snn_deploy.netx.testing import random_case
    from snn_deploy.verify.network import verify_netx

    net, x = tmp_path / "net.net", tmp_path / "x.npy"
    make = random_sdnn_case if kind == "sdnn" else lambda *a, **k: random_case(*a, bits=0, **k)
    _, inputs = make(net, 3, "input", columns=4)
    np.save(x, next(v for v in inputs.values() if v is not None))  # spikes, or a LIF's bias

    def lava_agrees(path, num_steps, record, **kw):  # Lava replaced by the emulator itself
        trace = run_input(load_netx_input(net, x, num_steps), record)
        return lava_run.LavaRun(trace, 0.0, 0.0, 0.0)

    monkeypatch.setattr(lava_run, "run_netx", lava_agrees)
    report = verify_netx(net, x, 5)
    has = {v for layer in report.comparison.layers for v in layer.mismatches}
    assert report.as_dict()["compared"] == [v for v in RECORDABLE if v in has]
    expected = {"u", "v", "s"} if kind == "lif" else {"s", "act", "residue", "sigma"}
    assert "s" in report.variables and set(report.variables) <= expected
