"""A small netx file writer for the cost-model tests (lava-dl's export layout)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest


def _text(group, name: str, value: str) -> None:
    group.create_dataset(name, (1,), "S10", [value.encode("ascii")])


def _neuron(group, vth: int = 80) -> None:
    n = group.create_group("neuron")
    _text(n, "type", "CUBA")
    n.create_dataset("iDecay", data=4096)
    n.create_dataset("vDecay", data=1024)
    n.create_dataset("vThMant", data=vth)
    n.create_dataset("refDelay", data=1)
    n.create_dataset("gradedSpike", data=False)


def write_netx(
    path, input_shape, convs, dense: int | None = None, seed: int = 0, input_layer: bool = False
) -> None:
    """``convs``: list of (out_channels, kernel, stride, padding); shapes follow Lava's rule.

    ``input_shape`` (x, y, c) is stored only with ``input_layer`` (a bias-driven netx input
    layer); otherwise the caller passes it, as the compiler's manifest does. Weights are random
    even integers.
    """
    rng = np.random.default_rng(seed)
    x, y, c = input_shape
    with h5py.File(path, "w") as f:
        layers = f.create_group("layer")
        i = 0
        if input_layer:
            g = layers.create_group("0")
            _text(g, "type", "input")
            g.create_dataset("shape", data=np.array([c, y, x]))
            _neuron(g, vth=40)
            i = 1
        for out_c, k, s, p in convs:
            g = layers.create_group(str(i))
            _text(g, "type", "conv")
            xo, yo = (x + 2 * p - k) // s + 1, (y + 2 * p - k) // s + 1
            g.create_dataset("shape", data=np.array([out_c, yo, xo]))
            g.create_dataset("weight", data=2 * rng.integers(-8, 8, (out_c, c, k, k)))
            g.create_dataset("stride", data=np.array([s, s]))
            g.create_dataset("padding", data=np.array([p, p]))
            g.create_dataset("dilation", data=np.array([1, 1]))
            g.create_dataset("groups", data=1)
            _neuron(g)
            x, y, c = xo, yo, out_c
            i += 1
        if dense is not None:
            g = layers.create_group(str(i))
            _text(g, "type", "flatten")
            g = layers.create_group(str(i + 1))
            _text(g, "type", "dense")
            g.create_dataset("shape", data=np.array([dense]))
            g.create_dataset("weight", data=2 * rng.integers(-8, 8, (dense, x * y * c)))
            _neuron(g)


@pytest.fixture
def netx_writer():
    """``write_netx`` as a fixture (test modules must not import conftest by name)."""
    return write_netx


@pytest.fixture
def small_net(tmp_path):
    """Input 8x6x1 -> conv 3x3 s1 p1 (4 ch) -> conv 3x3 s2 p1 (4 ch): 8x6x4 then 4x3x4."""
    path = tmp_path / "small.net"
    write_netx(path, (8, 6, 1), [(4, 3, 1, 1), (4, 3, 2, 1)])
    return path
