"""Pass 4: QAT with the fixed-point forward in the loop."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from compiler_fixtures import TINY_RECIPE, compile_graph, make_tiny_model, random_density

from snn_deploy.compiler.passes.finetune import FixedPointBackbone, round_ste
from snn_deploy.compiler.reference import fixed_forward
from snn_deploy.targets import load_target

TARGET = load_target("loihi2")


def test_round_ste_rounds_forward_and_passes_gradients():
    x = torch.tensor([-3.0, -1.0, 0.9, 1.0, 253.0, 300.0], requires_grad=True)
    y = round_ste(x, 2.0, -256, 254)
    assert y.tolist() == [-4.0, -2.0, 0.0, 2.0, 254.0, 254.0]
    y.sum().backward()
    assert x.grad.tolist() == [1.0] * 6


def test_qat_forward_is_the_integer_network():
    model = make_tiny_model()
    q, mapped = compile_graph(model, "quantised"), compile_graph(model, "mapped")
    backbone = FixedPointBackbone(q, mapped, TARGET)
    start = backbone.to_graph()
    for a, b in zip(
        start.layers, q.layers, strict=True
    ):  # the latent floats round to the compiler's integers
        assert np.array_equal(a.weight, b.weight) and np.array_equal(a.bias, b.bias)
    x = random_density((2, 6, 1, 16, 12), seed=2)
    got = backbone(x)
    want = fixed_forward(q, x).spikes
    for a, b in zip(got, want, strict=True):
        assert torch.equal(a.detach().long(), b)
    # gradients reach every layer's weights through the straight-through estimators
    sum(s.sum() for s in got[3:]).backward()
    for w in backbone.weights:
        assert w.grad is not None and float(w.grad.abs().sum()) > 0


def test_to_graph_follows_the_trained_weights():
    model = make_tiny_model()
    q, mapped = compile_graph(model, "quantised"), compile_graph(model, "mapped")
    backbone = FixedPointBackbone(q, mapped, TARGET)
    with torch.no_grad():
        backbone.weights[1].mul_(1.5)
    g = backbone.to_graph()
    w = g.layers[1].weight
    assert np.all(w % 2 == 0) and w.min() >= -256 and w.max() <= 254
    assert not np.array_equal(w, q.layers[1].weight)
    x = random_density((1, 6, 1, 16, 12), seed=3)
    for a, b in zip(backbone(x), fixed_forward(g, x).spikes, strict=True):
        assert torch.equal(a.detach().long(), b)


FT_RECIPE = {
    **TINY_RECIPE,
    "encoding": {
        "grid": {
            "x_range": [0.0, 20.0],
            "y_range": [-10.0, 10.0],
            "z_range": [-3.0, 1.0],
            "dx": 0.5,
            "dy": 0.5,
        },
        "encoding": "density",
        "dz": 0.5,
    },
    "model": {**TINY_RECIPE["model"], "classes": ["Car", "Pedestrian", "Cyclist"]},
    "train": {"batch_size": 2, "lr": 0.003, "seed": 0},
}


@pytest.mark.slow
def test_compile_with_data_finetunes_and_reports_ap(tmp_path):
    from snn_deploy.cli.main import main
    from snn_deploy.models.checkpoint import save_checkpoint

    data = tmp_path / "sim"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "snn_deploy.cli.main",
            "simulate",
            "-o",
            str(data),
            "--frames",
            "3",
            "--seed",
            "7",
        ],
        check=True,
        capture_output=True,
    )
    ckpt = save_checkpoint(tmp_path / "ft.pt", make_tiny_model(recipe=FT_RECIPE), FT_RECIPE)
    out = tmp_path / "d"
    with pytest.raises(SystemExit) as exc:
        main(
            [
                "compile",
                str(ckpt),
                "-o",
                str(out),
                "--data",
                str(data),
                "--finetune-epochs",
                "1",
                "--quiet",
                "--json",
            ]
        )
        raise SystemExit(0)
    assert exc.value.code == 0
    man = json.loads((out / "manifest.json").read_text())
    metrics = man["metrics"]
    assert metrics["finetune_epochs"] == 1 and len(metrics["finetune_history"]) == 1
    assert set(metrics["ap"]) == {"float", "quantised", "finetuned"}
    report = (out / "report.md").read_text()
    assert "| quantised + finetuned (1 epochs) |" in report
    assert "measured on the calibration data" in report
