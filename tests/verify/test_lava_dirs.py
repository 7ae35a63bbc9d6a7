"""Where Lava's sockets and record files go: a short private socket directory whatever ``TMPDIR``
is, removed afterwards; a full ``TMPDIR`` is an error line before any Lava process starts."""

from __future__ import annotations

import multiprocessing
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from snn_deploy.errors import UserError

ROOT = Path(__file__).resolve().parents[2]


def _long_dir(tmp_path: Path) -> Path:
    d = tmp_path / ("x" * 60) / ("y" * 60)
    d.mkdir(parents=True)
    return d


def test_the_socket_directory_is_short_private_and_removed(tmp_path, monkeypatch):
    from snn_deploy.lava.env import private_socket_dir

    monkeypatch.setattr(tempfile, "tempdir", str(_long_dir(tmp_path)))
    config = multiprocessing.current_process()._config
    before = config.get("tempdir")
    with private_socket_dir() as d:
        assert len(str(d / "listener-12345678")) < 100
        assert (d.stat().st_mode & 0o777) == 0o700
        assert config["tempdir"] == str(d)
        from multiprocessing import util

        assert util.get_temp_dir() == str(d)
    assert not d.exists()
    assert config.get("tempdir") == before


@pytest.mark.lava
def test_a_full_tmpdir_is_refused_before_lava_starts(tmp_path, monkeypatch):
    import errno

    from snn_deploy.lava import run as lava_run
    from snn_deploy.lava.recorders import process

    def full(*_a):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(process.os, "posix_fallocate", full)
    with pytest.raises(UserError, match="cannot make Lava's record files there .No space left"):
        lava_run._record_file(str(tmp_path / "r.npy"), (4, 4, 2), 8, str(tmp_path))


def _cli(args, tmpdir: Path, timeout: float) -> subprocess.CompletedProcess:
    """The CLI in its own session; on a timeout (a hang) the whole session is killed, Lava's
    workers with it."""
    import signal

    env = dict(os.environ, TMPDIR=str(tmpdir), PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "snn_deploy.cli.main", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # fmt: skip
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"{' '.join(args[:1])} hung for {timeout} s")
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@pytest.fixture
def deployment(tmp_path_factory):
    from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint
    from snn_deploy.data.simulator import simulate_dataset

    base = tmp_path_factory.mktemp("lava-dirs")
    simulate_dataset(base / "sim", 1, seed=1)
    compile_checkpoint("default", base / "dep", CompileOptions(progress=False))
    return base


@pytest.mark.lava
@pytest.mark.slow
def test_run_on_lava_under_a_long_tmpdir(deployment, tmp_path):
    """Before: "AF_UNIX path too long" from Lava's shared-memory manager."""
    tmpdir = _long_dir(tmp_path)
    r = _cli(["run", str(deployment / "dep"), "--data", str(deployment / "sim"), "--frames", "1",
              "--backend", "lava", "-o", str(tmp_path / "out")], tmpdir, 300)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert list(tmpdir.iterdir()) == []


@pytest.fixture
def small_tmpfs(tmp_path):
    """A 256 KiB file system, 40 KiB of it free (mounting needs root: skipped elsewhere)."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)],
                       capture_output=True)  # fmt: skip
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        with open(mnt / "fill", "wb") as fh:
            fh.write(b"\0" * (216 << 10))
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


@pytest.mark.lava
@pytest.mark.slow
def test_run_on_lava_with_a_full_tmpdir_is_an_error_not_a_hang(deployment, tmp_path, small_tmpfs):
    """Before: a recorder's memory-mapped write into its sparse file got SIGBUS, the worker
    died and the runtime waited for it forever (zombie workers)."""
    r = _cli(["run", str(deployment / "dep"), "--data", str(deployment / "sim"), "--frames", "1",
              "--backend", "lava", "-o", str(tmp_path / "out")], small_tmpfs, 120)  # fmt: skip
    assert r.returncode == 1, r.stderr[-2000:]
    assert "cannot make Lava's record files" in r.stderr
    assert sorted(p.name for p in small_tmpfs.iterdir()) == ["fill"]
    assert not (tmp_path / "out").exists()


def test_private_socket_dir_refuses_when_no_directory_fits(monkeypatch):
    from snn_deploy.lava import env

    monkeypatch.setattr(env, "_usable", lambda _parent: None)
    with pytest.raises(UserError, match="set TMPDIR to a short writable directory"):
        with env.private_socket_dir():
            pass


def _children_of(pid: int) -> list[int]:
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_bytes().rsplit(b")", 1)[1].split()
            except OSError:
                continue
            if int(stat[1]) == pid:
                found.append(int(entry))
    return found


@pytest.mark.lava
@pytest.mark.slow
def test_a_lava_worker_that_dies_is_an_error_not_a_hang(deployment, tmp_path):
    """A worker killed mid-run (as SIGBUS or the out-of-memory killer would): Lava's runtime
    would wait for its answer forever; the run stops with an error line and no process left."""
    import signal
    import time

    deploy = tmp_path / "dep-watched"
    os.symlink(deployment / "dep", deploy)  # a path only this test's processes name
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "snn_deploy.cli.main", "run", str(deploy), "--data",
         str(deployment / "sim"), "--frames", "1", "--backend", "lava", "-o",
         str(tmp_path / "out")], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, start_new_session=True,
    )  # fmt: skip
    try:
        end = time.monotonic() + 120
        while len(_children_of(proc.pid)) < 3 and time.monotonic() < end:
            time.sleep(0.2)
        # every worker up (the set unchanged for 0.4 s), then one killed while the run goes on
        workers, stable = _children_of(proc.pid), 0
        while stable < 2 and time.monotonic() < end:
            time.sleep(0.2)
            now = _children_of(proc.pid)
            stable = stable + 1 if now == workers else 0
            workers = now
        assert len(workers) >= 3, "Lava did not start"
        os.kill(max(workers), signal.SIGKILL)
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail("the run waited for its dead worker")
    assert proc.returncode == 1, err[-2000:]
    assert "a Lava process died" in err and "SIGKILL" in err, err[-2000:]
    assert not _children_of(proc.pid)
    assert not [p for p in os.listdir("/proc") if p.isdigit() and str(deploy).encode() in
                _cmdline(p)]  # fmt: skip
    assert not (tmp_path / "out").exists()


def _cmdline(pid: str) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def test_a_signal_during_the_removal_waits_for_its_end(tmp_path, monkeypatch):
    """A Ctrl-C (or the CLI's SIGTERM) that arrives while Lava's work directory is being
    removed is raised once the directory is gone: raised inside ``rmtree`` it left the
    directory half removed (what ``verify`` interrupted at a frame's end left in TMPDIR)."""
    import signal

    from snn_deploy.lava.env import work_dir

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    real_unlink = os.unlink
    calls = []

    def unlink(path, *args, **kwargs):  # the signal arrives after the first file is removed
        real_unlink(path, *args, **kwargs)
        calls.append(path)
        if len(calls) == 1:
            signal.raise_signal(signal.SIGINT)

    with pytest.raises(KeyboardInterrupt):
        with work_dir("snn-deploy-lava-") as d:
            for i in range(5):
                Path(d, f"layer{i}_s.npy").write_bytes(b"x")
            monkeypatch.setattr(os, "unlink", unlink)
    monkeypatch.undo()
    assert len(calls) == 5 and not Path(d).exists()
