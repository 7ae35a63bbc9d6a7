"""SpikeCloudNet: shapes, streaming == multi-step, host ONNX export, neck variants, dense
reference."""

import numpy as np
import onnxruntime
import pytest
import torch

from snn_deploy.compiler.emit.onnx import torchscript_exporter
from snn_deploy.models.checkpoint import build_model
from snn_deploy.models.decode import HEAD_OUTPUTS
from snn_deploy.recipe import load_recipe


def _recipe(**model):
    return load_recipe(
        {
            "encoding": {
                "grid": {"x_range": [0, 16], "y_range": [-8, 8], "dx": 0.5, "dy": 0.5},
                "dz": 0.5,
            },
            "model": {"channels": 4, "neck_channels": 8, "head": {"channels": 8}, **model},
        }
    )


def _input(recipe, b=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    x, y = recipe.encoding.grid.shape
    t = recipe.encoding.num_scanlines
    return (torch.rand(b, t, 1, x, y, generator=g) < 0.1).float() * 2


@pytest.mark.parametrize("neck", ["none", "f1", "f2"])
@pytest.mark.parametrize("n", [5, 7])
def test_spikecloudnet_head_shapes(neck, n):
    recipe = _recipe(neck=neck, num_blocks=n)
    model = build_model(recipe)
    out = model(_input(recipe))
    stride = 4 if n == 5 else 8
    h, w = 32 // stride, 32 // stride
    channels = {"heatmap": 3, "offset": 2, "z": 1, "dims": 3, "rot": 2, "iou": 1}
    assert list(out) == list(HEAD_OUTPUTS)
    for name, c in channels.items():
        assert tuple(out[name].shape) == (2, c, h, w)


def test_spikecloudnet_streaming_equals_multi_step():
    torch.manual_seed(1)
    recipe = _recipe()
    model = build_model(recipe).eval()
    x = _input(recipe, seed=3) * 3
    with torch.no_grad():
        a, b = model(x), model.forward_streaming(x)
    for name in HEAD_OUTPUTS:
        assert torch.equal(a[name], b[name])


def test_host_exports_to_onnx_and_runs(tmp_path):
    torch.manual_seed(2)
    recipe = _recipe()
    model = build_model(recipe).eval()
    with torch.no_grad():
        taps = model.backbone(_input(recipe) * 4)
        sums = [t.sum(1) for t in taps]
        expected = model.host(*sums)
    path = tmp_path / "host.onnx"
    torch.onnx.export(
        model.host,
        tuple(sums),
        str(path),
        opset_version=17,
        input_names=["fine", "coarse"],
        output_names=list(HEAD_OUTPUTS),
        **torchscript_exporter(),
    )
    sess = onnxruntime.InferenceSession(str(path))
    assert [o.name for o in sess.get_outputs()] == list(HEAD_OUTPUTS)
    got = sess.run(None, {"fine": sums[0].numpy(), "coarse": sums[1].numpy()})
    for e, g in zip(expected, got, strict=True):
        np.testing.assert_allclose(g, e.numpy(), rtol=1e-4, atol=1e-4)
    # the numpy decoder takes onnxruntime's tuple as it comes
    dets_onnx = model.decode(dict(zip(HEAD_OUTPUTS, got, strict=True)), 0.0)
    dets_torch = model.decode(dict(zip(HEAD_OUTPUTS, expected, strict=True)), 0.0)
    assert [d.cls for d in dets_onnx[0]][:5] == [d.cls for d in dets_torch[0]][:5]


def test_dense_reference_same_heads():
    recipe = _recipe(architecture="dense-reference")
    model = build_model(recipe)
    out, spikes = model(_input(recipe), return_spikes=True)
    assert spikes == []
    assert tuple(out["heatmap"].shape) == (2, 3, 8, 8)
    assert model.architecture == "dense-reference"


def test_backbone_gets_gradient_through_spike_sums():
    torch.manual_seed(0)
    recipe = _recipe()
    model = build_model(recipe)
    out = model(_input(recipe) * 3)
    sum(v.square().mean() for v in out.values()).backward()
    conv = model.backbone.blocks[0].conv.weight
    assert conv.grad is not None and conv.grad.abs().sum() > 0
