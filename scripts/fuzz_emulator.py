"""Differential fuzzing of the emulator's evaluations against each other, beyond the test suite's
bounded examples: random netx networks (conv, dense, bias-driven input layers; binary or graded
input; with and without LIFReset; saturating parameters), every mode x native x schedule x chunk
length against the step schedule's torch reference, by equality of every layer's u, v, s.

    .venv/bin/python scripts/fuzz_emulator.py [--seeds 0:200] [--steps 11]

Prints each mismatch (seed, network kind, evaluation, layer, variable) and exits 1 if any.
"""

from __future__ import annotations

import argparse
import faulthandler
import sys
import tempfile
from pathlib import Path

import numpy as np

from snn_deploy.emulator import Emulator, native
from snn_deploy.netx.testing import random_case  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", default="0:200", help="range start:stop")
    ap.add_argument("--steps", type=int, default=11)
    args = ap.parse_args()
    faulthandler.enable()  # a crash in a kernel names its Python frame
    start, stop = (int(x) for x in args.seeds.split(":"))
    natives = (False, True) if native.available() else (False,)
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(start, stop):
            first = ("conv", "dense", "input")[seed % 3]
            bits = 0 if first == "input" else (0, 8, 24)[(seed // 3) % 3]
            path = Path(tmp) / f"n{seed}.net"
            kw, inputs = random_case(path, seed, first, bits, depth=None)
            ref = Emulator.from_netx(path, mode="dense", native=False, schedule="step", **kw)
            base = ref.run(args.steps, **inputs)
            for mode in ("dense", "sparse"):
                for use_native in natives:
                    for schedule, chunk in (("step", None), ("layer", None), ("layer", 1),
                                            ("layer", 3)):  # fmt: skip
                        emu = Emulator.from_netx(
                            path, mode=mode, native=use_native, schedule=schedule, **kw
                        )
                        emu.chunk_steps = chunk
                        trace = emu.run(args.steps, **inputs)
                        for i, (a, b) in enumerate(zip(base.layers, trace.layers, strict=True)):
                            for name in ("u", "v", "s"):
                                if not np.array_equal(getattr(a, name), getattr(b, name)):
                                    bad += 1
                                    print(f"mismatch: seed {seed} {first} bits {bits} {mode} "
                                          f"native={use_native} {schedule} chunk={chunk} "
                                          f"layer {i} {name}", flush=True)  # fmt: skip
            if (seed - start + 1) % 20 == 0:
                print(f"{seed - start + 1} networks, {bad} mismatches", file=sys.stderr, flush=True)
    print(f"{stop - start} networks: {bad} mismatches")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
