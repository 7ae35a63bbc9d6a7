"""Frames in parallel: one per-frame function mapped over frames on a backend chosen by name.

Backends (:data:`BACKENDS`):

- ``serial``: this process, frame after frame (``--workers 1``, the default);
- ``processes``: ``--workers N`` local processes (``spawn``: a fresh interpreter each, so no
  thread or lock of this process is copied into a worker);
- ``ray``: the actors of an existing Ray cluster (``--cluster ADDRESS``: ``ray://host:port``
  through Ray Client, ``host:port`` of a cluster this machine belongs to, or ``auto`` for Ray's
  own discovery: ``RAY_ADDRESS``, else the cluster ``ray start`` began here). Ray is the
  optional ``cluster`` extra.

The per-frame function is a picklable callable object (``work(item) -> result``). Each worker
receives it once and keeps it for all its frames, so it can build its heavy state (a deployment,
an emulator) at its first frame. Results come back in the order of ``items`` whatever the
backend; ``on_result(index, result)`` sees each as soon as it is done (a caller saves it there,
for a resume), in the order the frames finish. One tqdm progress bar counts every worker's
frames. A frame whose function raises fails the map with a :class:`FrameFailed` naming it; the
other workers are ended (on Ctrl-C too), and nothing is returned.

Same bytes whatever the backend: the function is the same object everywhere and the caller
merges in frame order. A worker runs torch on one thread (N workers share the cores), which
changes no result of the deployed model: the emulator is integer, ``host.onnx`` runs on one
onnxruntime thread everywhere (``runtime.stream.HostNetwork``), and no frame draws a random
number.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from snn_deploy.errors import UserError, resource_message

BACKENDS = ("serial", "processes", "ray")
CLUSTER_EXTRA = "snn-deploy[cluster]"
WORKER_TORCH_THREADS = 1
"""torch threads in a worker process or actor: the workers, not torch, share out the cores."""


class FrameFailed(UserError):
    """A frame's function raised in a worker: the frame and the worker's error, in one line."""


class FrameBug(RuntimeError):
    """A frame's function failed with what is no user's error (a bug in snn-deploy): the CLI
    reports it as an internal error, with the frame and the worker's exception."""


@dataclass(frozen=True)
class Workers:
    """Where the frames run: ``count`` local processes, or a Ray cluster at ``cluster``
    (``count`` actors there, None: one per CPU of the cluster)."""

    count: int | None = None
    cluster: str | None = None

    @property
    def backend(self) -> str:
        if self.cluster:
            return "ray"
        return "processes" if (self.count or 1) > 1 else "serial"


def check_workers(workers: int | None, cluster: str | None) -> Workers:
    """The CLI's ``--workers`` / ``--cluster``, checked: a cluster address is refused at once
    where Ray (the ``cluster`` extra) is not installed."""
    if workers is not None and workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    if cluster is not None:
        cluster = cluster.strip()
        if not cluster:
            raise UserError("--cluster: give an address (ray://HOST:PORT, HOST:PORT or auto)")
        require_ray()
        _probe(cluster)
    return Workers(workers, cluster)


def require_ray() -> None:
    """Ray is importable, else one UserError naming the extra."""
    try:
        import ray  # noqa: F401
    except ImportError:
        raise UserError(
            f"--cluster needs Ray, the optional `cluster` extra: pip install '{CLUSTER_EXTRA}'"
        ) from None


def map_frames(
    work: Callable[[Any], Any],
    items: Sequence,
    workers: Workers | None = None,
    desc: str = "frames",
    progress: bool = False,
    on_result: Callable[[int, Any], None] | None = None,
    done: int = 0,
) -> list:
    """``[work(item) for item in items]`` on the backend of ``workers`` (see the module doc);
    ``done``: frames finished before (a resume), counted in the progress bar."""
    from tqdm import tqdm

    workers = workers or Workers()
    items = list(items)
    if not items:  # a resume with every frame done: no worker to start
        return []
    results: list = [None] * len(items)
    bar = tqdm(total=len(items) + done, initial=done, desc=desc, unit="frame", file=sys.stderr,
               disable=not progress)  # fmt: skip
    run = {"serial": _serial, "processes": _processes, "ray": _ray}[workers.backend]
    # closing: a failed frame or a failing on_result ends the workers now, not at the next GC
    with contextlib.closing(run(work, items, workers)) as outcomes:
        try:
            for index, outcome in outcomes:
                results[index] = _result(items[index], outcome)
                if on_result is not None:
                    on_result(index, results[index])
                bar.update(1)
        finally:
            bar.close()
    return results


# --- one frame, wherever it runs -------------------------------------------------------------


@dataclass(frozen=True)
class _Failure:
    """What a worker sends back instead of a result: the error, as one line, and whether it is
    the user's (a ``UserError``, or the machine out of memory or disk) or a bug."""

    error: str
    user: bool


def _call(work, item):
    """``work(item)``, or a :class:`_Failure` describing its exception (it travels back from
    any worker, whatever the exception's class)."""
    try:
        return work(item)
    except UserError as exc:
        return _Failure(str(exc), True)
    except Exception as exc:  # noqa: BLE001 - every failure is named with its frame
        resource = resource_message(exc)
        if resource is not None:
            return _Failure(resource, True)
        return _Failure(f"{type(exc).__name__}: {exc}", False)


def _result(item, outcome):
    if isinstance(outcome, _Failure):
        if outcome.user:
            raise FrameFailed(f"frame {item}: {outcome.error}")
        raise FrameBug(f"frame {item}: {outcome.error}")
    return outcome


def _serial(work, items, workers):
    for index, item in enumerate(items):
        try:
            outcome = work(item)
        except UserError as exc:
            outcome = _Failure(str(exc), True)
        # anything else propagates as it is, with its traceback: in one process the CLI tells a
        # bug from a full disk or memory itself (a worker's exception comes back by _call)
        yield index, outcome


# --- local processes --------------------------------------------------------------------------

_WORK = None  # the function of this worker process, received once (_start_worker)


def _start_worker(work) -> None:
    global _WORK
    # Ctrl-C reaches the whole process group: the parent ends the workers, which must not die
    # half-way through a frame on their own first
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _limit_torch_threads()
    _WORK = work


def _limit_torch_threads() -> None:
    import torch  # every per-frame function of the project runs torch

    torch.set_num_threads(WORKER_TORCH_THREADS)


def _run_in_worker(index: int, item):
    return index, _call(_WORK, item)


def _processes(work, items, workers):
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    count = min(workers.count or 1, len(items)) or 1
    pool = ProcessPoolExecutor(count, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_start_worker, initargs=(work,))  # fmt: skip
    pending = {pool.submit(_run_in_worker, i, item): i for i, item in enumerate(items)}
    finished = False
    try:
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in sorted(done, key=pending.get):
                index = pending.pop(future)
                try:
                    yield future.result()
                except BrokenProcessPool:
                    raise FrameFailed(
                        f"frame {items[index]}: a worker process died (killed, or out of "
                        "memory) while this frame or one beside it ran"
                    ) from None
        finished = True
    finally:
        if not finished:
            _end_processes(pool)
        pool.shutdown(wait=finished, cancel_futures=True)


def _end_processes(pool) -> None:
    """End a pool's workers now (Ctrl-C, a failed frame): a running frame is not waited for.
    Python 3.14 has ``terminate_workers()``; before it, the pool's own table of processes."""
    processes = list(getattr(pool, "_processes", {}).values())
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(5)
        if process.is_alive():  # SIGTERM not acted on in 5 s (a loaded machine): SIGKILL
            process.kill()
            process.join(5)


# --- a Ray cluster ----------------------------------------------------------------------------


class _Actor:
    """A Ray actor holding the per-frame function for all its frames."""

    def __init__(self, work) -> None:
        _limit_torch_threads()
        self.work = work

    def run(self, index: int, item):
        return index, _call(self.work, item)


def _probe(address: str, timeout_s: float = 10.0) -> None:
    """A ``[ray://]HOST:PORT`` that nothing answers is refused at once: Ray itself would wait
    for the cluster's control store for minutes. ``auto`` is Ray's to resolve."""
    import socket

    host_port = address.removeprefix("ray://")
    host, sep, port = host_port.rpartition(":")
    if address == "auto" or not sep or not port.isdigit():
        return
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise UserError(
            f"--cluster {address}: nothing answers at {host_port} ({exc.strerror or exc}); "
            "start the cluster (`ray start --head`) or give its address"
        ) from None


def _ray(work, items, workers):
    import ray

    address = workers.cluster
    _probe(address)
    try:
        ray.init(address=address, log_to_driver=False, logging_level="ERROR",
                 configure_logging=False)  # fmt: skip
    except Exception as exc:  # noqa: BLE001 - Ray's connection errors are of many kinds
        raise UserError(f"--cluster {address}: cannot connect to a Ray cluster ({exc})") from None
    try:
        yield from _ray_map(ray, work, items, workers)
    finally:
        ray.shutdown()


def _ray_map(ray, work, items, workers):
    from ray.exceptions import RayActorError, RayTaskError

    cpus = int(ray.cluster_resources().get("CPU", 1))
    count = max(1, min(workers.count or cpus, len(items)))
    actor_class = ray.remote(num_cpus=1)(_Actor)
    shared = ray.put(work)
    actors = [actor_class.remote(shared) for _ in range(count)]
    queue = list(enumerate(items))
    running = {}  # object ref -> (actor, index)

    def submit(actor) -> None:
        if queue:
            index, item = queue.pop(0)
            running[actor.run.remote(index, item)] = (actor, index)

    try:
        for actor in actors:
            submit(actor)
        while running:
            done, _ = ray.wait(list(running), num_returns=1)
            actor, index = running.pop(done[0])
            try:
                yield ray.get(done[0])
            except (RayActorError, RayTaskError) as exc:
                first = str(exc).strip().splitlines()[-1] if str(exc).strip() else ""
                raise FrameFailed(
                    f"frame {items[index]}: the Ray worker failed ({type(exc).__name__}"
                    f"{': ' + first[:200] if first else ''}); every node of the cluster needs "
                    "this snn-deploy installed and the DEPLOY and DATA paths"
                ) from None
            submit(actor)
    finally:
        for actor in actors:
            ray.kill(actor)


def absolute(path: str | os.PathLike | None) -> str | None:
    """A path as a worker elsewhere sees it (another working directory): absolute."""
    return None if path is None else os.path.abspath(os.fspath(path))
