"""Where Lava comes from: whether it is installed, and importing it safely.

Lava (lava-nc 0.10, lava-dl 0.6) is an optional extra, ``snn-deploy[lava]``, that installs on
CPython 3.10 only; the rest of the toolkit runs without it. :func:`require_lava` is the one place
that decides whether Lava is available: every command, backend and test that needs Lava asks it.

Lava's message infrastructure calls ``multiprocessing.set_start_method("fork")`` (without
``force``) when it is first imported. That raises "context has already been set" once anything in
the process has fixed the start method: tqdm's first progress bar creates a multiprocessing lock,
scikit-learn's joblib asks for a context. Every code path that runs Lava calls ``prepare_lava()``
first, so the order in which a command draws progress bars and starts Lava does not matter.
"""

from __future__ import annotations

import multiprocessing
import platform
import sys
from importlib import metadata

from snn_deploy.errors import UserError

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
