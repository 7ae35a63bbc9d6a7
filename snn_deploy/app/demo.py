"""``demo``: the main job end to end on the embedded default, with nothing prepared.

    1. simulate a few frames of the MEMS LiDAR (KITTI layout)        -> OUT/data/
    2. compile the default checkpoint for Loihi 2                     -> OUT/deploy/
    3. verify: Lava's fixed-point simulation == the emulator, bit for bit (one frame: spikes of
       every layer and step, spike sums, boxes); skipped, saying why, where Lava is not installed
    4. run the split deployment (emulator backbone, host.onnx)        -> OUT/run/ (PNGs, results)
    5. the energy / latency table (Table VII style)                   -> OUT/energy.{md,json,png}

Each stage calls the library function behind its command. The whole output is built in a hidden
sibling of ``OUT`` (default ``demo-out``) and swapped into place at the end, so an interruption,
a full disk or a signal leaves the previous output whole and nothing hidden beside it. ``OUT`` is
replaced when it holds a previous demo's output (its ``snn_deploy.fsutil`` record says so and it
holds nothing else); any other non-empty directory is refused, with ``force`` too: a demo never
deletes what it did not write.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from snn_deploy.app.energy import deployment_report
from snn_deploy.compiler import pipeline  # by module: the tests replace compile_checkpoint there
from snn_deploy.compiler.pipeline import CompileOptions
from snn_deploy.cost.tables import plot_report, render_markdown
from snn_deploy.data.simulator import simulate_dataset
from snn_deploy.errors import UserError
from snn_deploy.fsutil import atomic_write, claim_output_dir
from snn_deploy.lava.env import require_lava
from snn_deploy.runtime.run import run_deployment
from snn_deploy.verify.deployment import describe_failure, verify_deployment
from snn_deploy.wording import plural

STAGES = ("simulate", "compile", "verify", "run", "energy")


@dataclass
class DemoResult:
    out_dir: Path
    seconds: dict[str, float] = field(default_factory=dict)
    verify_mismatches: int = 0
    verify_skipped: str | None = None  # why the Lava comparison did not run (Lava not installed)
    run: dict = field(default_factory=dict)
    energy: dict = field(default_factory=dict)
    energy_markdown: str = ""
    pngs: list[str] = field(default_factory=list)


#: what a demo's output directory is called in messages (``fsutil.claim_output_dir``)
DEMO_WHAT = "a demo's output (snn-deploy demo)"


def _claim_out_dir(out_dir: Path, force: bool):
    """Claim OUT (``snn_deploy.fsutil``: a previous demo's output is replaced, anything else is
    left alone); returns the held claim, whose hidden temporary directory the demo fills."""
    return claim_output_dir(
        out_dir, "demo", force, option="--out", replace_own=True, what=DEMO_WHAT
    )


def _relocated(obj, tmp: Path, out: Path):
    """``obj`` with the temporary directory's path in its strings replaced by the final one."""
    if isinstance(obj, str):
        return obj.replace(str(tmp), str(out))
    if isinstance(obj, dict):
        return {k: _relocated(v, tmp, out) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_relocated(v, tmp, out) for v in obj]
    return obj


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_demo(
    out_dir: str | os.PathLike = "demo-out",
    frames: int = 3,
    seed: int = 7,
    force: bool = False,
    verify_frames: int = 1,
) -> DemoResult:
    """Run the five stages (see the module docstring); progress goes to stderr."""
    if frames < 1:
        raise UserError(f"--frames must be >= 1, got {frames}")
    out = Path(out_dir)
    with _claim_out_dir(out, force) as claim:
        result = _run_demo(claim.make_tmp(), out, frames, seed, verify_frames)
        claim.install()
    return result


def _run_demo(tmp: Path, out: Path, frames: int, seed: int, verify_frames: int) -> DemoResult:
    """The stages, written into ``tmp`` (which becomes ``out``); messages name ``out``."""
    result = DemoResult(out)
    data, deploy, run_dir = tmp / "data", tmp / "deploy", tmp / "run"

    def stage(i: int, name: str, what: str):
        _say(f"[{i}/{len(STAGES)}] {name}: {_relocated(what, tmp, out)}")
        return time.perf_counter()

    t = stage(
        1, "simulate", f"{plural(frames, 'frame')} of a MEMS scanline LiDAR (seed {seed}) -> {data}"
    )
    simulate_dataset(data, frames, seed=seed, scene="urban")
    result.seconds["simulate"] = time.perf_counter() - t

    t = stage(2, "compile", f"the embedded default checkpoint for Loihi 2 -> {deploy}")
    pipeline.compile_checkpoint("default", deploy, CompileOptions(target="loihi2", progress=True))
    result.seconds["compile"] = time.perf_counter() - t

    t = stage(
        3, "verify", f"Lava fixed_pt simulation vs the emulator, {plural(verify_frames, 'frame')}"
    )
    try:
        require_lava("the demo's Lava comparison")
    except UserError as missing:
        result.verify_skipped = str(missing)
        _say(f"      skipped: {missing}")
    else:
        # Spikes of every layer at every step, the tap spike sums and the boxes; u and v are left
        # to `snn-deploy verify` (their Lava monitors cost one process per layer and variable).
        report = verify_deployment(deploy, data, frames=verify_frames, variables=("s",))
        result.verify_mismatches = report.total
        verified = _relocated(report.as_dict(), tmp, out)
        atomic_write(tmp / "verify.json", json.dumps(verified, indent=2) + "\n")
        if report.total:
            raise UserError(f"demo: verification failed: {describe_failure(report)}")
        _say(f"      0 mismatches: every layer's spikes at all {report.frames[0].num_steps} "
             "steps, the tap spike sums and the decoded boxes")  # fmt: skip
        result.seconds["verify"] = time.perf_counter() - t

    t = stage(
        4, "run", f"stream {plural(frames, 'frame')} through the split deployment -> {run_dir}"
    )
    summary = run_deployment(deploy, data, run_dir, frames=frames, backend="emulator")
    result.run = summary.as_dict()
    result.seconds["run"] = time.perf_counter() - t

    t = stage(5, "energy", "SynOps / latency / energy per target from the run's activity")
    energy = _relocated(deployment_report(deploy, data, frames=min(frames, 2)), tmp, out)
    result.energy = energy
    result.energy_markdown = render_markdown(energy)
    atomic_write(tmp / "energy.md", result.energy_markdown)
    atomic_write(tmp / "energy.json", json.dumps(energy, indent=2) + "\n")
    plot_report(energy, tmp / "energy.png")
    result.seconds["energy"] = time.perf_counter() - t
    result.pngs = sorted(str(p.relative_to(tmp)) for p in tmp.rglob("*.png"))
    return result
