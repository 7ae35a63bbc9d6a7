"""Frames in parallel (``snn_deploy.parallel``): the same bytes as one process whatever the
workers (local processes, a local Ray cluster), a resumable ``eval -o``, a failing frame named."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_runner import cli

ROOT = Path(__file__).resolve().parents[2]


def _out_of_memory_at_three(x: int) -> int:
    if x == 3:
        raise MemoryError
    return x


def _square(x: int) -> int:
    if x == 3:
        raise ValueError("three is refused")
    time.sleep(0.05 * (5 - x))  # later frames finish first: the merge must restore the order
    return x * x


@pytest.fixture(scope="module")
def frames_data(tmp_path_factory):
    from snn_deploy.data.simulator import simulate_dataset

    root = tmp_path_factory.mktemp("par") / "sim"
    simulate_dataset(root, 4, seed=7)
    return root


@pytest.fixture(scope="module")
def one_process(default_deploy, frames_data):
    """``eval --json`` of one process (a fresh one, this checkout's): the bytes every other
    way must give."""
    result = subprocess.run(
        [sys.executable, "-c", "from snn_deploy.cli.main import main; main()", "eval",
         str(default_deploy), "--data", str(frames_data), "--split", "all", "--json"],
        capture_output=True, text=True, env=_env(), check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return result.stdout


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def test_map_frames_keeps_the_order_and_names_a_failing_frame():
    from snn_deploy.parallel import FrameBug, FrameFailed, Workers, map_frames

    for workers in (Workers(), Workers(2)):
        seen: list[int] = []
        got = map_frames(_square, [0, 1, 2, 4], workers, on_result=lambda i, _, s=seen: s.append(i))
        assert got == [0, 1, 4, 16]
        assert sorted(seen) == [0, 1, 2, 3]
    # a bug in one process propagates as it is; from a worker it names its frame, as a bug (the
    # CLI's internal error), and a user's error stays one (test_a_failing_frame_is_named_...)
    with pytest.raises(ValueError, match=r"three is refused"):
        map_frames(_square, [0, 1, 2, 3, 4], Workers())
    with pytest.raises(FrameBug, match=r"frame 3: ValueError: three is refused"):
        map_frames(_square, [0, 1, 2, 3, 4], Workers(2))
    with pytest.raises(FrameFailed, match=r"frame 3: out of memory"):
        map_frames(_out_of_memory_at_three, [0, 1, 2, 3], Workers(2))


def test_cluster_without_ray_names_the_extra(monkeypatch):
    from snn_deploy.errors import UserError
    from snn_deploy.parallel import check_workers

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(UserError, match=r"`cluster` extra.*snn-deploy\[cluster\]"):
        check_workers(None, "127.0.0.1:6379")


def test_cluster_where_nothing_answers_is_refused_at_once():
    pytest.importorskip("ray", reason="the cluster extra (Ray) is not installed")
    import socket

    from snn_deploy.errors import UserError
    from snn_deploy.parallel import check_workers

    with socket.socket() as sock:  # a port that was free a moment ago: nothing listens there
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    t0 = time.monotonic()
    with pytest.raises(UserError, match=rf"--cluster ray://127.0.0.1:{port}: nothing answers"):
        check_workers(None, f"ray://127.0.0.1:{port}")
    assert time.monotonic() - t0 < 15  # not Ray's minutes of waiting for its control store


def test_eval_workers_2_gives_the_bytes_of_one_process(default_deploy, frames_data, one_process,
                                                       tmp_path, capsys):  # fmt: skip
    args = ["eval", default_deploy, "--data", frames_data, "--split", "all"]
    code, out, err = cli([*args, "--json", "--workers", "2"], capsys)
    assert code == 0, err
    assert out == one_process
    assert json.loads(out)["frames"] == "4 frames"
    # -o OUT: eval.json is the --json report, byte for byte
    code, out, err = cli([*args, "--workers", "2", "-o", tmp_path / "ev"], capsys)
    assert code == 0, err
    assert (tmp_path / "ev" / "eval.json").read_text() == one_process
    assert len(list((tmp_path / "ev" / "frames").glob("*.json"))) == 4
    code, _, err = cli([*args, "-o", tmp_path / "ev"], capsys)  # an earlier output: --force
    assert code == 1 and "--force" in err


def test_eval_interrupted_then_resumed(default_deploy, frames_data, one_process, tmp_path,
                                       capsys, monkeypatch):  # fmt: skip
    from snn_deploy.app import evaluate

    out = tmp_path / "ev"
    args = ["eval", default_deploy, "--data", frames_data, "--split", "all", "-o", out]
    real = evaluate.EvalFrame.__call__
    calls = []

    def interrupted_at_third(self, frame_id):
        calls.append(frame_id)
        if len(calls) == 3:
            raise KeyboardInterrupt  # Ctrl-C while the third frame runs
        return real(self, frame_id)

    monkeypatch.setattr(evaluate.EvalFrame, "__call__", interrupted_at_third)
    code, _, _ = cli(args, capsys)
    assert code == 130
    assert not (out / "eval.json").exists()
    assert sorted(p.name for p in (out / "frames").iterdir()) == ["000000.json", "000001.json"]
    monkeypatch.setattr(evaluate.EvalFrame, "__call__", real)
    # another input is refused by name, and leaves the frames alone
    code, _, err = cli([*args[:-2], "--frames", "3", "-o", out, "--resume"], capsys)
    assert code == 1 and "another frames" in err, err
    code, _, err = cli([*args, "--resume", "--region", "bev-grid"], capsys)
    assert code == 1 and "another region" in err, err
    calls.clear()
    monkeypatch.setattr(evaluate.EvalFrame, "__call__", lambda s, f: calls.append(f) or real(s, f))
    code, _, err = cli([*args, "--resume"], capsys)
    assert code == 0, err
    assert calls == ["000002", "000003"]  # the frames done are kept
    assert (out / "eval.json").read_text() == one_process


def test_eval_workers_stopped_by_sigint_leaves_no_report(default_deploy, frames_data, tmp_path):
    out = tmp_path / "ev"
    proc = subprocess.Popen(
        [sys.executable, "-c", "from snn_deploy.cli.main import main; main()", "eval",
         str(default_deploy), "--data", str(frames_data), "--split", "all", "--workers", "2",
         "-o", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=_env(),
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while not list((out / "frames").glob("*.json")) and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert not (out / "eval.json").exists()
    done = list((out / "frames").glob("*.json"))
    assert 1 <= len(done) < 4  # stopped midway, its finished frames kept
    assert not [p for p in out.rglob(".*part*")]  # no half-written record


def test_a_failing_frame_is_named_and_no_report_written(default_deploy, frames_data, tmp_path,
                                                        capsys):  # fmt: skip
    data = tmp_path / "sim"
    shutil.copytree(frames_data, data)
    (data / "training" / "velodyne" / "000002.bin").write_bytes(b"\0" * 10)  # not N x 16 bytes
    out = tmp_path / "ev"
    code, _, err = cli(["eval", default_deploy, "--data", data, "--split", "all", "--workers",
                        "2", "-o", out], capsys)  # fmt: skip
    assert code == 1
    assert "frame 000002" in err and "000002.bin" in err, err
    import multiprocessing

    # the other worker was ended, not left running (reaped within seconds on a loaded machine)
    deadline = time.monotonic() + 15
    while multiprocessing.active_children() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not multiprocessing.active_children()
    assert not (out / "eval.json").exists()
    assert "000002.json" not in [p.name for p in (out / "frames").iterdir()]


def _unshare_works() -> str | None:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip is not installed"
    probe = subprocess.run(["unshare", "-n", "ip", "link", "set", "lo", "up"],
                           capture_output=True, text=True, check=False)  # fmt: skip
    if probe.returncode:
        return f"no network namespace here ({probe.stderr.strip()[:80]})"
    return None


@pytest.mark.slow
def test_eval_on_a_local_ray_cluster_gives_the_bytes_of_one_process(
    default_deploy, frames_data, one_process, tmp_path
):
    pytest.importorskip("ray", reason="the cluster extra (Ray) is not installed")
    reason = _unshare_works()
    if reason:
        pytest.skip(reason)
    ray_bin = Path(sys.executable).with_name("ray")
    port = 20000 + os.getpid() % 20000
    # a network namespace of its own: Ray then binds 127.0.0.1 and its traffic stays on loopback;
    # GRPC_POLL_STRATEGY=poll: Ray Client's server aborts in grpc's epoll1 poller here
    cli_py = f"'{sys.executable}' -c 'from snn_deploy.cli.main import main; main()' eval"
    args = f"'{default_deploy}' --data '{frames_data}' --split all --json"
    script = f"""ip link set lo up
GRPC_POLL_STRATEGY=poll '{ray_bin}' start --head --num-cpus 2 --port {port} \\
  --ray-client-server-port {port + 1} --include-dashboard=false --disable-usage-stats \\
  > '{tmp_path}/ray.log' 2>&1 || exit 3
{cli_py} {args} --cluster 127.0.0.1:{port} > '{tmp_path}/out.json' &&
{cli_py} {args} --cluster ray://127.0.0.1:{port + 1} > '{tmp_path}/client.json'
rc=$?
'{ray_bin}' stop --force > /dev/null 2>&1
exit $rc
"""
    result = subprocess.run(["unshare", "-n", "bash", "-c", script], capture_output=True,
                            text=True, env=_env(), timeout=300, check=False)  # fmt: skip
    log = (tmp_path / "ray.log").read_text() if (tmp_path / "ray.log").exists() else ""
    assert result.returncode == 0, result.stderr[-2000:] + log[-1000:]
    assert (tmp_path / "client.json").read_text() == one_process  # Ray Client (ray://)
    assert (tmp_path / "out.json").read_text() == one_process


def test_run_workers_2_writes_the_result_files_of_one_process(default_deploy, frames_data,
                                                              tmp_path, capsys):  # fmt: skip
    args = ["run", default_deploy, "--data", frames_data, "--frames", "2", "--repeats", "1"]
    code, _, err = cli([*args, "-o", tmp_path / "one"], capsys)
    assert code == 0, err
    code, _, err = cli([*args, "-o", tmp_path / "two", "--workers", "2", "--json"], capsys)
    assert code == 0, err
    names = sorted(p.name for p in (tmp_path / "one" / "data").iterdir())
    assert names == ["000000.txt", "000001.txt"]
    assert sorted(p.name for p in (tmp_path / "two" / "data").iterdir()) == names
    for name in names:
        one = (tmp_path / "one" / "data" / name).read_bytes()
        assert one and one == (tmp_path / "two" / "data" / name).read_bytes()
    doc = json.loads((tmp_path / "two" / "run.json").read_text())
    assert [f["frame"] for f in doc["frames"]] == ["000000", "000001"]  # in frame order
    assert (tmp_path / "two" / "bev_000001.png").read_bytes()[:4] == b"\x89PNG"
    code, _, err = cli([*args, "-o", tmp_path / "rt", "--workers", "2", "--realtime"], capsys)
    assert code == 1 and "--realtime" in err


def _without_timings(report: dict) -> dict:
    """An energy report without what was timed on this machine: every row whose time basis is
    measured (and the energy priced from that time), the measured dense update and the record
    of every measured time."""
    doc = json.loads(json.dumps(report))
    doc["network"].pop("dense_update_measured_ms")
    assert set(doc["network"].pop("measured_times")) == {"dense_update", "dense_reference_backbone"}
    for part in ("targets", "dense_reference"):
        doc[part] = {k: r for k, r in doc[part].items() if r["T_Bb"]["basis"] != "measured"}
    return doc


def test_energy_workers_2_counts_what_one_process_counts(default_deploy, frames_data, capsys):
    args = ["energy", default_deploy, "--data", frames_data, "--frames", "2", "--format", "json"]
    code, out, err = cli(args, capsys)
    assert code == 0, err
    one = json.loads(out)
    code, out, err = cli([*args, "--workers", "2"], capsys)
    assert code == 0, err
    two = json.loads(out)
    assert one["network"]["frames"] == 2 and one["layers"][1]["synops"] > 0
    assert "cpu" in one["targets"] and "cpu" not in _without_timings(one)["targets"]
    assert _without_timings(two) == _without_timings(one)


def test_workers_where_no_frames_run_in_parallel_are_refused(default_deploy, frames_data,
                                                              tmp_path, capsys):  # fmt: skip
    net = default_deploy / "backbone.net"
    for args, named in (
        (["eval", "default", "--data", frames_data, "--workers", "2"], "--workers"),
        (["eval", "--results", tmp_path, "--data", frames_data, "--cluster", "auto"],
         "--cluster"),
        (["eval", default_deploy, "--data", frames_data, "--resume"], "-o OUT"),
        (["energy", net, "--activity", "0.1", "--workers", "2"], "--workers"),
        (["verify", net, "--input", net, "--workers", "2"], "--workers"),
    ):  # fmt: skip
        code, _, err = cli(args, capsys)
        assert code == 1 and named in err and err.strip().count("\n") == 0, (args, err)
