"""Tests marked ``lava`` need Lava (the ``lava`` extra, CPython 3.10 only): where it is not
installed they are skipped, with the reason :func:`snn_deploy.lava_env.require_lava` gives."""

from __future__ import annotations

import pytest

from snn_deploy.errors import UserError
from snn_deploy.lava_env import require_lava


def pytest_collection_modifyitems(config, items):
    try:
        require_lava("this test")
    except UserError as missing:
        skip = pytest.mark.skip(reason=str(missing))
        for item in items:
            if item.get_closest_marker("lava") is not None:
                item.add_marker(skip)
