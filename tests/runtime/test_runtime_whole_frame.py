"""The emulator backend's whole-frame path (``whole_frame=True``, what ``eval DEPLOY`` runs)
against its streaming path: the same tap sums, integer for integer, the same detections and the
same ``eval --json`` bytes, on the packaged ``default`` and ``edge`` deployments."""

from __future__ import annotations

import numpy as np
import pytest
from cli_runner import cli

from snn_deploy.errors import UserError


@pytest.fixture(scope="module", params=["default", "edge"])
def packaged(request, tmp_path_factory):
    """(name, directory, Deployment) of a packaged model compiled for its default target."""
    from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint
    from snn_deploy.deploy import load_deployment

    out = tmp_path_factory.mktemp(f"wf-{request.param}") / "dep"
    compile_checkpoint(request.param, out, CompileOptions(progress=False))
    return request.param, out, load_deployment(out)


def runtime(dep, backbone):
    from snn_deploy.models.decode import DecodeConfig
    from snn_deploy.runtime.stream import HostNetwork, SplitRuntime

    return SplitRuntime(dep, backbone, HostNetwork(dep.host), dep.recipe.encoding,
                        DecodeConfig.from_recipe(dep.recipe), 0.01)  # fmt: skip


def test_whole_frame_tap_sums_equal_the_streamed_ones(packaged, sim_data):
    from snn_deploy.data.kitti import KittiDataset
    from snn_deploy.runtime.backends import get_backend

    _, _, dep = packaged
    ds = KittiDataset(sim_data, "all")
    streamed_bb = get_backend("emulator", dep)
    whole_bb = get_backend("emulator", dep, whole_frame=True)
    assert streamed_bb.streams and not whole_bb.streams
    assert whole_bb.emulator.mode == "sparse"  # the fused C kernels' mode, not the streamed one
    streamed, whole = runtime(dep, streamed_bb), runtime(dep, whole_bb)
    spiking = 0
    for fid in ds.frame_ids:
        frame = ds.load(fid)
        cloud = streamed.encode(frame)
        a, b = streamed.run_frame(frame, cloud), whole.run_frame(frame, cloud)
        assert len(a.spike_sums) == len(b.spike_sums) == len(dep.taps)
        for sa, sb in zip(a.spike_sums, b.spike_sums, strict=True):
            assert sa.dtype == sb.dtype == np.int64
            assert np.array_equal(sa, sb)
            spiking += int(sa.sum())
        assert [(d.cls, d.score, d.box.tolist()) for d in a.detections] == [
            (d.cls, d.score, d.box.tolist()) for d in b.detections
        ]
        assert not b.timed_per_step and a.steps == b.steps == dep.schedule.num_steps
    assert spiking > 0  # the taps spike: the comparison means something


def test_whole_frame_backend_does_not_step(packaged):
    from snn_deploy.runtime.backends import get_backend

    with pytest.raises(UserError, match="whole frames only"):
        get_backend("emulator", packaged[2], whole_frame=True).step(None)


def test_eval_json_bytes_equal_the_streaming_path(packaged, sim_data, capsys, monkeypatch):
    import snn_deploy.runtime.session as session

    _, dep_dir, _ = packaged
    real, whole_frame = session.get_backend, []

    def recording(name, deployment, device="cpu", **options):
        whole_frame.append(options.get("whole_frame", False))
        return real(name, deployment, device, **options)

    args = ["eval", dep_dir, "--data", sim_data, "--split", "all", "--json"]
    monkeypatch.setattr(session, "get_backend", recording)
    code, whole_out, err = cli(args, capsys)
    assert code == 0, err
    assert whole_frame == [True]  # eval takes the whole-frame path

    def streaming(name, deployment, device="cpu", **options):
        options.pop("whole_frame", None)
        return real(name, deployment, device, **options)

    monkeypatch.setattr(session, "get_backend", streaming)
    code, streamed_out, err = cli(args, capsys)
    assert code == 0, err
    assert whole_out.encode() == streamed_out.encode()


def test_a_frame_that_does_not_fit_is_refused_up_front(packaged, sim_data, capsys, monkeypatch):
    """The whole frame's state and spike record are predicted (``Emulator.run_bytes``) and
    refused before anything is allocated: one line, exit 1."""
    import snn_deploy.machine as machine

    _, dep_dir, dep = packaged
    taps = sorted({tap.layer for tap in dep.taps})  # the layers eval reads
    need = dep.emulator("cpu", "sparse").run_bytes(dep.schedule.num_steps, 1, ("s",), taps)
    monkeypatch.setattr(machine, "available_memory", lambda: need - 1)
    args = ["eval", dep_dir, "--data", sim_data, "--split", "all", "--json"]
    code, out, err = cli(args, capsys)
    assert code == 1 and out == ""
    assert "recording s needs about" in err and len(err.strip().splitlines()) == 1
    monkeypatch.setattr(machine, "available_memory", lambda: need)
    code, _, err = cli(args, capsys)
    assert code == 0, err
