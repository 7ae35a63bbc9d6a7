"""SIGTERM, SIGHUP and SIGINT stop a command cleanly: exit 128 + signal, no process, temporary
directory, hidden partial output or shared-memory segment left; an interrupted ``--force``
leaves the old or the new output in place, never none."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

CLI = [sys.executable, "-m", "snn_deploy.cli.main"]


def _env(tmpdir: Path) -> dict:
    env = dict(os.environ, TMPDIR=str(tmpdir))
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _shm() -> set[str]:
    return {s for s in os.listdir("/dev/shm") if s.startswith("psm_")}


def _leaked(names: set[str]) -> set[str]:
    """The segments among ``names`` that no live process maps (others' running Lava jobs map
    theirs)."""
    mapped = set()
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                maps = Path(f"/proc/{pid}/maps").read_text()
            except OSError:
                continue
            mapped.update(n for n in names if n in maps)
    return {n for n in names if n not in mapped and os.path.exists(f"/dev/shm/{n}")}


def _processes_naming(text: str) -> list[int]:
    found = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if text in cmd:
            found.append(int(pid))
    return found


def _wait_for(pred, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.2)
    return False


@contextlib.contextmanager
def _reaped(proc: subprocess.Popen):
    """Kill and wait for ``proc`` on the way out if it is still running (a failed assert or a
    timeout must not leave the command behind)."""
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _interrupt(argv, tmp_path, started, sig, after_s=1.0, bound_s=30.0):
    """Start ``argv``, wait until ``started()``, wait ``after_s``, send ``sig`` to the process
    alone (as ``kill`` does); returns (exit code, stderr) and asserts it stopped in ``bound_s``."""
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir(exist_ok=True)
    proc = subprocess.Popen(CLI + argv, env=_env(tmpdir), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    with _reaped(proc):
        assert _wait_for(lambda: started(tmpdir) or proc.poll() is not None, 180)
        assert proc.poll() is None, "finished before it could be interrupted"
        time.sleep(after_s)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=bound_s)
    return proc.returncode, err, tmpdir


@pytest.mark.lava
@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_signal_during_verify_leaves_nothing(inputs, tmp_path, sig):
    deploy = tmp_path / "dep"
    os.symlink(inputs["deploy"], deploy)  # a path only this test's processes name
    shm = _shm()

    def lava_started(tmpdir):
        return any(p.name.startswith("snn-deploy-lava-") for p in tmpdir.iterdir())

    code, err, tmpdir = _interrupt(
        ["verify", str(deploy), "--data", str(inputs["data"]), "--frames", "2", "--quiet"],
        tmp_path, lava_started, sig,
    )  # fmt: skip
    assert code == 128 + sig, err[-2000:]
    assert "Traceback" not in err
    assert _wait_for(lambda: not list(tmpdir.iterdir()), 5), list(tmpdir.iterdir())
    assert _wait_for(lambda: not _processes_naming(str(deploy)), 5)
    assert not _leaked(_shm() - shm)


@pytest.mark.lava
@pytest.mark.slow
def test_sigterm_during_run_on_lava_leaves_nothing(inputs, tmp_path):
    deploy = tmp_path / "dep"
    os.symlink(inputs["deploy"], deploy)
    out = tmp_path / "out"
    shm = _shm()

    def lava_started(tmpdir):
        return any(p.name.startswith("snn-deploy-lava-") for p in tmpdir.iterdir())

    code, err, tmpdir = _interrupt(
        ["run", str(deploy), "--data", str(inputs["data"]), "--frames", "2", "--backend",
         "lava", "-o", str(out), "--json"],
        tmp_path, lava_started, signal.SIGTERM,
    )  # fmt: skip
    assert code == 128 + signal.SIGTERM, err[-2000:]
    assert _wait_for(lambda: not list(tmpdir.iterdir()), 5)
    assert _wait_for(lambda: not _processes_naming(str(deploy)), 5)
    assert not _leaked(_shm() - shm)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dep", "tmp"]  # no .out.tmp-*


@pytest.mark.slow
def test_sigterm_during_simulate_leaves_no_hidden_partial_output(tmp_path):
    out = tmp_path / "sim"

    def building(_tmpdir):
        return any(p.name.startswith(".sim.tmp-") for p in tmp_path.iterdir())

    code, err, _ = _interrupt(["simulate", "-o", str(out), "--frames", "500"], tmp_path,
                              building, signal.SIGTERM, after_s=0.5)  # fmt: skip
    assert code == 128 + signal.SIGTERM, err[-2000:]
    assert "interrupted by SIGTERM" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tmp"]


@pytest.mark.slow
@pytest.mark.parametrize("after_s", [0.0, 0.3, 0.8])
def test_an_interrupted_force_replacement_leaves_a_whole_output(tmp_path, after_s):
    """SIGTERM at several moments of ``simulate --force``: the old dataset or the new one is
    there, complete, and nothing hidden is left beside it."""
    from snn_deploy.data.simulator import simulate_dataset

    out = tmp_path / "sim"
    simulate_dataset(out, 1, seed=0)
    old = sorted(p.relative_to(out) for p in out.rglob("*"))

    def building(_tmpdir):
        return any(p.name.startswith(".sim.") for p in tmp_path.iterdir())

    code, err, _ = _interrupt(
        ["simulate", "-o", str(out), "--frames", "40", "--seed", "1", "--force"],
        tmp_path, building, signal.SIGTERM, after_s=after_s,
    )  # fmt: skip
    assert code == 128 + signal.SIGTERM, err[-2000:]
    now = sorted(p.relative_to(out) for p in out.rglob("*"))
    assert now == old or len(now) > len(old)  # the old one, or the complete new one
    assert (out / "sensor.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim", "tmp"]


@pytest.mark.slow
def test_two_compiles_into_the_same_deploy_cannot_both_succeed(inputs, tmp_path):
    out = tmp_path / "dep"
    cmd = CLI + ["compile", str(inputs["ckpt"]), "-o", str(out), "--quiet"]
    env = _env(tmp_path)
    first = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             text=True)  # fmt: skip
    with _reaped(first):
        assert _wait_for(lambda: (tmp_path / ".dep.lock").exists() or first.poll() is not None, 60)
        second = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
        first.communicate(timeout=120)
    if (tmp_path / ".dep.lock").exists() or first.returncode != 0:
        pytest.fail("the first compile did not finish cleanly")
    assert first.returncode == 0
    assert second.returncode == 1
    assert "another snn-deploy command is writing it" in second.stderr or "use --force" in (
        second.stderr
    )


def _descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (from /proc: its children, theirs, ...)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if stat[0] != "Z":
                children.setdefault(int(stat[1]), []).append(int(entry))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.lava
@pytest.mark.slow
def test_sigkill_of_verify_takes_lavas_processes_with_it(inputs, tmp_path):
    """SIGKILL runs no clean-up, so Lava's workers, its shared-memory manager and (then) the
    resource tracker must end by themselves: the kernel kills the workers with the command
    (``PR_SET_PDEATHSIG``), and the tracker ends when the last of them has."""
    deploy = tmp_path / "dep"
    os.symlink(inputs["deploy"], deploy)
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    cmd = CLI + ["verify", str(deploy), "--data", str(inputs["data"]), "--frames", "2", "--quiet"]
    proc = subprocess.Popen(cmd, env=_env(tmpdir), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    with _reaped(proc):
        workers = lambda: len(_descendants(proc.pid)) > 3  # noqa: E731 - Lava's processes are up
        assert _wait_for(lambda: workers() or proc.poll() is not None, 180)
        assert proc.poll() is None, "finished before it could be killed"
        below = _descendants(proc.pid)
        proc.kill()
        proc.wait()
    try:
        assert _wait_for(lambda: not any(map(_alive, below)), 15), [
            Path(f"/proc/{p}/cmdline").read_bytes()[:80] for p in below if _alive(p)
        ]
    finally:
        for pid in below:  # never leave them to the next test
            with contextlib.suppress(OSError):
                if _alive(pid):
                    os.kill(pid, signal.SIGKILL)


@pytest.mark.lava
def test_a_signal_while_lava_stops_still_ends_every_process(tmp_path, monkeypatch, capfd):
    """A signal that arrives while Lava's runtime is being stopped (between two frames of
    ``verify``, say) cut the stop short: Lava's processes outlived it, their socket directory
    was removed under them (a finalizer's traceback) and their shared memory was left to the
    resource tracker's "leaked shared_memory objects" warning. Now the clean-up finishes
    first, then the interrupt goes on."""
    import multiprocessing

    import numpy as np

    from snn_deploy.lava import run as lava_run
    from snn_deploy.netx.testing import conv_layer, write_layers

    path = tmp_path / "net.net"
    write_layers(path, [conv_layer(np.full((2, 1, 3, 3), 8), (4, 4, 2), padding=(1, 1))])
    real_stop = lava_run._stop_with_timeout

    def signal_while_stopping(net, timeout_s):
        real_stop(net, 0.0)  # Lava's stop is under way in its thread ...
        raise KeyboardInterrupt  # ... when the signal comes

    monkeypatch.setattr(lava_run, "_stop_with_timeout", signal_while_stopping)
    shm = _shm()
    with pytest.raises(KeyboardInterrupt):
        lava_run.run_netx(path, 4, input_spikes=np.ones((4, 4, 1, 4)), input_shape=(4, 4, 1))
    assert not multiprocessing.active_children()
    assert not _leaked(_shm() - shm)
    time.sleep(1.0)  # a straggler's finalizer would print by now
    assert "Traceback" not in capfd.readouterr().err
