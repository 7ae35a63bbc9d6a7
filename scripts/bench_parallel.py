"""Frames per hour of ``eval DEPLOY`` on one process and on two local worker processes, in the
same run (so that the machine's load weighs on both), and their ratio.

Each measurement is the wall time of the whole evaluation (``snn_deploy.app.evaluate``): the
workers' start-up (a fresh interpreter, the deployment opened) counts, as a user waits for it.
Both reports are checked to be the same bytes. Default: the packaged ``default`` deployment on
simulated frames (compiled and simulated into a temporary directory first, not timed).

    .venv/bin/python scripts/bench_parallel.py [--frames 12] [--deploy DEPLOY --data DATA]
        [--split all] [--workers 2] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time


def _evaluate(deploy, data, split, frames, workers) -> tuple[float, str]:
    from snn_deploy.app.evaluate import evaluate_deployment
    from snn_deploy.parallel import Workers

    t0 = time.perf_counter()
    evaluation, n = evaluate_deployment(deploy, data, split, frames=frames,
                                        workers=Workers(workers))  # fmt: skip
    seconds = time.perf_counter() - t0
    return seconds, json.dumps(evaluation.as_dict(), sort_keys=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=12, help="frames to evaluate (default 12)")
    ap.add_argument("--deploy", help="a DEPLOY directory (default: `default`, compiled here)")
    ap.add_argument("--data", help="a KITTI tree (default: --frames simulated frames)")
    ap.add_argument("--split", default="all")
    ap.add_argument("--workers", type=int, default=2, help="the parallel run's processes")
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    args = ap.parse_args(argv)
    if args.frames < 1 or args.workers < 2:
        ap.error("--frames must be >= 1 and --workers >= 2")
    with tempfile.TemporaryDirectory(prefix="bench-parallel-") as tmp:
        deploy, data = args.deploy, args.data
        if deploy is None:
            from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint

            deploy = os.path.join(tmp, "dep")
            compile_checkpoint("default", deploy, CompileOptions(target="loihi2", progress=False))
        if data is None:
            from snn_deploy.data.simulator import simulate_dataset

            data = os.path.join(tmp, "sim")
            simulate_dataset(data, args.frames, seed=7)
        one_s, one = _evaluate(deploy, data, args.split, args.frames, 1)
        par_s, par = _evaluate(deploy, data, args.split, args.frames, args.workers)
    if one != par:
        print(f"error: the report of {args.workers} workers differs from one process's")
        return 1
    load = os.getloadavg()[0]
    cores = len(os.sched_getaffinity(0))
    per_hour = {1: 3600 * args.frames / one_s, args.workers: 3600 * args.frames / par_s}
    ratio = per_hour[args.workers] / per_hour[1]
    if args.json:
        print(json.dumps({"frames": args.frames, "seconds": {"1": one_s, str(args.workers): par_s},
                          "frames_per_hour": {str(k): v for k, v in per_hour.items()},
                          "ratio": ratio, "load_1min": load, "cores": cores}))  # fmt: skip
        return 0
    print(f"eval DEPLOY of {args.frames} frames ({deploy}), wall time with start-up; load "
          f"{load:.1f} on {cores} cores; the reports are the same bytes")  # fmt: skip
    print(f"1 process:  {one_s:7.1f} s  {per_hour[1]:9.0f} frames/hour")
    print(f"{args.workers} workers:  {par_s:7.1f} s  {per_hour[args.workers]:9.0f} frames/hour")
    print(f"frames per hour, {args.workers} workers / 1 process {ratio:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
