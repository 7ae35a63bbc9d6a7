"""``host.onnx``: bridge + neck + center head, fed by the two tap spike sums.

Inputs ``fine`` and ``coarse`` are float32 ``[B, C, X, Y]`` spike sums (the model's layout, the
manifest's ``torch_shape``), batch dynamic; outputs are named after
``snn_deploy.models.decode.HEAD_OUTPUTS``. Exported with ``torch.onnx.export`` at opset 17 from
the module in eval mode; the export is serialised in memory, so the bytes depend only on the
weights and shapes.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

OPSET = 17
INPUT_NAMES = ("fine", "coarse")


def torchscript_exporter() -> dict:
    """Keywords that keep ``torch.onnx.export`` on its TorchScript exporter: torch >= 2.9 defaults
    to the dynamo exporter (which needs onnxscript and writes another graph); torch < 2.5 has no
    ``dynamo`` keyword and only that exporter."""
    import inspect

    import torch

    return {"dynamo": False} if "dynamo" in inspect.signature(torch.onnx.export).parameters else {}


def export_host(host, tap_shapes: list[tuple[int, int, int]], path: str | Path) -> dict:
    """Write ``host`` (an ``nn.Module`` taking ``(fine, coarse)``) to ``path``; returns the
    manifest's ``host`` section (file, inputs with shapes, outputs)."""
    import torch

    from snn_deploy.models.decode import HEAD_OUTPUTS

    host = host.eval()
    dummies = tuple(torch.zeros(1, *shape) for shape in tap_shapes)
    buf = io.BytesIO()
    axes = {name: {0: "batch"} for name in (*INPUT_NAMES, *HEAD_OUTPUTS)}
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            host,
            dummies,
            buf,
            input_names=list(INPUT_NAMES),
            output_names=list(HEAD_OUTPUTS),
            dynamic_axes=axes,
            opset_version=OPSET,
            do_constant_folding=True,
            **torchscript_exporter(),
        )
    Path(path).write_bytes(buf.getvalue())
    return {
        "file": Path(path).name,
        "opset": OPSET,
        "inputs": [
            {"name": n, "shape": [1, *map(int, s)], "dtype": "float32"}
            for n, s in zip(INPUT_NAMES, tap_shapes)
        ],
        "outputs": list(HEAD_OUTPUTS),
    }
