"""Session set-up for every test.

Tests marked ``lava`` need Lava (the ``lava`` extra, CPython 3.10 only): where it is not installed
they are skipped, with the reason :func:`snn_deploy.lava.env.require_lava` gives. Where it is,
``prepare_lava`` runs before any test: Lava's message infrastructure sets multiprocessing's start
method when first imported, which fails once anything (a tqdm bar's lock, joblib) has fixed it.
"""

from __future__ import annotations

import pytest

from snn_deploy.errors import UserError
from snn_deploy.lava.env import prepare_lava, require_lava

try:
    require_lava("this test")
    LAVA_MISSING = None
except UserError as missing:
    LAVA_MISSING = str(missing)
else:
    prepare_lava()


def pytest_collection_modifyitems(config, items):
    if LAVA_MISSING is None:
        return
    skip = pytest.mark.skip(reason=LAVA_MISSING)
    for item in items:
        if item.get_closest_marker("lava") is not None:
            item.add_marker(skip)


@pytest.fixture
def disk_full_at_second_file(monkeypatch):
    """``os.replace`` (what ``snn_deploy.fsutil`` publishes every file with) fails with ENOSPC at
    its second call: the disk fills up at the second file. Returns the destinations tried."""
    import errno
    import os

    real, calls = os.replace, []

    def replace(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    return calls


@pytest.fixture(scope="session")
def default_deploy(tmp_path_factory):
    """The packaged ``default`` network compiled for loihi2, once for the whole run (tests read
    it; one that damages a deployment works on a copy)."""
    from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint

    out = tmp_path_factory.mktemp("default-deploy") / "dep"
    compile_checkpoint("default", out, CompileOptions(target="loihi2", progress=False))
    return out
