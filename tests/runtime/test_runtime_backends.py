"""Backends by name, the streaming split runtime and its time line, on a tiny deployment."""

from __future__ import annotations

import numpy as np
import pytest

from snn_deploy.errors import UserError


@pytest.fixture(scope="module")
def spec(tiny_deploy):
    from snn_deploy.deploy import load_deployment

    return load_deployment(tiny_deploy)


@pytest.fixture(scope="module")
def frame_and_cloud(sim_data, spec):
    from snn_deploy.data.kitti import KittiDataset
    from snn_deploy.encoding.spikecloud import encode_points

    frame = KittiDataset(sim_data, "all").load("000000")
    return frame, encode_points(frame.points, spec.recipe.encoding, frame.scanline)


def make_runtime(spec, backbone, realtime=False, dt=0.01):
    from snn_deploy.models.decode import DecodeConfig
    from snn_deploy.runtime.stream import HostNetwork, SplitRuntime

    return SplitRuntime(
        spec, backbone, HostNetwork(spec.host), spec.recipe.encoding,
        DecodeConfig.from_recipe(spec.recipe), dt, realtime=realtime,
    )  # fmt: skip


def test_registry_names_and_errors(spec):
    from snn_deploy.runtime.backends import available_backends, get_backend

    assert available_backends() == ["emulator", "lava", "torch"]
    with pytest.raises(UserError, match="unknown backend 'loihi'"):
        get_backend("loihi", spec)
    with pytest.raises(UserError, match="takes no option"):
        get_backend("emulator", spec, checkpoint="x.pt")


def test_schedule_and_taps_from_the_manifest(spec):
    sched = spec.schedule
    assert sched.num_scanlines == 8 and sched.steps_per_scanline == 1
    assert sched.flush_steps == 4  # four layers, one step of delay each
    assert [t.layer for t in spec.taps] == [2, 3]
    assert [tuple(w) for w in sched.tap_windows] == [(3, 11), (4, 12)]


def test_streamed_tap_sums_equal_a_whole_emulator_run(spec, frame_and_cloud):
    """The runtime's per-step accumulation == the emulator's whole-frame trace summed over the
    manifest's windows (two independent paths through the same integers)."""
    from snn_deploy.emulator import Emulator
    from snn_deploy.runtime.backends import get_backend

    frame, cloud = frame_and_cloud
    with get_backend("emulator", spec) as bb:
        fr = make_runtime(spec, bb).run_frame(frame, cloud)
    kw = spec.netx_network_kwargs()
    emu = Emulator.from_netx(kw.pop("net_config"), **kw)
    steps = spec.schedule.num_steps
    trace = emu.run(steps, input_spikes=spec.graded_input(cloud), record=("s",))
    for tap, (a, b), streamed in zip(spec.taps, spec.schedule.tap_windows, fr.spike_sums,
                                     strict=True):  # fmt: skip
        whole = trace.layers[tap.layer].s[..., a:b].astype(np.int64).sum(-1)
        assert np.array_equal(streamed, whole.transpose(2, 0, 1))
    assert sum(int(s.sum()) for s in fr.spike_sums) > 0, "the fixture should spike"
    assert len(fr.update_s) == spec.schedule.num_scanlines and fr.final_s > 0
    assert fr.t_tot_s == pytest.approx(fr.pipeline.t_bbtot_s + fr.head_s)
    assert fr.pipeline.t_bbtot_s >= spec.schedule.num_scanlines * 0.01  # never before the scan ends


def test_realtime_waits_for_each_scanline(spec, frame_and_cloud):
    from snn_deploy.runtime.backends import get_backend

    frame, cloud = frame_and_cloud
    dt = 0.02
    with get_backend("emulator", spec) as bb:
        fr = make_runtime(spec, bb, realtime=True, dt=dt).run_frame(frame, cloud)
    starts = np.array(fr.pipeline.start_s)
    assert np.all(starts >= dt * np.arange(1, spec.schedule.num_scanlines + 1) - 1e-4)
    late = [k for k, f in enumerate(fr.pipeline.finish_s) if f > (k + 2) * dt]
    assert list(fr.missed_slots) == late


def test_torch_backend_runs_the_float_checkpoint_without_delay(spec, frame_and_cloud, tiny_deploy):
    from snn_deploy.runtime.backends import get_backend
    from snn_deploy.runtime.stream import tap_windows

    frame, cloud = frame_and_cloud
    with pytest.raises(UserError, match="--checkpoint"):
        get_backend("torch", spec)  # the manifest records only the file name
    ckpt = tiny_deploy.parent / "tiny.pt"
    with get_backend("torch", spec, checkpoint=str(ckpt)) as bb:
        assert not bb.delay_per_layer
        assert tap_windows(spec, bb) == [(0, 8), (0, 8)]
        fr = make_runtime(spec, bb).run_frame(frame, cloud)
    assert [s.shape for s in fr.spike_sums] == [t.torch_shape for t in spec.taps]


@pytest.mark.parametrize("name", ["torch", "emulator"])
def test_only_a_delayed_backbone_runs_and_times_the_flush_steps(
    name, spec, frame_and_cloud, tiny_deploy
):
    """The torch backbone has no per-layer delay: it runs the frame's scanline steps only and
    its final update is the last scanline's update (T_BbTot ends there); the emulator keeps
    Lava's delay and times its flush steps as the final update."""
    from snn_deploy.runtime.backends import get_backend

    frame, cloud = frame_and_cloud
    sched = spec.schedule
    options = {"checkpoint": str(tiny_deploy.parent / "tiny.pt")} if name == "torch" else {}
    with get_backend(name, spec, **options) as bb:
        stepped = []
        real_step = bb.step
        bb.step = lambda p: stepped.append(p) or real_step(p)
        fr = make_runtime(spec, bb).run_frame(frame, cloud)
    scan_steps = sched.num_scanlines * sched.steps_per_scanline
    if name == "torch":
        assert len(stepped) == fr.steps == scan_steps
        assert fr.final_s == 0.0
        assert fr.pipeline.t_bbtot_s == fr.pipeline.finish_s[-1]
    else:
        assert len(stepped) == fr.steps == scan_steps + sched.flush_steps == sched.num_steps
        assert fr.final_s > 0
        assert fr.pipeline.t_bbtot_s > fr.pipeline.finish_s[-1]


def test_torch_backend_refuses_another_checkpoint(spec, tmp_path, tiny_recipe):
    from snn_deploy.models.checkpoint import build_model, save_checkpoint
    from snn_deploy.recipe import load_recipe
    from snn_deploy.runtime.backends import get_backend

    other = tmp_path / "other.pt"
    save_checkpoint(other, build_model(load_recipe(tiny_recipe)), tiny_recipe)  # untouched weights
    with pytest.raises(UserError, match="not the checkpoint"):
        get_backend("torch", spec, checkpoint=str(other))


@pytest.mark.lava
@pytest.mark.slow
def test_lava_backend_gives_the_emulators_tap_sums(spec, frame_and_cloud):
    from snn_deploy.runtime.backends import get_backend

    frame, cloud = frame_and_cloud
    sums = {}
    for name in ("lava", "emulator"):
        with get_backend(name, spec) as bb:
            sums[name] = make_runtime(spec, bb).run_frame(frame, cloud).spike_sums
    for a, b in zip(sums["lava"], sums["emulator"], strict=True):
        assert np.array_equal(a, b)


def test_backend_takes_the_device_the_cli_checked(spec, monkeypatch):
    """``--device`` is checked once, by the CLI's ``check_device``: a backend takes ``cuda:N``
    as it comes and makes no check of its own."""
    from snn_deploy.deploy import Deployment
    from snn_deploy.runtime.backends import get_backend

    monkeypatch.setattr(Deployment, "emulator", lambda self, device, mode="dense": (device, mode))
    assert get_backend("emulator", spec, device="cuda:1").emulator == ("cuda:1", "dense")
    assert get_backend("emulator", spec, "cpu", mode="sparse").emulator == ("cpu", "sparse")
