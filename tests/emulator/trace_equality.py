"""The emulator tests' one equality of two traces."""

from __future__ import annotations

import numpy as np

from snn_deploy.emulator.trace import RECORDABLE


def traces_equal(a, b, variables=RECORDABLE) -> bool:
    """Whether every layer records the same ``variables`` in both traces, with equal integers."""
    return all(
        (x is None) == (y is None) and (x is None or np.array_equal(x, y))
        for la, lb in zip(a.layers, b.layers, strict=True)
        for x, y in ((getattr(la, v), getattr(lb, v)) for v in variables)
    )
