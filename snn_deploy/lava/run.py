"""Run a netx file on Lava's CPU backend (``Loihi2SimCfg(select_tag="fixed_pt")``) and record it.

This is the reference the emulator is verified against, and the runtime's "lava" backend.
``netx.hdf5.Network`` is built with the caller's keywords; input spikes come from an
``io.source.RingBuffer`` (its column ``(t - 1) % T`` at step ``t``) connected to ``Network.inp``,
or, for an SDNN input layer (Lava's ``Delta``), to its neuron's ``a_in`` as lava-dl's tests feed
it; a CUBA input layer is driven by replacing its neuron's ``bias_mant``. Every layer's output and
the neuron variables asked for that it has (``u``, ``v`` of a LIF; ``sigma``, ``act``,
``residue`` of the sigma-delta processes; after each step) are written to files by the recorders
of :mod:`snn_deploy.lava.recorders.process` (``Var.get()`` would move them one element per
message).

The runtime is always stopped: on success, on any exception and on KeyboardInterrupt (which the
CLI also raises for SIGTERM and SIGHUP), any child process it leaves is ended by pid, and any
shared-memory segment Lava did not free is unlinked.
"""

from __future__ import annotations

import contextlib
import io
import multiprocessing
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from snn_deploy.emulator.trace import RECORDABLE, LayerTrace, Trace
from snn_deploy.errors import UserError
from snn_deploy.lava.env import prepare_lava, private_socket_dir, work_dir


@dataclass
class LavaRun:
    """A recorded Lava run: ``trace.layers[i]`` has the recorded variables (int64; ``s`` int8 for
    a LIF layer, the graded messages of a sigma-delta one int64) as
    (*lava_shape, T) arrays; ``build_seconds`` is network construction + Lava compilation +
    start-up of the processes, ``run_seconds`` the stepping, ``read_seconds`` the read-out."""

    trace: Trace
    build_seconds: float
    run_seconds: float
    read_seconds: float


_IMPORT_NOISE = ("No CUDA runtime is found",)


def _lava_imports():
    """Import what a netx run needs (after :func:`snn_deploy.lava.env.prepare_lava`, which lets
    Lava set its multiprocessing start method whatever ran before)."""
    prepare_lava()
    # netx prints a banner about an optional dataset toolbox while importing, and lava-dl's slayer
    # imports torch.utils.cpp_extension, which prints "No CUDA runtime is found" to stderr where an
    # nvcc is on the PATH but no GPU: both would land in the caller's progress bar
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        from lava.lib.dl import netx
    rest = [ln for ln in err.getvalue().splitlines(True) if not ln.startswith(_IMPORT_NOISE)]
    sys.stderr.write("".join(rest))
    from lava.magma.core.run_conditions import RunSteps
    from lava.magma.core.run_configs import Loihi2SimCfg
    from lava.proc import io as lava_io

    return netx, RunSteps, Loihi2SimCfg, lava_io


def run_netx(
    path: str | Path,
    num_steps: int,
    input_spikes: np.ndarray | None = None,
    input_bias: np.ndarray | None = None,
    input_shape: tuple[int, ...] | None = None,
    reset_interval: int | None = None,
    reset_offset: int = 0,
    input_message_bits: int = 0,
    record=RECORDABLE,
    num_layers: int | None = None,
    on_step: Callable[[int], None] | None = None,
) -> LavaRun:
    """Run ``path`` for ``num_steps`` steps on Lava's fixed-point CPU models.

    ``input_spikes``: Lava input shape + (T,) integers (one frame; Lava has no batch axis), the
    SDNN input layer's shape + (T,) for such a file; ``input_bias``: the input layer's
    ``bias_mant`` in Lava order. Keywords as ``netx.hdf5.Network``. ``record``: any of "u", "v",
    "s", "sigma", "act", "residue" (one recorder process per layer and variable it has).
    ``on_step(steps)``: called from another thread with the steps Lava has run so far (as the
    first spike recorder writes them), while it runs and once at the end.
    """
    unknown = set(record) - set(RECORDABLE)
    if unknown:
        raise UserError(f"record: unknown variables {sorted(unknown)}; use {RECORDABLE}")
    if num_steps < 1:
        raise UserError(f"num_steps must be >= 1, got {num_steps}")
    netx, RunSteps, Loihi2SimCfg, lava_io = _lava_imports()
    t0 = time.perf_counter()
    try:
        net = netx.hdf5.Network(
            net_config=str(path),
            input_shape=input_shape,
            reset_interval=reset_interval,
            reset_offset=reset_offset,
            input_message_bits=input_message_bits,
            num_layers=num_layers,
        )
    except (KeyError, ValueError, RuntimeError, NotImplementedError, OSError) as exc:
        raise UserError(f"{path}: netx cannot build this network: {exc}") from exc
    layers = list(net.layers)
    if input_spikes is not None:
        data = np.asarray(input_spikes)
        # an SDNN input layer's Delta neuron takes the input itself (Network.inp goes nowhere)
        delta_in = hasattr(layers[0], "transform") and not hasattr(layers[0].neuron, "bias_mant")
        port = layers[0].neuron.a_in if delta_in else net.inp
        want = tuple(port.shape)
        if data.shape[:-1] != want:
            raise UserError(f"input spikes of shape {data.shape}, Lava expects {want} + (T,)")
        if data.size and (data.min() < -(2**31) or data.max() >= 2**31):
            raise UserError("input spikes must fit int32, as Lava's ports carry them")
        source = lava_io.source.RingBuffer(data=data.astype(np.int32))
        source.s_out.connect(port)
    if input_bias is not None:
        if not hasattr(layers[0], "transform"):
            raise UserError(f"{path}: input_bias needs a netx input layer")
        layers[0].neuron.bias_mant.init = np.asarray(input_bias).astype(int)

    # why: the recorders' module imports Lava at its top, so it is imported only once Lava runs
    from snn_deploy.lava.recorders.process import (
        SpikeRecorder,
        StateRecorder,
        create_progress_file,
    )

    with work_dir("snn-deploy-lava-") as workdir:
        files: list[dict[str, str]] = []
        progress = ""  # the first spike recorder's step counter, when someone watches
        for i, layer in enumerate(layers):
            names = {}
            for name in record:
                if name != "s" and not _neuron_var(layer.neuron, name):
                    continue
                names[name] = f"{workdir}/layer{i}_{name}.npy"
                if name == "s":
                    shape = tuple(layer.out.shape)
                    _record_file(names[name], shape, num_steps, workdir)
                    counts = on_step is not None and not progress
                    if counts:
                        progress = f"{workdir}/progress"
                        create_progress_file(progress)
                    recorder = SpikeRecorder(shape=shape, num_steps=num_steps, path=names[name],
                                             progress=progress if counts else "")  # fmt: skip
                    layer.out.connect(recorder.a_in)
                else:
                    var = getattr(layer.neuron, name)
                    _record_file(names[name], tuple(var.shape), num_steps, workdir)
                    recorder = StateRecorder(shape=tuple(var.shape), num_steps=num_steps,
                                             path=names[name])  # fmt: skip
                    recorder.ref.connect_var(var)
            files.append((names, _neuron_var(layer.neuron, "u")))

        _start_resource_tracker()
        before = children_now()
        with private_socket_dir():
            try:
                with children_die_with_this_process():  # Lava forks its processes in here
                    net.create_runtime(run_cfg=Loihi2SimCfg(select_tag="fixed_pt"))  # + start
                t2 = time.perf_counter()
                with watch_workers(before, path), report_steps(progress, on_step):
                    net.run(condition=RunSteps(num_steps=num_steps))
                t3 = time.perf_counter()
            finally:
                # also on errors and KeyboardInterrupt: never leave Lava's processes behind
                # (after a Ctrl-C, which Lava's processes get too, do not wait long for their
                # goodbyes)
                stop_runtime(net, before, timeout_s=5.0 if sys.exc_info()[0] else 20.0)
        trace = Trace(num_steps=num_steps)
        for names, binary in files:
            rec = LayerTrace()
            for name, fname in names.items():
                data = np.moveaxis(np.load(fname), 0, -1)  # (T, *shape) -> (*shape, T)
                spikes = name == "s" and binary  # a LIF's 0/1; a sigma-delta's graded messages
                setattr(rec, name, data.astype(np.int8 if spikes else np.int64))
            trace.layers.append(rec)
    t4 = time.perf_counter()
    return LavaRun(trace, build_seconds=t2 - t0, run_seconds=t3 - t2, read_seconds=t4 - t3)


def _start_resource_tracker() -> None:
    """Start multiprocessing's resource tracker (which Lava's shared memory registers with)
    before the children to end are listed: started inside the run, it was one of them, and it
    ignores SIGTERM, so every stop waited for its kill; started here it serves every run of the
    process, and Lava's processes, forked after it, share it."""
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()


_PR_SET_PDEATHSIG = 1  # linux/prctl.h
_dying_with_parent: dict = {}  # while children_die_with_this_process: {"thread", "pid"}


def _die_with_parent() -> None:
    """In a child just forked inside ``children_die_with_this_process``: ask the kernel for
    SIGKILL when the parent ends (a SIGKILLed ``verify`` would otherwise leave Lava's workers
    waiting forever, and the resource tracker with them)."""
    if _dying_with_parent.get("thread") != threading.get_ident():
        return  # not forked by the thread inside the block
    import ctypes
    import signal

    parent = _dying_with_parent["pid"]
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent:  # the parent ended before the request was made
        os._exit(128 + int(signal.SIGKILL))


_at_fork_registered = []


@contextlib.contextmanager
def children_die_with_this_process():
    """Every process forked by this thread inside the block (Lava's runtime service, workers and
    shared-memory manager) is killed by the kernel when this process ends, however it ends
    (SIGKILL included). Linux only (``prctl(PR_SET_PDEATHSIG)``); elsewhere a no-op. The fork
    must come from this thread: the kernel ties the signal to the thread that forked."""
    if not sys.platform.startswith("linux"):
        yield
        return
    if not _at_fork_registered:
        os.register_at_fork(after_in_child=_die_with_parent)
        _at_fork_registered.append(True)
    _dying_with_parent.update(thread=threading.get_ident(), pid=os.getpid())
    try:
        yield
    finally:
        _dying_with_parent.clear()


def _neuron_var(neuron, name: str) -> bool:
    """Whether a Lava neuron process holds a Var ``name`` that its model updates (a ``Delta``
    also declares ``sigma``, which it never changes: not recorded)."""
    from lava.proc.sdn.process import Delta

    if isinstance(neuron, Delta) and name == "sigma":
        return False
    return hasattr(neuron, name) and hasattr(getattr(neuron, name), "shape")


def _record_file(path: str, shape: tuple, num_steps: int, workdir: str) -> None:
    """A recorder's file with its blocks allocated before any Lava process starts (a full
    TMPDIR is then one error line, not a worker killed by SIGBUS mid-run)."""
    # why: the recorders' module imports Lava at its top (see run_netx)
    from snn_deploy.lava.recorders.process import create_record_file

    try:
        create_record_file(path, shape, num_steps)
    except OSError as exc:
        raise UserError(
            f"{workdir}: cannot make Lava's record files there ({exc.strerror or exc}); free "
            "space in TMPDIR or point TMPDIR elsewhere"
        ) from None


@contextlib.contextmanager
def report_steps(progress: str, on_step: Callable[[int], None] | None, period_s: float = 0.25):
    """While the block runs (Lava stepping), call ``on_step`` with the steps the recorder wrote
    into the ``progress`` file each time it grows, from a watcher thread; once more after the
    block. Without a file or a callback, a no-op."""
    if not progress or on_step is None:
        yield
        return
    # why: the recorders' module imports Lava at its top (see run_netx)
    from snn_deploy.lava.recorders.process import read_progress_file

    done = threading.Event()
    shown = [-1]

    def report() -> None:
        steps = read_progress_file(progress)
        if steps != shown[0]:
            shown[0] = steps
            on_step(steps)

    def watch() -> None:
        while not done.wait(period_s):
            with contextlib.suppress(OSError):
                report()

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        yield
    finally:
        done.set()
        watcher.join()
    report()  # only after a run that completed


class _WorkerDied(BaseException):
    """Raised in the main thread by :func:`watch_workers`'s signal (a BaseException: Lava's
    ``except Exception`` must not swallow it)."""


@contextlib.contextmanager
def watch_workers(children_before: set[int], what, period_s: float = 0.25):
    """While the block runs (the main thread waiting for Lava's runtime), watch the Lava
    processes started since ``children_before``: one that ends then (killed by a signal: SIGBUS,
    the out-of-memory killer) never answers, and Lava would wait for it forever. The wait is
    cut by a signal to the main thread, and the death is a ``UserError`` naming the process;
    the caller's ``stop_runtime`` then ends the rest. Outside the main thread, a no-op."""
    import signal

    main = threading.main_thread()
    if threading.current_thread() is not main or not hasattr(signal, "pthread_kill"):
        yield
        return
    workers = [p for p in multiprocessing.active_children() if p.pid not in children_before]
    died: list[str] = []
    done = threading.Event()
    # a Ctrl-C to the process group reaches the workers too: they leave with 128 + the signal
    interrupted = {128 + s for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}

    def raise_died(_signum, _frame):
        if died and not done.is_set():
            raise _WorkerDied(died[0])

    def watch() -> None:
        while not done.wait(period_s):
            for proc in workers:
                code = proc.exitcode  # polls (reaps) without blocking
                if code is None or code in interrupted:
                    continue  # alive, or ended by the signal that is ending this command too
                how = f"exit {code}"
                if code < 0:
                    with contextlib.suppress(ValueError):
                        how = f"killed by {signal.Signals(-code).name}"
                died.append(f"{proc.name} (pid {proc.pid}, {how})")
                with contextlib.suppress(OSError, ValueError):
                    signal.pthread_kill(main.ident, signal.SIGUSR1)
                return

    previous = signal.signal(signal.SIGUSR1, raise_died)
    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        yield
    except _WorkerDied as exc:
        raise UserError(
            f"{what}: a Lava process died while the network ran: {exc}; Lava cannot go on "
            "without it (a full disk or too little memory are the usual causes)"
        ) from None
    finally:
        done.set()
        watcher.join()
        signal.signal(signal.SIGUSR1, previous)


def stop_runtime(net, children_before: set[int], timeout_s: float = 20.0) -> None:
    """Stop ``net``'s Lava runtime and make sure every process it started has ended, also when a
    signal (SIGINT, or the CLI's SIGTERM / SIGHUP) interrupts the stop itself: the clean-up is
    then finished at once, without waiting for Lava's goodbyes, and the interrupt raised after
    it (cut short, it left every Lava process running and their sockets and shared memory to
    fail in their finalizers)."""
    runtime = getattr(net, "runtime", None)
    segments = shared_memory_names(runtime)
    try:
        _stop_runtime(net, children_before, timeout_s, segments)
    except KeyboardInterrupt:
        _stop_runtime(net, children_before, 0.0, segments, ask_lava=False)
        raise


def _stop_runtime(net, children_before: set[int], timeout_s: float, segments: list[str],
                  ask_lava: bool = True) -> None:  # fmt: skip
    """Stop ``net``'s Lava runtime and end every process it started (see ``stop_runtime``).

    A started runtime is stopped first (``net.stop()`` in a daemon thread with a timeout: Lava's
    stop waits for every process to acknowledge, which never comes from one that died, and
    Ctrl-C reaches Lava's children too). Then the children that appeared since
    ``children_before`` and are still alive are terminated by pid (killed if SIGTERM does not
    end them within 5 s). A runtime that was created but never started is stopped only after
    that: its stop joins processes that would otherwise wait for commands forever.
    ``ask_lava=False``: no stop is asked of Lava (one is under way), its processes are ended."""
    runtime = getattr(net, "runtime", None)
    started = bool(runtime is not None and getattr(runtime, "_is_started", False))
    if started and ask_lava:
        _stop_with_timeout(net, timeout_s)
    manager = _shared_memory_manager(runtime)
    keep = set(children_before)
    if manager is not None:  # ended last, by its own shutdown (below)
        with contextlib.suppress(ValueError, AttributeError):
            keep.add(manager._process.pid)
    _end_children(keep)
    if manager is not None:
        # the manager's own shutdown unlinks every segment and tells the resource tracker;
        # terminated instead, it leaves them to the tracker's "leaked shared_memory" warning
        with contextlib.suppress(Exception):
            manager.shutdown()
        _end_children(set(children_before))
    if not started and ask_lava:
        _stop_with_timeout(net, timeout_s)
    _end_untracked_children(children_before)
    release_shared_memory(segments)


def _end_children(keep: set[int]) -> None:
    """Terminate (then kill, 5 s later) every multiprocessing child whose pid is not in
    ``keep``."""
    for child in multiprocessing.active_children():
        with contextlib.suppress(ValueError):  # closed meanwhile by Lava's own join (even .pid)
            if child.pid in keep:
                continue
            child.terminate()
            multiprocessing.Process.join(child, 5)  # Lava's SystemProcess.join has no timeout
            if child.is_alive():
                child.kill()
                multiprocessing.Process.join(child, 5)


def _shared_memory_manager(runtime):
    """The multiprocessing ``SharedMemoryManager`` behind Lava's message infrastructure, while
    it runs (None once Lava shut it down)."""
    infra = getattr(runtime, "_messaging_infrastructure", None)
    smm = getattr(infra, "smm", None) or getattr(infra, "_smm", None)
    return getattr(smm, "_manager", None)


def children_now() -> set[int]:
    """The child processes to leave alone when a runtime is stopped (see ``stop_runtime``)."""
    return {p.pid for p in multiprocessing.active_children()} | _child_pids()


def _child_pids() -> set[int]:
    """This process's children from /proc (multiprocessing lists only those it registered: a
    fork interrupted by a signal before registration is missing there)."""
    me, found = os.getpid(), set()
    with contextlib.suppress(OSError):
        for entry in os.scandir("/proc"):
            if not entry.name.isdigit():
                continue
            try:
                with open(f"/proc/{entry.name}/stat", "rb") as fh:
                    stat = fh.read().rsplit(b")", 1)[1].split()
            except OSError:
                continue
            if int(stat[1]) == me and stat[0] != b"Z":
                found.add(int(entry.name))
    return found


def _end_untracked_children(children_before: set[int], grace_s: float = 3.0) -> None:
    import signal

    pids = _child_pids() - children_before
    for pid in pids:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    while pids and time.monotonic() < deadline:
        for pid in list(pids):
            with contextlib.suppress(ChildProcessError, OSError):
                if os.waitpid(pid, os.WNOHANG)[0] == pid:
                    pids.discard(pid)
        time.sleep(0.05)
    for pid in pids:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)


def shared_memory_names(runtime) -> list[str]:
    """Names of the shared-memory segments Lava's message infrastructure made for ``runtime``
    (its ``SharedMemoryManager`` keeps a handle per channel buffer)."""
    infra = getattr(runtime, "_messaging_infrastructure", None)
    smm = getattr(infra, "smm", None) or getattr(infra, "_smm", None)
    handles = getattr(smm, "_shared_memory_handles", None) or []
    return [h.name for h in handles if getattr(h, "name", None)]


def release_shared_memory(names: list[str]) -> None:
    """Unlink segments that outlived the runtime: Lava frees them only when its stop completes
    (or its shared-memory manager's shutdown, which ``stop_runtime`` asks for), which a manager
    killed outright prevents (they would stay in /dev/shm until reboot)."""
    for name in names:
        with contextlib.suppress(OSError):
            os.unlink(os.path.join("/dev/shm", name.lstrip("/")))


def _stop_with_timeout(net, timeout_s: float) -> None:
    def stop() -> None:
        with contextlib.suppress(Exception):
            net.stop()

    stopper = threading.Thread(target=stop, daemon=True)
    stopper.start()
    stopper.join(timeout_s)
