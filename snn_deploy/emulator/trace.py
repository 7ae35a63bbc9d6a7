"""What an emulator run records: one trace format for every layer's process model."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

RECORDABLE = ("u", "v", "s", "sigma", "act", "residue")  # what Lava can record too


@dataclass
class LayerTrace:
    """Recorded variables of one layer, each (B?, *lava_shape, T) or None if not recorded:
    ``u``, ``v`` int32 of a CUBA layer, ``s`` its int8 spikes (0/1), or the int32 messages of a
    sigma-delta layer, with its ``sigma``, ``act``, ``residue`` (int32; see
    :mod:`snn_deploy.emulator.sigma_delta`)."""

    u: np.ndarray | None = None
    v: np.ndarray | None = None
    s: np.ndarray | None = None
    sigma: np.ndarray | None = None
    act: np.ndarray | None = None
    residue: np.ndarray | None = None


@dataclass
class Trace:
    """What :meth:`Emulator.run` recorded; ``layers[i]`` matches ``netx.hdf5.Network.layers[i]``."""

    num_steps: int
    layers: list[LayerTrace] = field(default_factory=list)
