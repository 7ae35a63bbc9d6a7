"""Where Lava comes from: whether it is installed, and importing it safely.

Lava (lava-nc 0.10, lava-dl 0.6) is an optional extra, ``snn-deploy[lava]``, that installs on
CPython 3.10 only; the rest of the toolkit runs without it. :func:`require_lava` is the one place
that decides whether Lava is available: every command, backend and test that needs Lava asks it.

Lava's message infrastructure calls ``multiprocessing.set_start_method("fork")`` (without
``force``) when it is first imported. That raises "context has already been set" once anything in
the process has fixed the start method: tqdm's first progress bar creates a multiprocessing lock,
scikit-learn's joblib asks for a context. Every code path that runs Lava calls ``prepare_lava()``
first, so the order in which a command draws progress bars and starts Lava does not matter.

Lava's shared-memory manager listens on a Unix socket in multiprocessing's temporary directory,
made under ``TMPDIR``: a long ``TMPDIR`` gives "AF_UNIX path too long" (a socket path has 107
bytes), a full one a socket that cannot be made. :func:`private_socket_dir` gives a Lava run a
short private directory (mode 0700) for those sockets, whatever ``TMPDIR`` is, and removes it.
Lava's shared-memory segments themselves are POSIX ones (``/dev/shm``, by name), released by
``snn_deploy.lava.run.stop_runtime``.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import platform
import shutil
import socket
import sys
import tempfile
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path

from snn_deploy.errors import UserError
from snn_deploy.fsutil import signals_held

_LAVA_MP = "lava.magma.runtime.message_infrastructure.multiprocessing"
LAVA_DISTRIBUTIONS = {"lava-nc": "0.10", "lava-dl": "0.6"}


def require_lava(what: str) -> None:
    """Raise a one-line :class:`UserError` saying that ``what`` needs Lava, where lava-nc or
    lava-dl is not installed (installed distributions are looked up, nothing is imported)."""
    missing = []
    for dist in LAVA_DISTRIBUTIONS:
        try:
            metadata.version(dist)
        except metadata.PackageNotFoundError:
            missing.append(dist)
    if not missing:
        return
    needs = ", ".join(f"{d} {v}" for d, v in LAVA_DISTRIBUTIONS.items())
    here = f"CPython {platform.python_version()}"
    if sys.version_info[:2] == (3, 10):
        how = f"{' and '.join(missing)} not installed in this {here}: install `snn-deploy[lava]`"
    else:
        how = f"Lava runs on CPython 3.10 only (this is {here}): install `snn-deploy[lava]` on 3.10"
    raise UserError(f"{what} needs Lava ({needs}); {how}")


def prepare_lava() -> None:
    """Check that Lava is installed, then leave the start method unset (public API) so that
    Lava's first import can set it."""
    if _LAVA_MP in sys.modules:
        return
    require_lava("Lava's CPU simulation")
    if multiprocessing.get_start_method(allow_none=True) is not None:
        multiprocessing.set_start_method(None, force=True)
    __import__(_LAVA_MP)


#: the longest parent of the socket directory: its name (``snn-lava-`` + 8) and multiprocessing's
#: ``/listener-`` + 8 characters must fit a socket path's 107 bytes with room to spare
_MAX_SOCKET_PARENT = 64
_SOCKET_PARENTS = ("/tmp", "/var/tmp", "/dev/shm")


def _usable(parent: str) -> Path | None:
    """A fresh private directory in ``parent`` in which a Unix socket can be bound, or None."""
    if len(parent) > _MAX_SOCKET_PARENT or not os.path.isdir(parent):
        return None
    try:
        d = Path(tempfile.mkdtemp(prefix="snn-lava-", dir=parent))  # mode 0700
    except OSError:
        return None
    probe = d / "probe"
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
            sock.bind(str(probe))
        probe.unlink()
    except OSError:
        _remove(d)
        return None
    return d


@contextlib.contextmanager
def private_socket_dir() -> Iterator[Path]:
    """multiprocessing's temporary directory (where Lava's manager puts its socket) set, for
    the block, to a short private one: in ``TMPDIR`` where that is short and usable, else in
    the first of /tmp, /var/tmp, /dev/shm that is. Removed afterwards, also on errors and
    signals."""
    parents = [tempfile.gettempdir(), *_SOCKET_PARENTS]
    d = next((d for d in map(_usable, dict.fromkeys(parents)) if d is not None), None)
    if d is None:
        raise UserError(
            "Lava needs a directory for its sockets: none of TMPDIR "
            f"({tempfile.gettempdir()}), {', '.join(_SOCKET_PARENTS)} is short enough, "
            "writable and has space; set TMPDIR to a short writable directory"
        )
    # multiprocessing.util.get_temp_dir() reads this entry first (and makes a pymp- directory
    # under TMPDIR only where it is unset); the forked Lava processes inherit it
    config = multiprocessing.current_process()._config
    had, before = "tempdir" in config, config.get("tempdir")
    config["tempdir"] = str(d)
    try:
        yield d
    finally:
        if had:
            config["tempdir"] = before
        else:
            config.pop("tempdir", None)
        _remove(d)


def _remove(d: str | Path) -> None:
    """Remove a temporary directory whole: a signal during the removal waits for its end (one
    raised inside ``rmtree`` left the directory half removed)."""
    with signals_held():
        shutil.rmtree(d, ignore_errors=True)


@contextlib.contextmanager
def work_dir(prefix: str) -> Iterator[str]:
    """A private temporary directory for the block (mode 0700, in TMPDIR), removed whole
    afterwards, also on errors and signals."""
    d = tempfile.mkdtemp(prefix=prefix)
    try:
        yield d
    finally:
        _remove(d)
