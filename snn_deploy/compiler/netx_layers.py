"""Read the layer geometry of any lava-dl netx HDF5 file, for ``partition``.

Follows ``lava.lib.dl.netx.hdf5.Network._create``: groups ``layer/0``, ``layer/1``, ... in
numeric order; ``shape`` stored reversed (netx turns it into (x, y, f)); conv ``weight``
``(out, in, ky, kx[, 1])`` with ``stride``/``padding``/``dilation`` in (y, x) order or scalars;
an ``input`` layer with a ``neuron`` is a layer of neurons (placed on cores), without one it only
sets the input shape; ``flatten`` only reshapes; ``dense``/``dense_rec`` are fully connected
(``dense_rec`` also to itself). Types netx cannot build (pool, convT, unpool, average, concat) are
a ``UserError``. A first conv layer needs an input shape: from an input layer, from
``input_shape``, or from ``manifest.json`` next to the file (a DEPLOY directory).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from snn_deploy.compiler.partition import LayerGeometry
from snn_deploy.errors import UserError

UNSUPPORTED = ("pool", "convT", "unpool", "average", "concat")


def _xy(value) -> tuple[int, int]:
    arr = np.atleast_1d(np.asarray(value)).astype(int)
    if arr.size == 1:
        return int(arr[0]), int(arr[0])
    return int(arr[1]), int(arr[0])  # stored (y, x)


def _shape3(stored) -> tuple[int, int, int]:
    s = [int(v) for v in np.atleast_1d(np.asarray(stored))[::-1]]
    while len(s) < 3:
        s = [1] + s  # dense (n,) -> (1, 1, n)
    return tuple(s[-3:]) if len(s) == 3 else (1, 1, int(np.prod(s)))


def _str(ds) -> str:
    value = ds[()]
    if isinstance(value, np.ndarray):
        value = value.reshape(-1)[0]
    return value.decode("ascii") if isinstance(value, bytes | np.bytes_) else str(value)


def manifest_input_shape(path: Path) -> tuple[int, int, int] | None:
    """``input_shape`` of a ``manifest.json`` beside ``path``, if there is one."""
    man = path.parent / "manifest.json"
    if not man.is_file():
        return None
    try:
        shape = json.loads(man.read_text()).get("input_shape")
    except (json.JSONDecodeError, OSError):
        return None
    return tuple(int(v) for v in shape) if shape else None


def read_netx_layers(
    path: str | Path, input_shape: tuple[int, int, int] | None = None, weight_bits: int = 8
) -> tuple[list[LayerGeometry], list[str]]:
    """Layer geometries of a netx file (data-flow order) and notes on what was inferred."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such netx file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise UserError(f"{path}: not an HDF5 file ({exc})") from None
    notes: list[str] = []
    with f:
        if "layer" not in f:
            raise UserError(f"{path}: no 'layer' group; not a netx network file")
        groups = f["layer"]
        try:
            order = sorted(groups.keys(), key=int)
        except ValueError:
            raise UserError(f"{path}: layer groups must be named 0, 1, 2, ...") from None
        prev = input_shape
        if prev is None:
            prev = manifest_input_shape(path)
            if prev is not None:
                notes.append(f"input shape {prev} from {path.parent / 'manifest.json'}")
        layers: list[LayerGeometry] = []
        for key in order:
            g = groups[key]
            where = f"{path}: layer {key}"
            if "type" not in g:
                raise UserError(f"{where}: no 'type'")
            kind = _str(g["type"])
            if kind in UNSUPPORTED:
                raise UserError(f"{where}: type '{kind}' is not supported by netx")
            if kind == "flatten":
                continue
            if "shape" not in g:
                raise UserError(f"{where}: no 'shape'")
            shape = _shape3(g["shape"][()])
            if kind == "input":
                if "neuron" in g:
                    layers.append(
                        LayerGeometry(
                            f"layer{key}",
                            "input",
                            shape,
                            weight_bits=weight_bits,
                            on_cores=_str(g["neuron"]["type"]) != "SDNN",
                        )
                    )
                prev = shape
            elif kind == "conv":
                if "weight" not in g:
                    raise UserError(f"{where}: conv layer without 'weight'")
                w = g["weight"].shape
                kernel = (int(w[3]), int(w[2]))
                stride = _xy(g["stride"][()]) if "stride" in g else (1, 1)
                padding = _xy(g["padding"][()]) if "padding" in g else (0, 0)
                dilation = _xy(g["dilation"][()]) if "dilation" in g else (1, 1)
                groups_n = int(np.asarray(g["groups"][()]).reshape(-1)[0]) if "groups" in g else 1
                if prev is None:
                    prev = tuple(
                        (o - 1) * s - 2 * p + (k - 1) * d + 1
                        for o, s, p, k, d in zip(shape[:2], stride, padding, kernel, dilation)
                    ) + (int(w[1]) * groups_n,)
                    notes.append(f"layer {key}: input shape {prev} inferred (smallest that fits)")
                layers.append(
                    LayerGeometry(
                        f"layer{key}",
                        "conv",
                        shape,
                        tuple(prev),
                        kernel,
                        stride,
                        padding,
                        dilation,
                        groups_n,
                        weight_bits,
                    )
                )
                prev = shape
            elif kind in ("dense", "dense_rec"):
                if prev is None:
                    n_in = int(g["weight"].shape[-1]) if "weight" in g else 1
                    prev = (1, 1, n_in)
                    notes.append(f"layer {key}: {n_in} inputs taken from the weight matrix")
                in_shape = tuple(prev)
                if kind == "dense_rec":  # recurrent: its own outputs are inputs too
                    in_shape = (1, 1, int(np.prod(prev)) + int(np.prod(shape)))
                layers.append(
                    LayerGeometry(f"layer{key}", "dense", shape, in_shape, weight_bits=weight_bits)
                )
                prev = shape
            else:
                raise UserError(f"{where}: unknown layer type '{kind}'")
    if not layers:
        raise UserError(f"{path}: no layers with neurons")
    return layers, notes
