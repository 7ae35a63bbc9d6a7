"""The Loihi 2 model against Intel's measurements on the chip and the paper's Table VII.

``python scripts/validate_loihi2.py [--calibrate] [--frames N]``

1. Partitions lava-dl's PilotNet-LIF file on ``loihi2`` and prints, per layer, our per-core
   registers and cores against Intel's compiler log; PilotNet-SDNN's total against 61 cores
   (``--sdnn FILE``: the tutorial's 200x66 file, skipped when absent).
2. Runs PilotNet-LIF in the bit-exact emulator (``image.npy`` as the input layer's bias,
   ``reset_interval`` = 16 steps), prices the counts and prints the step time and the dynamic
   energy per frame against the measured 152.9 us and 1.094 mJ.
3. Prices the paper's edge SpikeCloudNet (``recipes/edge.yaml``) at the paper's sparsity
   (Table VI, lambda_reg of the recipe) and prints T_Bb and E_dyn against Table VII.

Every comparison is printed as a ratio ours / measured. ``--calibrate`` prints the two figures
of the chip file fitted on PilotNet-LIF (``cost.time_synmem_word_ns``, the read time per
synaptic-memory word that makes the modelled step 152.9 us, and ``cost.energy_calibration``,
1.094 mJ over the per-op sum) from the other figures, instead of checking them.
"""

from __future__ import annotations

import argparse
import os
import site
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# Intel's compiler log for PilotNet-LIF (lava-dl benchmark notebook, commit b9e3691): per layer
# (Lava order) tile, AxonIn, NeuronGr, Neurons, Synapses, AxonMap, AxonMem, cores.
INTEL_LIF = [
    ("input 200x66x3", (16, 66, 3), 1, 1, 3168, 0, 1015, 731, 13),
    ("conv 99x32x24", (4, 32, 24), 2, 1, 3072, 81, 253, 93, 25),
    ("conv 49x15x36", (4, 15, 36), 2, 1, 2160, 864, 113, 32, 13),
    ("conv 24x7x48", (8, 7, 48), 2, 1, 2688, 1620, 112, 46, 3),
    ("conv 22x4x64", (8, 4, 64), 1, 1, 2048, 2160, 29, 9, 3),
    ("conv 20x2x64", (16, 2, 64), 1, 1, 2048, 2880, 1280, 0, 2),
    ("dense 100", None, 2560, 1, 8, 7253, 8, 0, 12),
    ("dense 50", None, 100, 1, 50, 1300, 50, 0, 1),
    ("dense 10", None, 50, 1, 10, 150, 10, 0, 1),
    ("dense 1", None, 10, 1, 1, 10, 1, 0, 1),
]
INTEL_LIF_CORES, INTEL_SDNN_CORES = 74, 61
MEASURED_STEP_US, MEASURED_E_DYN_MJ, STEPS = 152.9, 1.094, 16
# The tutorial's 200x66 PilotNet-SDNN netx file (not shipped with lava-dl's package); --sdnn.
SDNN = Path(__file__).resolve().parents[1] / "tests" / "data" / "pilotnet_sdnn_200x66.net"


def lava_dl_gts(name: str) -> Path:
    for sp in [*site.getsitepackages(), *sys.path]:
        p = Path(sp) / "tests/lava/lib/dl/netx/gts" / name
        if p.is_dir():
            return p
    raise SystemExit(f"lava-dl's test vectors ({name}) not found in this environment")


def partition_file(net: Path, target):
    from snn_deploy.compiler.netx_layers import read_netx_layers
    from snn_deploy.compiler.partition import partition

    layers, _ = read_netx_layers(net, None, target.bits.weight)
    return partition(layers, target)


def pilotnet_counts(target):
    """PilotNet-LIF's operation counts over one frame of 16 steps (the emulator's spikes)."""
    from snn_deploy.app.energy import _partition_netx, count_emulated
    from snn_deploy.emulator import Emulator
    from snn_deploy.netx import read_netx

    gts = lava_dl_gts("pilotnet_lif")
    net = gts / "network.net"
    network = read_netx(net, params=True)
    core_map = _partition_netx(network, target)
    emu = Emulator.from_network(network)
    bias = np.load(gts / "image.npy")
    return count_emulated(network.geometry, core_map, emu, [None], STEPS, input_bias=bias)


def price(counts, target):
    from snn_deploy.cost.estimate import estimate_neuromorphic
    from snn_deploy.timeline import ScanTiming

    r = estimate_neuromorphic(counts, target, ScanTiming(STEPS, 1, 0, scanline_period_s=0.0))
    return r.t_bb_s / STEPS * 1e6, r.e_dyn_j * 1e3, r


def with_costs(target, tmp: Path, **values):
    """``target`` with some ``cost`` figures replaced (a file whose ``base`` is the target)."""
    from snn_deploy.targets import load_target

    body = "".join(f"  {k}: {{value: {v}}}\n" for k, v in values.items())
    path = tmp / f"{target.name}-calibrating.yaml"
    path.write_text(f"name: {target.name}\nbase: {target.path}\ncost:\n{body}")
    return load_target(path)


def calibrate(counts, target) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        lo, hi = 0.0, 100.0  # ns per word; the step time grows with it
        if price(counts, with_costs(target, tmp, time_synmem_word_ns=lo))[0] > MEASURED_STEP_US:
            print("the step is slower than measured even without synaptic-memory reads")
            return
        for _ in range(60):
            mid = (lo + hi) / 2
            step = price(counts, with_costs(target, tmp, time_synmem_word_ns=mid))[0]
            lo, hi = (mid, hi) if step < MEASURED_STEP_US else (lo, mid)
        _, e_raw, _ = price(counts, with_costs(target, tmp, energy_calibration=1.0))
    print(
        f"cost.time_synmem_word_ns = {lo:.3f}  (modelled PilotNet-LIF step = {MEASURED_STEP_US} us)"
    )
    print(f"cost.energy_calibration = {MEASURED_E_DYN_MJ / e_raw:.4f}  (per-op sum {e_raw:.4f} mJ)")


def edge_rows(frames: int) -> tuple[dict, str]:
    """Our Table VII row of the edge network at the recipe's lambda_reg sparsity."""
    import yaml

    from snn_deploy.cost.paper import PAPER_SPARSITY, edge_comparison

    lam = yaml.safe_load((ROOT / "recipes/edge.yaml").read_text())["train"]["lambda_reg"]
    sparsity = PAPER_SPARSITY[f"{lam:g}"]
    result = edge_comparison(None, frames)
    for name, row in result["rows"].items():
        if "clustered" in name and f"sparsity {sparsity}" in name and "loihi2" in name:
            return row, f"{result['cores']} cores on {result['chips']} chip(s), {name}"
    raise SystemExit("no edge row at the paper's sparsity")


def main(argv=None) -> int:
    from snn_deploy.targets import load_target

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calibrate", action="store_true")
    ap.add_argument("--frames", type=int, default=2, help="simulated edge frames (default 2)")
    ap.add_argument("--sdnn", type=Path, default=SDNN, help="PilotNet-SDNN 200x66 netx file")
    args = ap.parse_args(argv)
    target = load_target("loihi2")
    if args.calibrate:
        calibrate(pilotnet_counts(target), target)
        return 0

    cmap = partition_file(lava_dl_gts("pilotnet_lif") / "network.net", target)
    print("PilotNet-LIF on loihi2: per core (ours / Intel's compiler log)\n")
    print("| layer | tile | AxonIn | NeuronGr | Neurons | Synapses | AxonMap | AxonMem "
          "| cores | cores ours/Intel |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for p, intel in zip(cmap.layers, INTEL_LIF, strict=True):
        regs = list(p.registers.as_dict().values())
        cells = " | ".join(f"{o} / {t}" for o, t in zip(regs, intel[2:8], strict=True))
        tile = f"{tuple(p.tile)} / {intel[1]}" if intel[1] else "-"
        print(f"| {intel[0]} | {tile} | {cells} | {p.num_cores} / {intel[8]} "
              f"| {p.num_cores / intel[8]:.2f} |")  # fmt: skip
    total = cmap.total_cores
    print(f"| total | | | | | | | | {total} / {INTEL_LIF_CORES} | {total / INTEL_LIF_CORES:.2f} |")
    sdnn = partition_file(args.sdnn, target).total_cores if args.sdnn.is_file() else None
    if sdnn is not None:
        print(
            f"\nPilotNet-SDNN (200x66): {sdnn} cores / {INTEL_SDNN_CORES} measured = "
            f"{sdnn / INTEL_SDNN_CORES:.2f}"
        )

    step_us, e_mj, r = price(pilotnet_counts(target), target)
    print(f"\nPilotNet-LIF, {STEPS} steps per frame (calibrated on this run: see --calibrate)")
    print(f"step time  {step_us:8.1f} us / {MEASURED_STEP_US} us measured = "
          f"{step_us / MEASURED_STEP_US:.2f}")  # fmt: skip
    print(f"E_dyn      {e_mj:8.3f} mJ / {MEASURED_E_DYN_MJ} mJ measured = "
          f"{e_mj / MEASURED_E_DYN_MJ:.2f}")  # fmt: skip
    print(f"E_static   {r.e_static_j * 1e3:8.3f} mJ per frame (0.567 mJ measured: 1.661 - 1.094)")
    parts = ", ".join(f"{k} {v:.1f}" for k, v in r.step_parts_us.items())
    print(f"busiest core per step, us: {parts}")

    row, what = edge_rows(args.frames)
    t_ratio, e_ratio = row["T_Bb_ms"] / 16.5, row["E_dyn_mJ"] / 2.3
    print(f"\nEdge SpikeCloudNet (recipes/edge.yaml), {what}")
    print(f"T_Bb  {row['T_Bb_ms']:8.2f} ms / 16.5 ms (Table VII) = {t_ratio:.2f}")
    print(f"E_dyn {row['E_dyn_mJ']:8.3f} mJ / 2.3 mJ (Table VII) = {e_ratio:.2f}")
    print(
        f"\ncores {total}/{INTEL_LIF_CORES} (SDNN {sdnn}/{INTEL_SDNN_CORES}); step "
        f"{step_us / MEASURED_STEP_US:.2f}x, E_dyn {e_mj / MEASURED_E_DYN_MJ:.2f}x measured; "
        f"edge T_Bb {t_ratio:.2f}x, E_dyn {e_ratio:.2f}x Table VII"
    )
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "2")
    sys.exit(main())
