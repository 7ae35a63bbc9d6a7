"""Lava processes that write what they record straight into ``.npy`` files, step by step.

Lava 0.10 reads a Var back (``Var.get()``, also behind ``io.sink.RingBuffer`` and ``Monitor``)
one element per message, which takes minutes for a few hundred thousand neurons. These recorders
instead write every step into a memory-mapped ``.npy`` file the caller created; the caller reads
the file after the run. ``SpikeRecorder`` takes an OutPort's data (spikes) in the spike phase,
``StateRecorder`` reads a Var through a RefPort in the post-management phase, i.e. the state after
the step (what Lava's ``Monitor`` records).

The process models live in this module: Lava's compiler looks for them next to the process.
"""

from __future__ import annotations

import os

import numpy as np
from lava.magma.core.decorator import implements, requires, tag
from lava.magma.core.model.py.model import PyLoihiProcessModel
from lava.magma.core.model.py.ports import PyInPort, PyRefPort
from lava.magma.core.model.py.type import LavaPyType
from lava.magma.core.process.ports.ports import InPort, RefPort
from lava.magma.core.process.process import AbstractProcess
from lava.magma.core.resources import CPU
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol


def create_record_file(path: str, shape: tuple[int, ...], num_steps: int) -> None:
    """An all-zero (num_steps, *shape) int64 ``.npy`` file for a recorder to fill, its blocks
    allocated now: a memory-mapped write into a sparse file on a full disk kills the recorder
    with SIGBUS, and Lava's runtime then waits for it forever. Here the disk is full is an
    ``OSError`` (ENOSPC) in the caller, before Lava starts."""
    out = np.lib.format.open_memmap(path, mode="w+", dtype=np.int64, shape=(num_steps, *shape))
    out.flush()
    del out
    fd = os.open(path, os.O_RDWR)
    try:
        os.posix_fallocate(fd, 0, os.fstat(fd).st_size)
    finally:
        os.close(fd)


def create_progress_file(path: str) -> None:
    """The 8-byte file a recorder writes the last step it recorded into (0: none yet)."""
    with open(path, "wb") as fh:
        fh.write((0).to_bytes(8, "little"))


def read_progress_file(path: str) -> int:
    """The last step written into ``path`` (:func:`create_progress_file`)."""
    with open(path, "rb") as fh:
        return int.from_bytes(fh.read(8), "little")


class SpikeRecorder(AbstractProcess):
    """Records the data arriving at ``a_in`` at every step into ``path`` (see
    :func:`create_record_file`); with ``progress`` (:func:`create_progress_file`) it also writes
    there the step it has just recorded, so the caller can show how far Lava is."""

    def __init__(
        self, *, shape: tuple[int, ...], num_steps: int, path: str, progress: str = ""
    ) -> None:
        super().__init__(shape=shape, num_steps=num_steps, path=str(path), progress=progress)
        self.a_in = InPort(shape=shape)


class StateRecorder(AbstractProcess):
    """Records the Var connected to ``ref`` after every step into ``path``."""

    def __init__(self, *, shape: tuple[int, ...], num_steps: int, path: str) -> None:
        super().__init__(shape=shape, num_steps=num_steps, path=str(path))
        self.ref = RefPort(shape=shape)


class _FileWriter:
    """Opens the record file lazily, inside Lava's process, and fills row ``time_step - 1``."""

    def _write(self, time_step: int, data) -> None:
        num_steps = self.proc_params["num_steps"]
        if not 1 <= time_step <= num_steps:
            return
        if getattr(self, "_out", None) is None:
            self._out = np.load(self.proc_params["path"], mmap_mode="r+")
        self._out[time_step - 1] = np.asarray(data)
        if time_step == num_steps:
            self._out.flush()
        progress = self.proc_params.get("progress")
        if progress:  # after the row: a step counted is a step recorded
            if getattr(self, "_progress_fd", None) is None:
                self._progress_fd = os.open(progress, os.O_WRONLY)
            os.pwrite(self._progress_fd, int(time_step).to_bytes(8, "little"), 0)


@implements(proc=SpikeRecorder, protocol=LoihiProtocol)
@requires(CPU)
@tag("fixed_pt")
class PySpikeRecorderModel(_FileWriter, PyLoihiProcessModel):
    a_in: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.int32)

    def run_spk(self) -> None:
        self._write(self.time_step, self.a_in.recv())


@implements(proc=StateRecorder, protocol=LoihiProtocol)
@requires(CPU)
@tag("fixed_pt")
class PyStateRecorderModel(_FileWriter, PyLoihiProcessModel):
    ref: PyRefPort = LavaPyType(PyRefPort.VEC_DENSE, np.int32)

    def post_guard(self) -> bool:
        return True

    def run_post_mgmt(self) -> None:
        self._write(self.time_step, self.ref.read())
