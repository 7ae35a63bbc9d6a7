"""The emulator's sigma-delta networks against Lava's CPU backend itself (fixed_pt), bit for bit:
Intel's N-DNS networks (with and without axonal delays) on random graded input, and seeded
random SDNN conv / dense networks (delays, ``dense_rec``). Every layer's output and neuron state
at every step. Kept few and small: each example is one Lava run."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from snn_deploy.emulator import Emulator
from snn_deploy.emulator.trace import RECORDABLE
from snn_deploy.lava.run import run_netx
from snn_deploy.netx.testing import random_sdnn_case
from snn_deploy.verify.compare import compare_traces

NDNS = Path(__file__).resolve().parents[3] / "shared/anchors/ndns"
pytestmark = pytest.mark.lava


def _assert_equal(net, num_steps, kw, inputs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # netx warns when it clips delays beyond 62
        lava = run_netx(net, num_steps, record=RECORDABLE, **kw, **inputs).trace
    emu = Emulator.from_netx(net, **kw)
    trace = emu.run(num_steps, record=RECORDABLE, **inputs)
    comparison = compare_traces(lava, trace, RECORDABLE)
    assert comparison.total == 0, comparison.first.describe()
    return lava


@pytest.mark.parametrize("name", ["sdnn_delays", "sdnn_nodelay"])
def test_ndns_equals_lava_on_random_graded_input(name):
    net = NDNS / f"{name}.net"
    if not net.is_file():
        pytest.skip(f"{net} is absent")
    rng = np.random.default_rng(11)
    x = np.cumsum(rng.integers(-30, 31, size=(257, 16)), axis=-1)
    lava = _assert_equal(net, 16, {}, {"input_spikes": x})
    assert all(layer.s.any() for layer in lava.layers)


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    first=st.sampled_from(["input", "conv", "dense"]),
    delays=st.booleans(),
    rec=st.booleans(),
)
def test_random_sdnn_equals_lava(tmp_path_factory, seed, first, delays, rec):
    net = tmp_path_factory.mktemp("sdnn") / "net.net"
    kw, inputs = random_sdnn_case(net, seed, first, delays, rec, columns=5)
    _assert_equal(net, 7, kw, inputs)
