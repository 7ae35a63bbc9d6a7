"""``snn_deploy.fsutil``: modes, claims, locks and atomic replacement."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest

from snn_deploy import fsutil
from snn_deploy.errors import UserError


@pytest.fixture
def umask022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def _deploy_like(path: Path, tag: str) -> Path:
    path.mkdir()
    (path / "manifest.json").write_text(json.dumps({"format": "snn-deploy.deployment"}))
    (path / "tag").write_text(tag)
    fsutil.write_record(path, "deploy", "a deployment (snn-deploy compile)")
    return path


def test_atomic_write_gets_the_umask_mode_and_leaves_no_temp(tmp_path, umask022):
    out = fsutil.atomic_write(tmp_path / "a.txt", "x")
    assert stat.S_IMODE(out.stat().st_mode) == 0o644
    os.umask(0o077)
    out = fsutil.atomic_write(tmp_path / "b.txt", b"y")
    assert stat.S_IMODE(out.stat().st_mode) == 0o600
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]


def test_a_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with fsutil.atomic_path(tmp_path / "a.png") as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("disk went away")
    assert list(tmp_path.iterdir()) == []


def test_writes_never_follow_a_symlink(tmp_path):
    (tmp_path / "target").write_text("keep")
    (tmp_path / "link").symlink_to(tmp_path / "target")
    with pytest.raises(UserError, match="symbolic link"):
        fsutil.atomic_write(tmp_path / "link", "new")
    assert (tmp_path / "target").read_text() == "keep"


def test_disk_full_is_a_user_error_naming_the_path(tmp_path, monkeypatch):
    import errno

    def full(*_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(fsutil.os, "replace", full)
    with pytest.raises(UserError, match=r"a\.txt: no space left"):
        fsutil.atomic_write(tmp_path / "a.txt", "x")
    assert list(tmp_path.iterdir()) == []


def test_claimed_directory_gets_the_umask_mode(tmp_path, umask022):
    with fsutil.claim_output_dir(tmp_path / "d", "deploy") as claim:
        claim.make_tmp()
        claim.install()
    assert stat.S_IMODE((tmp_path / "d").stat().st_mode) == 0o755
    assert [p.name for p in tmp_path.iterdir()] == ["d"]  # lock file removed


@pytest.mark.parametrize("rel", ["in", "in/sub/out", "."])
def test_an_output_that_is_inside_or_contains_an_input_is_refused_even_with_force(tmp_path, rel):
    inp = _deploy_like(tmp_path / "in", "old")
    with pytest.raises(UserError, match="input"):
        fsutil.claim_output_dir(tmp_path / rel, "deploy", force=True, inputs=[inp])
    assert (inp / "tag").read_text() == "old"


def test_force_replaces_only_the_same_kind_of_output(tmp_path):
    foreign = tmp_path / "f"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("keep")
    with pytest.raises(UserError, match="left alone even with --force"):
        fsutil.claim_output_dir(foreign, "deploy", force=True)
    dep = _deploy_like(tmp_path / "d", "old")
    with pytest.raises(UserError, match="holds a deployment .*, not a run's output"):
        fsutil.claim_output_dir(dep, "run", force=True, what="a run's output (snn-deploy run)")
    with pytest.raises(UserError, match="use --force"):
        fsutil.claim_output_dir(dep, "deploy")
    fsutil.claim_output_dir(dep, "deploy", force=True).close()


def test_a_link_the_user_put_in_an_output_is_theirs_and_the_refusal_says_what_to_do(tmp_path):
    """A symbolic link inside an earlier output (to the data, say) is the user's entry: --force
    does not drop it; the refusal names it as a link, where it points, and how to go on."""
    data = tmp_path / "data"
    data.mkdir()
    (data / "scan.bin").write_text("keep")
    run = _deploy_like(tmp_path / "run", "old")
    (run / "data").symlink_to(data)
    with pytest.raises(UserError) as exc:
        fsutil.claim_output_dir(run, "deploy", force=True)
    message = str(exc.value)
    assert f"the symbolic link {run / 'data'} (to {data})" in message
    assert "remove the link (what it points to is not touched)" in message
    assert (run / "data").is_symlink() and (data / "scan.bin").read_text() == "keep"
    (run / "data").unlink()  # what the message says to do
    fsutil.claim_output_dir(run, "deploy", force=True).close()


@pytest.mark.parametrize("where", ["/", "home", "cwd", "parent of cwd"])
def test_protected_directories_are_refused(tmp_path, monkeypatch, where):
    sub = tmp_path / "a" / "b"
    sub.mkdir(parents=True)
    monkeypatch.chdir(sub)
    target = {"/": Path("/"), "home": Path.home(), "cwd": Path("."), "parent of cwd": Path("..")}
    with pytest.raises(UserError, match="refusing"):
        fsutil.claim_output_dir(target[where], "deploy", force=True)


def test_a_second_writer_of_the_same_output_fails_at_once(tmp_path):
    first = fsutil.claim_output_dir(tmp_path / "d", "deploy")
    with pytest.raises(UserError, match="another snn-deploy command is writing it"):
        fsutil.claim_output_dir(tmp_path / "d", "deploy")
    first.close()
    fsutil.claim_output_dir(tmp_path / "d", "deploy").close()


@pytest.mark.parametrize("swap", ["exchange", "fallback"])
def test_replace_dir_swaps_in_the_new_directory(tmp_path, swap):
    old = _deploy_like(tmp_path / "d", "old")
    new = _deploy_like(tmp_path / ".d.tmp", "new")
    kwargs = {} if swap == "exchange" else {"_swap": lambda a, b: False}
    fsutil.replace_dir(new, old, **kwargs)
    assert (tmp_path / "d" / "tag").read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["d"]


def test_renameat2_exchange_is_used_here(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_text("A")
    b.write_text("B")
    if not fsutil.exchange(a, b):
        pytest.skip("no renameat2(RENAME_EXCHANGE) on this system or file system")
    assert a.read_text() == "B" and b.read_text() == "A"


def test_a_failed_fallback_replacement_puts_the_old_directory_back(tmp_path, monkeypatch):
    old = _deploy_like(tmp_path / "d", "old")
    new = _deploy_like(tmp_path / ".d.tmp", "new")
    real_rename, calls = os.rename, []

    def rename(src, dst):
        calls.append((src, dst))
        if len(calls) == 2:  # the new directory's move into place
            raise KeyboardInterrupt
        return real_rename(src, dst)

    monkeypatch.setattr(fsutil.os, "rename", rename)
    with pytest.raises(KeyboardInterrupt):
        fsutil.replace_dir(new, old, _swap=lambda a, b: False)
    assert (tmp_path / "d" / "tag").read_text() == "old"


def test_binary_text_files_are_user_errors(tmp_path):
    (tmp_path / "c.txt").write_bytes(b"P2: 1 2\xff\xfe 3\n")
    with pytest.raises(UserError, match=r"c\.txt: not a text calib file"):
        fsutil.read_text(tmp_path / "c.txt", "calib file")
    (tmp_path / "n.txt").write_bytes(b"abc\x00")
    with pytest.raises(UserError, match="NUL"):
        fsutil.read_text(tmp_path / "n.txt")


def test_sha256_file(tmp_path):
    import hashlib

    (tmp_path / "f").write_bytes(b"abc" * 1000)
    assert fsutil.sha256_file(tmp_path / "f") == hashlib.sha256(b"abc" * 1000).hexdigest()
