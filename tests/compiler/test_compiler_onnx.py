"""host.onnx: BatchNorm folded into the convolutions it follows, batch dimension as declared."""

from __future__ import annotations

import numpy as np
import torch

from snn_deploy.deploy import load_deployment


def test_no_batchnorm_left_and_outputs_equal_the_unfolded_host(tiny_checkpoint, tiny_deploy):
    import onnx
    import onnxruntime

    from snn_deploy.models.checkpoint import load_checkpoint

    model = onnx.load(str(tiny_deploy / "host.onnx"))
    ops = [n.op_type for n in model.graph.node]
    assert "ConvTranspose" in ops  # the neck's upsampling is there ...
    assert "BatchNormalization" not in ops  # ... with its BatchNorm folded in
    host = load_checkpoint(str(tiny_checkpoint)).model.host.eval()
    man = load_deployment(tiny_deploy).manifest
    g = torch.Generator().manual_seed(1)
    feeds = {
        i.name: torch.randint(0, 7, [3, *i.shape[1:]], generator=g).float() for i in man.host.inputs
    }
    got = onnxruntime.InferenceSession(str(tiny_deploy / "host.onnx")).run(
        None, {k: v.numpy() for k, v in feeds.items()}
    )
    with torch.no_grad():
        want = host(feeds["fine"], feeds["coarse"])
    for a, b in zip(got, want, strict=True):
        np.testing.assert_allclose(a, b.numpy(), atol=1e-5, rtol=0)


def test_fold_batchnorm_of_a_transposed_convolution():
    from torch import nn

    from snn_deploy.compiler.emit.onnx import fold_batchnorm

    torch.manual_seed(0)
    net = nn.Sequential(nn.ConvTranspose2d(4, 3, 2, stride=2, bias=False), nn.BatchNorm2d(3))
    bn = net[1]
    bn.running_mean.uniform_(-1, 1)
    bn.running_var.uniform_(0.5, 2)
    bn.weight.data.uniform_(0.5, 1.5)
    bn.bias.data.uniform_(-1, 1)
    net.eval()
    folded = fold_batchnorm(net)
    assert not any(isinstance(m, nn.BatchNorm2d) for m in folded.modules())
    assert any(isinstance(m, nn.BatchNorm2d) for m in net.modules())  # the original is kept
    x = torch.randn(2, 4, 5, 5)
    with torch.no_grad():
        torch.testing.assert_close(folded(x), net(x), atol=1e-5, rtol=0)


def test_manifest_host_inputs_match_the_onnx_inputs(tiny_deploy):
    import onnx

    man = load_deployment(tiny_deploy).manifest
    graph = onnx.load(str(tiny_deploy / "host.onnx")).graph
    declared = {i.name: list(i.shape) for i in man.host.inputs}
    actual = {
        i.name: [d.dim_param or d.dim_value for d in i.type.tensor_type.shape.dim]
        for i in graph.input
    }
    assert declared == actual
