"""``snn_deploy.fsutil``: what an output records of itself, ``--force`` against it, the lock, the
all-or-nothing file set and held signals."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from snn_deploy import fsutil
from snn_deploy.errors import UserError


def _output(out: Path, files: dict[str, str], kind: str = "deploy") -> Path:
    with fsutil.claim_output_dir(out, kind, force=True, what=f"a {kind}") as claim:
        tmp = claim.make_tmp()
        for rel, text in files.items():
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).write_text(text)
        claim.install()
    return out


def test_an_installed_output_records_every_path_and_its_command(tmp_path):
    out = _output(tmp_path / "d", {"a.txt": "1", "sub/b.txt": "2"})
    doc = json.loads((out / fsutil.OUTPUT_RECORD).read_text())
    assert doc["kind"] == "deploy" and doc["what"] == "a deploy"
    assert doc["files"] == ["a.txt", "sub/b.txt"] and doc["dirs"] == ["sub"]
    assert fsutil.foreign_paths(out, fsutil.read_record(out)) == []


def test_force_replaces_an_earlier_output_but_not_a_file_put_into_it(tmp_path):
    out = _output(tmp_path / "d", {"a.txt": "old"})
    _output(out, {"a.txt": "new"})  # only what the earlier run wrote: replaced
    assert (out / "a.txt").read_text() == "new"
    (out / "NOTES.txt").write_text("mine")
    (out / "mine").mkdir()
    (out / "mine" / "x").write_text("mine")
    with pytest.raises(UserError, match=r"holds .*/d/NOTES.txt and 1 more, which snn-deploy"):
        fsutil.claim_output_dir(out, "deploy", force=True)
    assert (out / "NOTES.txt").read_text() == "mine" and (out / "mine" / "x").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]  # no lock, no temp left


def test_a_listed_file_turned_into_a_directory_is_foreign(tmp_path):
    out = _output(tmp_path / "d", {"a.txt": "old"})
    (out / "a.txt").unlink()
    (out / "a.txt").mkdir()
    with pytest.raises(UserError, match="a.txt, which snn-deploy did not write"):
        fsutil.claim_output_dir(out, "deploy", force=True)


def test_another_commands_output_and_an_unrecorded_one_are_refused(tmp_path):
    out = _output(tmp_path / "d", {"a.txt": "x"}, kind="run")
    with pytest.raises(UserError, match="holds a run, not a deployment"):
        fsutil.claim_output_dir(out, "deploy", force=True, what="a deployment")
    (out / fsutil.OUTPUT_RECORD).write_text("{not json")
    with pytest.raises(UserError, match="left alone even with --force"):
        fsutil.claim_output_dir(out, "run", force=True)


def test_the_lock_never_follows_a_planted_symlink(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (tmp_path / ".d.lock").symlink_to(outside / "victim")
    with pytest.raises(UserError, match="symbolic link"):
        fsutil.claim_output_dir(tmp_path / "d", "deploy")
    assert not (outside / "victim").exists() and not (tmp_path / "d").exists()
    # a link to an existing file: neither opened for writing nor replaced
    (outside / "file").write_text("keep")
    (tmp_path / ".m.pt.lock").symlink_to(outside / "file")
    with pytest.raises(UserError, match="symbolic link"):
        with fsutil.output_lock(tmp_path / "m.pt"):
            pass
    assert (outside / "file").read_text() == "keep"


def test_a_lock_file_left_by_a_killed_command_is_taken_over(tmp_path):
    (tmp_path / ".d.lock").write_text("")  # no flock on it: its holder is gone
    fsutil.claim_output_dir(tmp_path / "d", "deploy").close()
    assert list(tmp_path.iterdir()) == []


def test_an_output_file_has_one_writer_at_a_time(tmp_path):
    with fsutil.output_lock(tmp_path / "m.pt"):
        with pytest.raises(UserError, match="another snn-deploy command is writing it"):
            with fsutil.output_lock(tmp_path / "m.pt"):
                pass
    with fsutil.output_lock(tmp_path / "m.pt"):
        pass
    assert list(tmp_path.iterdir()) == []


def test_new_files_are_written_all_or_none(tmp_path, disk_full_at_second_file):
    with pytest.raises(UserError, match="no space left"):
        with fsutil.new_files() as written:
            for name in ("a/b/1.txt", "a/b/2.txt"):
                fsutil.atomic_write(written.add(tmp_path / name), "x")
    assert list(tmp_path.iterdir()) == []  # the first file and the directories made are gone


@pytest.fixture
def cli_handlers():
    from snn_deploy.cli import main as cli_main

    previous = cli_main._install_signal_handlers()
    yield cli_main
    sys_hook = previous.pop("unraisablehook", None)
    if sys_hook is not None:
        import sys

        sys.unraisablehook = sys_hook
    for sig, handler in previous.items():
        signal.signal(sig, handler)
    cli_main._caught.clear()


def test_a_signal_waits_for_the_end_of_a_held_block(cli_handlers):
    """Received by another thread (not masked there), the CLI's handler still runs only after
    the block: native code writing a file is never interrupted."""
    go = threading.Event()
    sender = threading.Thread(target=lambda: (go.wait(), os.kill(os.getpid(), signal.SIGTERM)))
    sender.start()
    finished = []
    with pytest.raises(cli_handlers.Interrupted):
        with fsutil.signals_held():
            go.set()
            sender.join()
            for _ in range(50):  # bytecodes and sleeps: where a handler would run
                time.sleep(0.01)
            finished.append(True)
    assert finished == [True]


def test_an_ignored_signal_stays_ignored(cli_handlers):
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        again = cli_handlers._install_signal_handlers()
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
        assert signal.SIGHUP not in again
    finally:
        signal.signal(signal.SIGHUP, signal.SIG_DFL)


def _signal_inside(monkeypatch, module, name):
    """``module.name`` (mkstemp, mkdtemp) creates its file, then SIGTERM arrives at once."""
    real = getattr(module, name)

    def creating_then_signalled(*a, **k):
        made = real(*a, **k)
        os.kill(os.getpid(), signal.SIGTERM)
        return made

    monkeypatch.setattr(module, name, creating_then_signalled)


def test_a_signal_right_after_the_temp_file_is_made_leaves_nothing(
    cli_handlers, tmp_path, monkeypatch
):
    import tempfile

    _signal_inside(monkeypatch, tempfile, "mkstemp")
    with pytest.raises(cli_handlers.Interrupted):
        fsutil.atomic_write(tmp_path / "a.txt", "x")
    assert list(tmp_path.iterdir()) == []


def test_a_signal_right_after_the_temp_dir_is_made_leaves_nothing(
    cli_handlers, tmp_path, monkeypatch
):
    import tempfile

    _signal_inside(monkeypatch, tempfile, "mkdtemp")
    with pytest.raises(cli_handlers.Interrupted):
        with fsutil.claim_output_dir(tmp_path / "d", "deploy") as claim:
            claim.make_tmp()
    assert list(tmp_path.iterdir()) == []


def test_an_interrupt_wrapped_by_python_is_an_interrupt(monkeypatch, capsys):
    """A signal inside a class body's ``__set_name__`` reaches the CLI as a RuntimeError."""
    from snn_deploy.cli import main as cli_main

    def wrapped(**_k):
        try:
            raise cli_main.Interrupted(signal.SIGTERM)
        except cli_main.Interrupted as exc:
            raise RuntimeError("Error calling __set_name__") from exc

    monkeypatch.setattr(cli_main.cli, "main", wrapped)
    with pytest.raises(SystemExit) as exc:
        cli_main.main(["doctor"])
    assert exc.value.code == 128 + signal.SIGTERM
    assert "interrupted by SIGTERM" in capsys.readouterr().err


def test_an_interrupt_replaced_by_a_native_library_is_an_interrupt(monkeypatch, capsys):
    """A signal caught by the CLI, whose exception a native library replaced by one of its own
    with no link to it (matplotlib's "Invalid affine transformation matrix" when the signal
    arrives inside its conversion): exit 128 + the signal, no internal-error line."""
    from snn_deploy.cli import main as cli_main

    def replaced(**_k):
        failed = False
        try:
            os.kill(os.getpid(), signal.SIGTERM)  # the CLI's handler raises Interrupted here
            time.sleep(5)
        except cli_main.Interrupted:
            failed = True  # as C code clears the error: the new one has no context
        if failed:
            raise ValueError("Invalid affine transformation matrix")

    monkeypatch.setattr(cli_main.cli, "main", replaced)
    kept = {sig: signal.getsignal(sig) for sig in cli_main._SIGNALS}
    try:
        with pytest.raises(SystemExit) as exc:
            cli_main.main(["doctor"])
    finally:  # the CLI leaves the signals ignored once one came (its process is ending)
        for sig, handler in kept.items():
            signal.signal(sig, handler)
        cli_main._caught.clear()
    assert exc.value.code == 128 + signal.SIGTERM
    err = capsys.readouterr().err
    assert "interrupted by SIGTERM" in err and "internal error" not in err
