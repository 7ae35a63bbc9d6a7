"""``snn-deploy demo``: simulate, compile, verify, run and tabulate energy on the default."""

from __future__ import annotations

import click

from snn_deploy.cli.options import FRAMES, SEED
from snn_deploy.wording import plural


@click.command(short_help="Simulate, compile, verify, run and price the embedded default.")
@click.option("-o", "--out", "out_dir", default="demo-out", show_default=True,
              type=click.Path(file_okay=False),
              help="Output directory; a previous demo's output there is replaced (built "
              "beside it, swapped in at the end) unless it holds a file the demo did not "
              "write.")  # fmt: skip
@click.option(
    "--frames", default=3, show_default=True, type=FRAMES, help="Simulated frames to run."
)
@click.option("--seed", default=7, show_default=True, type=SEED, help="Simulation seed.")
@click.option("--force", is_flag=True,
              help="Kept for old scripts: a previous demo's OUT is always replaced, any other "
              "non-empty directory never.")  # fmt: skip
def command(out_dir, frames, seed, force) -> None:
    """The main job on the embedded default, with nothing prepared: simulate a few frames,
    compile the default SpikeCloudNet for Loihi 2, verify Lava against the emulator bit for bit,
    stream the frames through the split deployment, and print the energy / latency table.
    Leaves the PNGs (BEV boxes, latency pipeline, energy) in OUT."""
    import time

    # why: imported when the command runs, so that `--help` imports no numpy or torch
    from snn_deploy.app.demo import run_demo

    t0 = time.perf_counter()
    r = run_demo(out_dir, frames=frames, seed=seed, force=force)
    click.echo(r.energy_markdown)
    run = r.run
    if r.verify_skipped:
        verify = f"verify: skipped, {r.verify_skipped}"
    else:
        verify = (
            f"verify: {plural(r.verify_mismatches, 'mismatch', 'mismatches')} "
            "(Lava fixed_pt vs emulator)"
        )
    click.echo(f"{verify}\nrun: {_run_lines(run, r.energy)}")
    click.echo(
        f"pictures: {', '.join(r.pngs)} in {r.out_dir}\n"
        f"stages: "
        + ", ".join(f"{k} {v:.0f} s" for k, v in r.seconds.items())
        + f"; total {time.perf_counter() - t0:.0f} s"
    )


def _run_lines(run: dict, energy: dict) -> str:
    """The run's table with its notes, and the neuromorphic row's modelled update beside it."""
    # why: imported when the command runs, so that `--help` imports no numpy or torch
    from snn_deploy.runtime.run import run_table

    target = energy.get("layers_target")
    row = energy.get("targets", {}).get(target) if target else None
    modelled = None
    if row and row.get("pipeline"):
        p = row["pipeline"]
        busy = [f - s for s, f in zip(p["update_start_ms"], p["update_finish_ms"], strict=True)]
        modelled = (target, sum(busy) / len(busy), len(row["missed_slots"]))
    return run_table(run, modelled)
