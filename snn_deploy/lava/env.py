"""Importing Lava safely from a process that has already done other work.

Lava's message infrastructure calls ``multiprocessing.set_start_method("fork")`` (without
``force``) when it is first imported. That raises "context has already been set" once anything in
the process has fixed the start method: tqdm's first progress bar creates a multiprocessing lock,
scikit-learn's joblib asks for a context. Every code path that runs Lava calls ``prepare_lava()``
first, so the order in which a command draws progress bars and starts Lava does not matter.
"""

from __future__ import annotations

import multiprocessing
import sys

_LAVA_MP = "lava.magma.runtime.message_infrastructure.multiprocessing"


def prepare_lava() -> None:
    """Leave the start method unset (public API) so that Lava's first import can set it."""
    if _LAVA_MP in sys.modules:
        return
    if multiprocessing.get_start_method(allow_none=True) is not None:
        multiprocessing.set_start_method(None, force=True)
    __import__(_LAVA_MP)
