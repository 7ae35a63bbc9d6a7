"""The emulator's own consistency (no Lava runtime): reading netx files, dense vs sparse vs the
int64 reference path, streaming vs whole runs, batched vs single frames, and lava-dl's recorded
PilotNet ground truth."""

from __future__ import annotations

from pathlib import Path
from unittest import mock

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import snn_deploy.emulator.layers as layers_mod
from snn_deploy.emulator import Emulator, native
from snn_deploy.errors import UserError
from snn_deploy.netx import read_netx
from snn_deploy.netx.testing import (
    conv_layer,
    dense_layer,
    input_layer,
    neuron,
    random_case,
    write_layers,
)


def _lava_dl_netx_tests() -> Path | None:
    """lava-dl's netx test data (chip-recorded traces; lava-dl installs it as site-packages/tests):
    from this interpreter's lava-dl, else from the checkout's CPython 3.10 .venv (the core
    environment on 3.12 has no lava-dl of its own)."""
    import site

    checkout_venv = Path(__file__).resolve().parents[2] / ".venv/lib/python3.10/site-packages"
    for root in (*site.getsitepackages(), checkout_venv):
        path = Path(root) / "tests/lava/lib/dl/netx"
        if (path / "gts/pilotnet_lif/network.net").is_file():
            return path
    return None


NETX_TESTS = _lava_dl_netx_tests()
needs_lava_dl_data = pytest.mark.skipif(
    NETX_TESTS is None, reason="lava-dl's netx test data (gts/pilotnet_lif) is not installed"
)


def _build(tmp_path, seed, first, bits):
    path = tmp_path / f"net_{seed}_{first}_{bits}.net"
    kw, inputs = random_case(path, seed, first, bits, depth=3, columns=9)
    return path, kw, inputs


def _same(a, b):
    for la, lb in zip(a.layers, b.layers, strict=True):
        for k in ("u", "v", "s"):
            assert np.array_equal(getattr(la, k), getattr(lb, k)), k


@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    first_bits=st.sampled_from(
        [("conv", 0), ("conv", 8), ("conv", 24), ("dense", 0), ("dense", 16), ("input", 0)]
    ),  # fmt: skip
)
def test_dense_sparse_and_reference_paths_agree(tmp_path_factory, seed, first_bits):
    """Every evaluation gives the same integers: the C kernels (when a compiler is there) and
    the torch paths, dense and sparse, and the torch paths forced onto the float path with
    explicit wraps and onto the int64 reference (cuba_step, conv/dense_synapse)."""
    first, bits = first_bits
    path, kw, inputs = _build(tmp_path_factory.mktemp("n"), seed, first, bits)
    base = Emulator.from_netx(path, mode="dense", native=False, **kw).run(9, **inputs)
    natives = (False, True) if native.available() else (False,)
    for use_native in natives:
        for mode in ("dense", "sparse"):
            emu = Emulator.from_netx(path, mode=mode, native=use_native, **kw)
            _same(base, emu.run(9, **inputs))
    wrapping = {"FAST_A_LIMIT": -1.0, "U_LIMIT": -1.0}
    reference = {**wrapping, "U_WRAP_LIMIT": -1.0, "INT32_LIMIT": -1.0}
    for limits in (wrapping, reference):
        with mock.patch.multiple(layers_mod, **limits):
            for mode in ("dense", "sparse"):
                emu = Emulator.from_netx(path, mode=mode, native=False, **kw)
                _same(base, emu.run(9, **inputs))


def test_native_kernels_build_here():
    """Where a C compiler exists the fused kernels must build (else the emulator would fall
    back to the slower torch paths)."""
    import os
    import shutil

    if os.environ.get(native.DISABLE_ENV):
        pytest.skip(f"native kernels disabled by {native.DISABLE_ENV} (the torch-path run)")
    if shutil.which(os.environ.get("CC", "cc")) is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler on PATH")
    assert native.status() == ("built", None)


def test_an_abi_mismatch_falls_back_with_the_reason(monkeypatch):
    import ctypes

    if not native.available():
        pytest.skip("no native kernels here")

    class Shorter(ctypes.Structure):
        _fields_ = native.ConvLifArgs._fields_[:-1]

    monkeypatch.setattr(native, "ConvLifArgs", Shorter)
    assert native._compile() is None
    assert "ABI mismatch" in native._REASON


def test_a_failed_build_keeps_the_compilers_message(tmp_path, monkeypatch):
    monkeypatch.delenv(native.DISABLE_ENV, raising=False)
    bad = tmp_path / "kernels.c"
    bad.write_text("this is not C\n")
    monkeypatch.setattr(native, "SOURCE_PATH", bad)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert native._compile() is None
    assert native._REASON.startswith("build failed") and "error" in native._REASON


def test_native_kernels_are_cached_per_source_and_cpu(tmp_path, monkeypatch):
    """The build goes into the user's cache once (then loads from there), and a cache that
    cannot be written falls back to a temporary build."""
    if not native.available():
        pytest.skip("no C compiler")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert native._compile() is not None
    built = list((tmp_path / "cache" / "snn-deploy").glob("kernels-*.so"))
    assert len(built) == 1
    stamp = built[0].stat().st_mtime_ns
    assert native._compile() is not None  # loaded, not rebuilt
    assert built[0].stat().st_mtime_ns == stamp
    (tmp_path / "file").write_text("not a directory")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "file"))
    assert native._compile() is not None


def test_streaming_and_batched_equal_single_runs(tmp_path):
    path, kw, inputs = _build(tmp_path, 3, "conv", 8)
    spikes = inputs["input_spikes"]
    rng = np.random.default_rng(0)
    batch = np.stack(
        [spikes, np.roll(spikes, 1, axis=0), rng.permutation(spikes.ravel()).reshape(spikes.shape)]
    )
    emu = Emulator.from_netx(path, **kw)
    batched = emu.run(9, input_spikes=batch)
    for b in range(3):
        single = emu.run(9, input_spikes=batch[b])
        for lb, ls in zip(batched.layers, single.layers, strict=True):
            for k in ("u", "v", "s"):
                assert np.array_equal(getattr(lb, k)[b], getattr(ls, k))
    # streaming: reset_state + step keeps state between calls
    emu.reset_state(batch=3)
    for t in range(9):
        out = emu.step(batch[..., t])
        for i, s in enumerate(out):
            assert np.array_equal(s.numpy().astype(np.int8), batched.layers[i].s[..., t])
        u, v = emu.state(len(emu) - 1)
        assert np.array_equal(u.numpy(), batched.layers[-1].u[..., t])
        assert np.array_equal(v.numpy(), batched.layers[-1].v[..., t])


def test_input_layer_takes_bias_not_spikes(tmp_path):
    path = tmp_path / "inp.net"
    w = np.full((2, 1, 1, 1), 40)
    write_layers(path, [input_layer((3, 3, 1), neuron(vth=1)), conv_layer(w, (3, 3, 2))])
    emu = Emulator.from_netx(path)
    with pytest.raises(UserError, match="input_bias"):
        emu.run(3, input_spikes=np.ones((3, 3, 1, 3)))
    trace = emu.run(4, input_bias=np.full((3, 3, 1), 2))
    # bias 2 << 6 = 128 > 64: the input layer fires every step; its spikes reach layer 1 a step
    # later through the conv synapse's buffer
    assert trace.layers[0].s.all()
    assert trace.layers[1].u[..., 0].max() == 0 and (trace.layers[1].u[..., 1] == 40 * 64).all()


@needs_lava_dl_data
def test_reads_lava_dl_files_like_netx():
    specs = read_netx(NETX_TESTS / "gts/pilotnet_lif/network.net", params=True).layers
    assert [s.kind for s in specs] == ["input"] + ["conv"] * 5 + ["dense"] * 4
    assert specs[0].shape == (200, 66, 3) and specs[1].shape == (99, 32, 24)
    assert specs[6].flatten_input and specs[6].input_shape == (20, 2, 64)
    assert specs[1].neuron.du == 4095 and specs[1].neuron.dv == 1024 and specs[1].neuron.vth == 25
    tiny = read_netx(NETX_TESTS / "tiny.net").layers
    assert tiny[1].stride == (2, 2) and tiny[2].shape == (1, 1, 36)


@needs_lava_dl_data
def test_pilotnet_matches_lava_dl_ground_truth():
    """lava-dl's own recorded PilotNet-LIF run (netx test data; used with reset_interval 16 and
    the image as input bias): u and s of every layer at every step. Its v is recorded before the
    spike reset, so v is compared where no spike fired. fc-3's recording is of a different run
    length and is left out."""
    root = NETX_TESTS / "gts/pilotnet_lif"
    emu = Emulator.from_netx(root / "network.net", reset_interval=16)
    trace = emu.run(16, input_bias=np.load(root / "image.npy").astype(int))
    names = ["input"] + [f"conv-{i}" for i in range(5)] + [f"fc-{i}" for i in range(3)]
    for i, name in enumerate(names):
        layer = trace.layers[i]
        if name != "input":
            gt_u = np.load(root / f"{name}-u.npy")[..., :16]
            assert np.array_equal(layer.u, gt_u), name
            gt_s = np.load(root / f"{name}.npy")[..., :16]
            assert np.array_equal(layer.s, gt_s.astype(np.int8)), name
            gt_v = np.load(root / f"{name}-v.npy")[..., :16]
            quiet = layer.s == 0
            assert np.array_equal(layer.v[quiet], gt_v[quiet]), name
    assert trace.layers[0].s.any() and trace.layers[5].s.any()


@needs_lava_dl_data
def test_pilotnet_recording_resets_every_17_steps():
    """lava-dl's PilotNet-LIF vectors hold 24 steps; its test runs them with reset_interval 16
    but checks only step 14. With 16 the input layer resets at step 16 and every layer differs
    from step 17 on (one layer later per layer); with 17 all 24 steps of the nine recorded
    layers are ours, u and s, v where no spike fired (docs/emulator.md)."""
    root = NETX_TESTS / "gts/pilotnet_lif"
    bias = np.load(root / "image.npy").astype(int)
    recorded = np.load(root / "input.npy")
    for interval, first_bad in ((16, 17), (17, None)):
        trace = Emulator.from_netx(root / "network.net", reset_interval=interval).run(
            24, input_bias=bias
        )
        s = trace.layers[0].s
        bad = [k for k in range(24) if not np.array_equal(s[..., k], recorded[..., k])]
        assert (bad[0] if bad else None) == first_bad, interval
    names = [f"conv-{i}" for i in range(5)] + [f"fc-{i}" for i in range(3)]
    for i, name in enumerate(names, start=1):
        layer = trace.layers[i]
        assert np.array_equal(layer.s, np.load(root / f"{name}.npy").astype(np.int8)), name
        assert np.array_equal(layer.u, np.load(root / f"{name}-u.npy")), name
        quiet = layer.s == 0
        assert np.array_equal(layer.v[quiet], np.load(root / f"{name}-v.npy")[quiet]), name


@pytest.mark.parametrize(
    "layers, message",
    [
        ([dense_layer(np.zeros((2, 3)))], "all weights are zero"),
        ([conv_layer(np.ones((2, 1, 3, 3)), (5, 5, 2))], "input_shape"),
        ([{"type": "pool"}], "not implemented by netx"),
    ],
)
def test_bad_networks_are_user_errors(tmp_path, layers, message):
    path = tmp_path / "bad.net"
    if layers[0]["type"] == "pool":
        import h5py

        with h5py.File(path, "w") as f:
            f.create_dataset("layer/0/type", (1,), "S10", [b"pool"])
    else:
        write_layers(path, layers)
    with pytest.raises((UserError, ValueError), match=message):
        Emulator.from_netx(path)


def test_runs_on_cuda_when_available(tmp_path):
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device")
    path, kw, inputs = _build(tmp_path, 5, "conv", 8)
    cpu = Emulator.from_netx(path, **kw).run(9, **inputs)
    for mode in ("dense", "sparse"):
        _same(cpu, Emulator.from_netx(path, device="cuda", mode=mode, **kw).run(9, **inputs))
