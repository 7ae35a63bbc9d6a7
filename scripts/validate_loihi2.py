"""The Loihi 2 model against Intel's measurements on the chip.

``python scripts/validate_loihi2.py [--calibrate]``

1. Partitions lava-dl's PilotNet-LIF file on ``loihi2`` and prints, per layer, our per-core
   registers and cores against Intel's compiler log; PilotNet-SDNN's total against 61 cores
   (``--sdnn FILE``: the tutorial's 200x66 file, skipped when absent); then YOLO-KP on
   ``hala-point``, input layer through the adapter and on cores: per layer our tile, registers,
   Synapses and Neurons percent and cores against both of Intel's tables (YOLO-KP's geometry
   with the weight precision Intel's table implies, or ``--yolo FILE``, a netx file such as
   ``make_yolo_kp_like.py`` writes).
2. Runs PilotNet-LIF in the bit-exact emulator (``image.npy`` as the input layer's bias,
   ``reset_interval`` = 16 steps), prices the counts and prints our neuron updates and SynOps
   per frame beside Intel's profiler's (and PilotNet-SDNN's neuron updates), then every public
   run of the benchmark (step, dynamic and static energy) beside our value and range.
3. Prints the paper's Table VII beside ours (``scripts/reproduce_table_vii.py``; skip with
   ``--no-table-vii``): published measurements the model is never fitted to, with our value,
   range and ratio.

The paper's Table VII is ``scripts/reproduce_table_vii.py``'s (the trained ``edge`` network's
own spikes).

Every comparison is printed as a ratio measured / ours. ``--calibrate`` prints the three
calibrated figures of the chip file, each as a value (the median over its calibration runs) and
a range (their spread), from the other figures: ``cost.time_synmem_word_ns`` (the read time
per synaptic-memory word that makes the modelled step each Oheo Gulch run's),
``cost.energy_calibration`` (each run's dynamic energy over the per-op sum) and
``power.static_w_per_chip`` (the Oheo Gulch runs' static power).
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
# Intel's YOLO-KP tables (lava-dl tutorials/lava/lib/dl/netx/yolo_kp/run.ipynb, commit d825ac5,
# and a profiling run with the input on cores), input layer first: tile, AxonIn, NeuronGr,
# Neurons, Synapses, AxonMap, AxonMem, cores, Synapses %, Neurons %
INTEL_YOLO = [
    ("input 448x448x3", (16, 28, 3), 1, 1, 17472, 0, 448, 224, 448, None, None),
    ("1: 3x3 s2 3->16", (8, 28, 16), 1, 1, 3584, 54, 224, 112, 224, 0.34, 87.52),
    ("2: 3x3 s2 16->32", (8, 14, 32), 1, 1, 3584, 576, 112, 56, 112, 3.60, 87.52),
    ("3: 3x3 s2 32->64", (4, 14, 64), 1, 1, 3584, 1728, 56, 28, 56, 10.80, 87.52),
    ("4: 3x3 s2 64->128", (4, 7, 128), 1, 1, 3584, 6336, 28, 56, 28, 39.60, 87.52),
    ("5: 3x3 128->256", (4, 7, 128), 1, 1, 3584, 12672, 28, 28, 56, 79.20, 87.52),
    ("6: 3x3 s2 256->256", (8, 7, 64), 1, 1, 3584, 11520, 56, 448, 16, 72.00, 87.52),
    ("7: 3x3 256->512", (8, 7, 64), 1, 1, 3584, 13824, 56, 56, 32, 86.40, 87.52),
    ("8: 1x1 512->256", (2, 7, 256), 1, 1, 3584, 10752, 14, 56, 14, 67.20, 87.52),
    ("9: 3x3 256->512", (8, 7, 64), 1, 1, 3584, 13824, 56, 28, 32, 86.40, 87.52),
    ("10: 1x1 512->48", (4, 14, 48), 2, 2, 2688, 3072, 2688, 0, 4, 19.20, 65.64),
]
INTEL_YOLO_CONV_CORES, INTEL_YOLO_INPUT_CORES = 574, 448
# YOLO-KP's conv blocks (lava-dl slayer/object_detection/models/yolo_kp.py): in, out, kernel,
# stride, padding, and the bits a weight Intel's Synapses words imply (as make_yolo_kp_like.py)
YOLO_BLOCKS = [(3, 16, 3, 2, 1, 8), (16, 32, 3, 2, 1, 8), (32, 64, 3, 2, 1, 6),
               (64, 128, 3, 2, 1, 6), (128, 256, 3, 1, 1, 6), (256, 256, 3, 2, 1, 5),
               (256, 512, 3, 1, 1, 6), (512, 256, 1, 1, 0, 6), (256, 512, 3, 1, 1, 6),
               (512, 48, 1, 1, 0, 8)]  # fmt: skip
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


def yolo_layers(path: Path | None):
    """YOLO-KP's layers: from a netx file, or its geometry with the implied precisions."""
    from snn_deploy.compiler.netx_layers import read_netx_layers
    from snn_deploy.netx import LayerGeometry
    from snn_deploy.netx.format import conv_output_size

    if path is not None:
        return read_netx_layers(path)[0]
    prev, size = (448, 448, 3), 448
    layers = [LayerGeometry(0, "input", "input", prev, prev, sigma_delta=True, on_cores=False)]
    for i, (_ci, co, k, st, pad, bits) in enumerate(YOLO_BLOCKS, start=1):
        size = conv_output_size(size, k, st, pad, 1)
        out = (size, size, co)
        layers.append(LayerGeometry(i, f"layer{i}", "conv", prev, out, (k, k), (st, st),
                                    (pad, pad), weight_bits=bits, sigma_delta=True))  # fmt: skip
        prev = out
    return layers


def yolo_table(path: Path | None) -> tuple[int, int]:
    """Print YOLO-KP on hala-point against Intel's two tables; (conv cores, input cores)."""
    from snn_deploy.compiler.partition import partition
    from snn_deploy.targets import load_target

    hala = load_target("hala-point")
    layers = yolo_layers(path)
    off = partition(layers, hala, input_layer="adapter")
    on = partition(layers, hala, input_layer="cores")
    syn_cap = hala.core.conv_synapse_words
    print("\nYOLO-KP on hala-point: per core (ours / Intel's tables); the input row with the")
    print("input layer on cores, the others with it through the adapter\n")
    print("| layer | tile | bits/weight | AxonIn | NeuronGr | Neurons | Synapses | AxonMap "
          "| AxonMem | Synapses % | cores | cores ours/Intel |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for k, intel in enumerate(INTEL_YOLO):
        p = on.layers[0] if k == 0 else off.layers[k]
        regs = list(p.registers.as_dict().values())
        cells = " | ".join(f"{o} / {t}" for o, t in zip(regs, intel[2:8], strict=True))
        pct = (
            "-" if intel[9] is None else f"{100 * p.registers.synapses / syn_cap:.2f} / {intel[9]}"
        )
        bits = "-" if p.kind == "input" else str(p.stored_bits)
        print(f"| {intel[0]} | {tuple(p.tile)} / {intel[1]} | {bits} | {cells} | {pct} "
              f"| {p.num_cores} / {intel[8]} | {p.num_cores / intel[8]:.2f} |")  # fmt: skip
    conv = off.total_cores
    inp = on.layers[0].num_cores
    print(f"| conv total | | | | | | | | | | {conv} / {INTEL_YOLO_CONV_CORES} "
          f"| {conv / INTEL_YOLO_CONV_CORES:.2f} |")  # fmt: skip
    print(f"| with the input on cores | | | | | | | | | | {on.total_cores} / "
          f"{INTEL_YOLO_CONV_CORES + INTEL_YOLO_INPUT_CORES} | |")  # fmt: skip
    return conv, inp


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


def runs(target) -> list[dict]:
    """Every public run of PilotNet-LIF's benchmark, from the chip file's anchors section."""
    a = {k: f.value for k, f in target.figures["anchors"].items()}
    keys = ("commits", "boards", "step_us", "static_w", "e_dyn_mj")
    cols = [a[f"pilotnet_lif_run_{k}"] for k in keys]
    return [dict(zip(keys, row, strict=True)) for row in zip(*cols, strict=True)]


def time_runs(target) -> list[dict]:
    """The runs the time figure is fitted on: the Oheo Gulch board's (the Kapoho Point build's
    two are 20 % slower on the same one-chip workload, a different board and software build
    whose extra time the chip's per-operation figures cannot carry)."""
    return [r for r in runs(target) if r["boards"] == "oheo-gulch"]


def spread(values) -> tuple[float, float, float]:
    """(median, low, high): a ranged figure's value and range from its calibration runs."""
    v = sorted(values)
    return float(np.median(v)), v[0], v[-1]


def fit_word_time(counts, target, tmp: Path, step_us: float) -> float | None:
    """The read time per synaptic-memory word that makes the modelled step ``step_us``."""
    lo, hi = 0.0, 100.0  # ns per word; the step time grows with it
    if price(counts, with_costs(target, tmp, time_synmem_word_ns=lo))[0] > step_us:
        return None
    for _ in range(50):
        mid = (lo + hi) / 2
        step = price(counts, with_costs(target, tmp, time_synmem_word_ns=mid))[0]
        lo, hi = (mid, hi) if step < step_us else (lo, mid)
    return lo


def calibrate(counts, target) -> None:
    """Print the three calibrated figures, each as value (median) and range (low, high) over
    its calibration runs: the word time on the Oheo Gulch runs' steps, the energy factor on
    every run's dynamic energy (the same workload: its operations do not depend on the board),
    the static power on the Oheo Gulch runs (a one-chip board: its static power is the chip's;
    the Kapoho Point build's board carries more chips, whose share is not stated)."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        words = []
        for r in time_runs(target):
            w = fit_word_time(counts, target, tmp, r["step_us"])
            if w is None:
                print(f"run {r['commits']}: the step is slower than measured without reads")
                return
            words.append(w)
            print(f"  run {r['commits']} ({r['boards']}): step {r['step_us']} us -> {w:.3f} ns")
        _, e_raw, _ = price(counts, with_costs(target, tmp, energy_calibration=1.0))
    ks = [r["e_dyn_mj"] / e_raw for r in runs(target)]
    for name, (v, lo, hi) in (
        ("cost.time_synmem_word_ns", spread(words)),
        ("cost.energy_calibration", spread(ks)),
        ("power.static_w_per_chip", spread([r["static_w"] for r in time_runs(target)])),
    ):
        # the file rounds a range outward, so that it holds every run
        print(f"{name} = {v:.4f}  range [{lo:.5f}, {hi:.5f}]")
    print(f"(per-op sum of the PilotNet-LIF frame at a factor of 1: {e_raw:.4f} mJ)")


# Intel's profiler, per frame (read off the notebooks' activity plots, about +-4e6 per core):
# neuron updates and SynOps of PilotNet-LIF (16 steps) and PilotNet-SDNN (one step)
PROFILER = {"PilotNet-LIF": (5.9e6, 3.65e7), "PilotNet-SDNN": (2.49e5, 5.95e5)}


def sdnn_updates(path: Path, target) -> float | None:
    """PilotNet-SDNN's neuron updates per frame (one step) as the chip counts them: every
    allocated compartment of its cores x the sigma-delta passes (no spike adds any). Its
    SynOps need its input frame, which is not public."""
    if not path.is_file():
        return None
    cmap = partition_file(path, target)
    passes = target.core.neuron_passes_sigma_delta
    return float(sum(p.registers.neurons * p.num_cores * passes for p in cmap.layers))


def counts_table(r, sdnn: float | None) -> None:
    nu = sum(lc.neuron_updates for lc in r.layers)
    print("\nCounts per frame, ours / Intel's profiler (read off its activity plots)\n")
    print("| network | neuron updates | ratio | SynOps | ratio |")
    print("|---|---|---|---|---|")
    pn, ps = PROFILER["PilotNet-LIF"]
    print(f"| PilotNet-LIF (16 steps) | {nu:.3g} / {pn:.3g} | {nu / pn:.2f} "
          f"| {r.synops:.3g} / {ps:.3g} | {r.synops / ps:.2f} |")  # fmt: skip
    sn, ss = PROFILER["PilotNet-SDNN"]
    if sdnn is not None:
        print(f"| PilotNet-SDNN (1 step) | {sdnn:.3g} / {sn:.3g} | {sdnn / sn:.2f} "
              f"| - / {ss:.3g} (its input frame is not public) | - |")  # fmt: skip
    print(
        "\nSynOps: ours count every synapse an event reaches (activity x fan-out, the taps that "
        "land); Intel's plot shows about 0 on conv1's cores, which take the input layer's "
        "spikes, so its counter does not count those as SynOps (how it counts them is not "
        "published)."
    )


def _in(v: float, rng) -> str:
    return "yes" if rng[0] <= v <= rng[1] else "no"


def measurements_table(r, target) -> None:
    """Each public PilotNet-LIF run beside our value and range (the runs calibrate the
    ranges, so this shows how each run sits in them, nothing more)."""
    f = STEPS
    step = r.t_bb_s / f * 1e6
    step_rng = [v / f * 1e3 for v in (x * 1e3 for x in r.ranges["T_Bb"])]
    e, e_rng = r.e_dyn_j * 1e3, [v * 1e3 for v in r.ranges["E_dyn"]]
    st, st_rng = r.e_static_j * 1e3, [v * 1e3 for v in r.ranges["E_static"]]
    print("\nPilotNet-LIF, every public run (ours: value (range); the runs are the calibration)\n")
    print("| run | board | step us: measured / ours | in range | E_dyn mJ: measured / ours "
          "| in range | E_static mJ: measured / ours | in range |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for run in runs(target):
        s_m = run["step_us"]
        static_m = run["static_w"] * s_m * f * 1e-3  # W x frame time (ms) = mJ
        print(
            f"| {run['commits']} | {run['boards']} | {s_m} / {step:.1f} "
            f"({step_rng[0]:.1f}-{step_rng[1]:.1f}) = {s_m / step:.2f} | {_in(s_m, step_rng)} "
            f"| {run['e_dyn_mj']} / {e:.3f} ({e_rng[0]:.3f}-{e_rng[1]:.3f}) = "
            f"{run['e_dyn_mj'] / e:.2f} | {_in(run['e_dyn_mj'], e_rng)} "
            f"| {static_m:.3f} / {st:.3f} ({st_rng[0]:.3f}-{st_rng[1]:.3f}) = "
            f"{static_m / st:.2f} | {_in(static_m, st_rng)} |"
        )


def table_vii_rows() -> None:
    """The paper's Table VII (a published measurement the model is never fitted to) beside
    ours: the edge network's own spikes, as scripts/reproduce_table_vii.py prices them."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import reproduce_table_vii

    print("\nThe paper's Table VII (scripts/reproduce_table_vii.py, 3 simulated frames):\n")
    reproduce_table_vii.main([])


def main(argv=None) -> int:
    from snn_deploy.targets import load_target

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calibrate", action="store_true")
    ap.add_argument("--sdnn", type=Path, default=SDNN, help="PilotNet-SDNN 200x66 netx file")
    ap.add_argument("--yolo", type=Path, help="a YOLO-KP netx file (default: its geometry)")
    ap.add_argument(
        "--no-table-vii",
        dest="table_vii",
        action="store_false",
        help="skip the paper's Table VII (it compiles and runs the edge network)",
    )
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
    yolo_conv, yolo_in = yolo_table(args.yolo)

    counts = pilotnet_counts(target)
    step_us, e_mj, r = price(counts, target)
    counts_table(r, sdnn_updates(args.sdnn, target))
    measurements_table(r, target)
    parts = ", ".join(f"{k} {v:.1f}" for k, v in r.step_parts_us.items())
    print(f"busiest core per step, us: {parts}")
    if args.table_vii:
        table_vii_rows()

    print(
        f"\ncores {total}/{INTEL_LIF_CORES} (SDNN {sdnn}/{INTEL_SDNN_CORES}, YOLO-KP "
        f"{yolo_conv}/{INTEL_YOLO_CONV_CORES} + input {yolo_in}/{INTEL_YOLO_INPUT_CORES}); step "
        f"{step_us / MEASURED_STEP_US:.2f}x, E_dyn {e_mj / MEASURED_E_DYN_MJ:.2f}x measured"
    )
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "2")
    sys.exit(main())
