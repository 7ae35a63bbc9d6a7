"""The emulator's sigma-delta networks against traces Lava recorded
(``tests/emulator/lava_traces_sdnn``, written by ``scripts/record_lava_traces.py`` on CPython
3.10): SDNN input, conv and dense first layers, per-synapse delays, ``dense_rec`` and a CUBA
layer among them, every layer's output and neuron state at every step, without Lava (so also on
CPython 3.12+). Where Lava is installed, one case is recorded again and must equal its file."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from snn_deploy.emulator import Emulator
from snn_deploy.netx import read_netx

ROOT = Path(__file__).resolve().parents[2]
TRACES = ROOT / "tests/emulator/lava_traces_sdnn"
_spec = importlib.util.spec_from_file_location(
    "record_lava_traces", ROOT / "scripts/record_lava_traces.py"
)
record = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(record)
NAMES = [case[0] for case in record.SDNN_CASES]


def test_every_sdnn_case_of_the_script_is_committed():
    assert sorted(p.stem for p in TRACES.glob("*.npz")) == sorted(NAMES)
    assert sorted(p.stem for p in TRACES.glob("*.net")) == sorted(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_emulator_equals_the_recorded_sdnn_trace(name):
    kw, inputs, lava = record.load_trace(TRACES / f"{name}.npz")
    assert all(layer["s"].any() for layer in lava)
    layers = list(read_netx(TRACES / f"{name}.net", params=True, **kw).layers)
    for mode in ("dense", "sparse"):
        for numpy_neurons in (True, False):  # Lava's numpy int32 ops, and the torch path
            emu = Emulator(layers, mode=mode, numpy_neurons=numpy_neurons)
            trace = emu.run(record.NUM_STEPS, record=record.SDNN_VARIABLES, **inputs)
            assert len(trace.layers) == len(lava)
            for i, (got, want) in enumerate(zip(trace.layers, lava, strict=True)):
                assert set(want) <= set(record.SDNN_VARIABLES)
                for var, value in want.items():
                    assert np.array_equal(getattr(got, var), value), (mode, i, var)


@pytest.mark.lava
def test_committed_sdnn_trace_is_what_lava_records(tmp_path):
    case = record.SDNN_CASES[0]  # SDNN input layer and delays
    fresh = record.record_sdnn_case(tmp_path, *case)
    _, _, want = record.load_trace(TRACES / f"{case[0]}.npz")
    _, _, got = record.load_trace(fresh)
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert set(g) == set(w)
        for var in w:
            assert np.array_equal(g[var], w[var]), var
