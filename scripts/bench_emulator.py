"""Throughput of the emulator against Lava's CPU backend, same network and input, one run.

Network: 5 conv layers, 3x3, stride 1, padding 1, 64 x 64 x 16 each (CUBA: iDecay 4096, vDecay
1024, random even weights), fed binary input spikes of the given sparsity. Lava runs it on
``Loihi2SimCfg(select_tag="fixed_pt")``; the emulator in dense mode (step schedule), sparse mode
on the step schedule and sparse mode on the layer-major one (the default), one stream and
``--batch`` streams. Build / compile / start-up times are excluded from the ratios and printed
separately. The spikes of every layer are checked equal between Lava and every evaluation of
the emulator.

    .venv/bin/python scripts/bench_emulator.py [--steps 20] [--batch 64] [--sparsity 0.97]
        [--threads 2] [--device cpu|cuda] [--vth 70] [--json]

``--sdnn`` instead times sigma-delta networks: lava-dl's PilotNet-SDNN test file on its
``input.npy`` and Intel's N-DNS network with axonal delays (``--ndns``, default
``../shared/anchors/ndns/sdnn_delays.net``) on a seeded random walk of graded input, Lava
fixed_pt against the emulator (dense and sparse mode, one stream and ``--batch`` streams; the C
kernels where built) in the same run, every layer's messages checked equal to Lava's.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

import h5py
import numpy as np
import torch

SIZE, CHANNELS, LAYERS = 64, 16, 5


def write_network(path: str, seed: int, weight_max: int, vth: int) -> None:
    """The benchmark network as a netx HDF5 file (slayer's export layout)."""
    rng = np.random.default_rng(seed)
    with h5py.File(path, "w") as f:
        for i in range(LAYERS):
            g = f.create_group(f"layer/{i}")
            g.create_dataset("type", (1,), "S10", [b"conv"])
            g.create_dataset("shape", data=np.array([CHANNELS, SIZE, SIZE]))
            w = rng.integers(-weight_max // 2, weight_max // 2 + 1, (CHANNELS, CHANNELS, 3, 3)) * 2
            g.create_dataset("weight", data=w.astype(np.float32))
            for key, value in (("stride", 1), ("padding", 1), ("dilation", 1)):
                g.create_dataset(key, data=np.array([value, value]))
            g.create_dataset("groups", data=1)
            for key, value in (("iDecay", 4096), ("vDecay", 1024), ("vThMant", vth)):
                g.create_dataset(f"neuron/{key}", data=value)
            g.create_dataset("neuron/type", data=np.bytes_("CUBA"))


def timed_run(emu, steps: int, spikes: np.ndarray, repeats: int) -> float:
    """Best wall time of ``repeats`` runs (seconds), after one warm-up run."""
    emu.run(min(steps, 2), input_spikes=spikes[..., :2], record=())
    best = float("inf")
    for _ in range(repeats):
        if emu.device.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        emu.run(steps, input_spikes=spikes, record=())
        if emu.device.type == "cuda":
            torch.cuda.synchronize()
        best = min(best, time.perf_counter() - t0)
    return best


def sdnn_rows(args, log) -> dict:
    """The ``--sdnn`` rows: per network, Lava's ms per step and the emulator's per mode."""
    from snn_deploy.emulator import Emulator
    from snn_deploy.lava.run import run_netx
    from snn_deploy.netx.testing import lava_dl_test_data

    cases = []
    gts = lava_dl_test_data("pilotnet_sdnn")
    if gts is not None:
        root = gts / "gts/pilotnet_sdnn"
        cases.append(("PilotNet-SDNN", root / "network.net", np.load(root / "input.npy")))
    if os.path.isfile(args.ndns):
        rng = np.random.default_rng(3)
        walk = np.cumsum(rng.integers(-30, 31, size=(257, args.steps)), axis=-1)
        cases.append(("N-DNS (delays)", args.ndns, walk))
    from snn_deploy.emulator import native

    out = {"native_kernels": native.status()[0], "torch_threads": args.threads}
    for name, net, x in cases:
        log(f"{name}: lava")
        checked = run_netx(net, args.steps, input_spikes=x, record=("s",))
        lava_step = run_netx(net, args.steps, input_spikes=x, record=()).run_seconds / args.steps
        emu = Emulator.from_netx(net, device=args.device)
        row = {"lava_ms_per_step": lava_step * 1e3}
        batch = np.stack([np.roll(x, b, axis=0) for b in range(args.batch)])
        for mode in ("dense", "sparse"):
            emu.mode = mode
            trace = emu.run(args.steps, input_spikes=x)
            pairs = zip(checked.trace.layers, trace.layers, strict=True)
            row["equal_lava"] = row.get("equal_lava", True) and all(
                np.array_equal(a.s, b.s) for a, b in pairs
            )
            log(f"{name}: emulator {mode}")
            t1 = timed_run(emu, args.steps, x, args.repeats) / args.steps
            tb = timed_run(emu, args.steps, batch, args.repeats) / args.steps / args.batch
            row[mode] = {"single_ms_per_step": t1 * 1e3, "single_ratio": lava_step / t1,
                         "batched_ms_per_stream_step": tb * 1e3,
                         "batched_ratio": lava_step / tb}  # fmt: skip
        row["load_average_1min"] = round(os.getloadavg()[0], 2)
        out[name] = row
    return out


def kitti_deployment(tmp: str, log):
    """The packaged edge checkpoint compiled for ``recipes/kitti.yaml``'s range (``compile edge
    --recipe kitti --target hala-point``: the KITTI grid does not fit the default target)."""
    from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint
    from snn_deploy.deploy import load_deployment

    log("compile edge --recipe kitti --target hala-point")
    out = os.path.join(tmp, "kitti-deploy")
    options = CompileOptions(target="hala-point", recipe="kitti", progress=False)
    compile_checkpoint("edge", out, options)
    return load_deployment(out)


def dense_backbone(deployment):
    """The dense float full-scan backbone of the deployment's source network: SCNet's conv
    and BatchNorm weights (the same tensors) in the dense reference's ``conv -> BN -> ReLU``
    blocks, on the deployment's grid."""
    from snn_deploy.models.checkpoint import load_checkpoint
    from snn_deploy.models.dense_reference import DenseBEVBackbone

    snn = load_checkpoint(deployment.source_checkpoint()).model.backbone
    recipe = deployment.recipe
    dense = DenseBEVBackbone(recipe.encoding.num_channels, recipe.model.block_channels)
    for block, src in zip(dense.blocks, snn.blocks, strict=True):
        block[0].load_state_dict(src.conv.state_dict())
        block[1].load_state_dict(src.bn.state_dict())
    return dense.eval()


def dense_bytes(deployment) -> int:
    """Memory of one dense float pass (bytes, from above): the input and, per block, its
    float32 output and as much again for the convolution's workspace."""
    x, y, c = deployment.input_shape
    total = 4 * x * y * c * 2
    for layer in deployment.manifest.layers:
        total += 2 * 4 * int(np.prod(layer.out_shape))
    return total


def kitti_rows(args, log) -> dict:
    """``--kitti``: one simulated KITTI-range frame through the emulated backbone (bit-exact,
    every step) and the dense float backbone of the same network, in the same run."""
    import resource

    from snn_deploy.data.calib import Calib
    from snn_deploy.data.simulator.dataset import simulate_frame
    from snn_deploy.data.simulator.scanner import ScannerConfig
    from snn_deploy.emulator import native
    from snn_deploy.encoding.spikecloud import encode_points
    from snn_deploy.machine import available_memory, check_memory

    with tempfile.TemporaryDirectory() as tmp:
        dep = kitti_deployment(tmp, log)
    log(f"simulate one urban frame (seed {args.seed}) and encode it at the KITTI range")
    frame = simulate_frame("urban", ScannerConfig(), Calib.kitti_default(),
                           np.random.default_rng([args.seed, 0]))  # fmt: skip
    cloud = encode_points(frame.points, dep.recipe.encoding, frame.scanline)
    steps = dep.schedule.num_steps
    emu = dep.emulator("cpu", "sparse")
    need = emu.run_bytes(steps) + dense_bytes(dep)
    check_memory(need, "the KITTI-range frame (emulator and float pass)", "use a smaller range")
    graded = torch.as_tensor(dep.graded_input(cloud).astype(np.int32))  # (x, y, c, T)
    bev = torch.as_tensor(cloud.to_dense()).sum(0, keepdim=True)  # [1, C, X, Y]
    dense = dense_backbone(dep)

    def emulated():
        emu.run(steps, input_spikes=graded, record=())

    def float_pass():
        with torch.no_grad():
            dense(bev)

    log("warm-up: the emulator's tables and kernels, the float pass")
    t0 = time.perf_counter()
    emulated()
    build_s = time.perf_counter() - t0
    float_pass()
    emu_runs, float_runs = [], []
    for r in range(args.repeats):  # interleaved: both sides see the same load
        log(f"timed run {r + 1} of {args.repeats}")
        t0 = time.perf_counter()
        emulated()
        emu_runs.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        float_pass()
        float_runs.append(time.perf_counter() - t0)
    load = os.getloadavg()[0]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    log("one more run, recording every layer's spikes (tap spikes)")
    emu.chunk_steps = 5  # the kernels' per-chunk records are a fifth of the frame's
    t0 = time.perf_counter()
    trace = emu.run(steps, input_spikes=graded, record=("s",))
    recorded_s = time.perf_counter() - t0
    emu.chunk_steps = None
    peak_recorded = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    log("one more run, as eval runs a frame: the tap layers' spikes recorded")
    tap_layers = sorted({tap.layer for tap in dep.taps})
    t0 = time.perf_counter()
    emu.run(steps, input_spikes=graded, record=("s",), layers=tap_layers)
    eval_frame_s = time.perf_counter() - t0
    taps = {}
    for tap, (w0, w1) in zip(dep.taps, dep.schedule.tap_windows, strict=True):
        taps[f"layer {tap.layer}"] = int(trace.layers[tap.layer].s[..., w0:w1].sum())
    neurons = sum(int(np.prod(layer.out_shape)) for layer in dep.manifest.layers)
    emu_s, float_s = min(emu_runs), min(float_runs)
    return {
        "deployment": "edge weights compiled for recipes/kitti.yaml (compile --recipe)",
        "grid": list(dep.input_shape), "steps": steps, "neurons": neurons,
        "input_events": int((graded != 0).sum()),
        "layer_spikes": [int(layer.s.sum()) for layer in trace.layers],
        "tap_spikes": taps, "torch_threads": torch.get_num_threads(),
        "native_kernels": native.status()[0], "emulator_warmup_s": build_s,
        "emulator_runs_s": emu_runs, "float_runs_s": float_runs,
        "emulator_s": emu_s, "float_s": float_s, "ratio": emu_s / float_s,
        "frames_per_hour": 3600.0 / emu_s, "float_frames_per_hour": 3600.0 / float_s,
        "ns_per_neuron_step": emu_s / (neurons * steps) * 1e9,
        "recorded_run_s": recorded_s, "eval_frame_s": eval_frame_s,
        "eval_frame_predicted_bytes": emu.run_bytes(steps, 1, ("s",), tap_layers),
        "predicted_bytes": need, "peak_rss_bytes": peak, "peak_rss_recorded_bytes": peak_recorded,
        "available_bytes": available_memory(), "load_average_1min": round(load, 2),
    }  # fmt: skip


def print_kitti(r: dict) -> None:
    gib = 2**30
    print(f"KITTI-range frame: {r['deployment']}, grid {r['grid']}, {r['steps']} steps, "
          f"{r['neurons']:,} neurons, {r['input_events']:,} input events; "
          f"{r['torch_threads']} torch threads, native kernels: {r['native_kernels']}, "
          f"load average {r['load_average_1min']}")  # fmt: skip
    print(f"spikes per layer {r['layer_spikes']}; tap spikes (schedule windows) "
          f"{r['tap_spikes']}")  # fmt: skip
    runs = ", ".join(f"{t:.2f}" for t in r["emulator_runs_s"])
    fruns = ", ".join(f"{t:.2f}" for t in r["float_runs_s"])
    print(f"emulated backbone (bit-exact, all {r['steps']} steps): {r['emulator_s']:.2f} s "
          f"(runs {runs}; first run {r['emulator_warmup_s']:.1f} s), "
          f"{r['ns_per_neuron_step']:.2f} ns per neuron-step, "
          f"{r['frames_per_hour']:.0f} frames per hour")  # fmt: skip
    print(f"dense float full-scan backbone (one pass): {r['float_s']:.2f} s (runs {fruns}), "
          f"{r['float_frames_per_hour']:.0f} frames per hour")  # fmt: skip
    print(f"recording the spikes: every layer's {r['recorded_run_s']:.2f} s, the tap layers' "
          f"(eval's whole frame) {r['eval_frame_s']:.2f} s, predicted "
          f"{r['eval_frame_predicted_bytes'] / gib:.2f} GiB")  # fmt: skip
    print(f"memory: predicted {r['predicted_bytes'] / gib:.2f} GiB, peak RSS "
          f"{r['peak_rss_bytes'] / gib:.2f} GiB (timed runs), "
          f"{r['peak_rss_recorded_bytes'] / gib:.2f} GiB with the recording run")  # fmt: skip
    print(f"emulator / float {r['ratio']:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--sparsity", type=float, default=0.97, help="share of input neurons silent")
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--weight-max", type=int, default=24)
    ap.add_argument("--vth", type=int, default=70, help="vThMant of every layer")
    ap.add_argument("--json", action="store_true", help="print only JSON")
    ap.add_argument("--sdnn", action="store_true", help="time PilotNet-SDNN and N-DNS instead")
    ap.add_argument("--ndns", default=os.path.join(os.path.dirname(__file__),
                    "../../shared/anchors/ndns/sdnn_delays.net"))  # fmt: skip
    ap.add_argument(
        "--kitti",
        action="store_true",
        help="one simulated KITTI-range frame: emulator against the float pass",
    )
    ap.add_argument("--seed", type=int, default=0, help="--kitti: the simulated frame's seed")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    if args.kitti:
        rows = kitti_rows(args, lambda m: args.json or print(m, file=sys.stderr, flush=True))
        print(json.dumps(rows, indent=2)) if args.json else print_kitti(rows)
        return
    if args.sdnn:
        rows = sdnn_rows(args, lambda m: args.json or print(m, file=sys.stderr, flush=True))
        if args.json:
            print(json.dumps(rows, indent=2))
        nets = {k: v for k, v in rows.items() if isinstance(v, dict)}
        if not args.json:
            print(f"{args.steps} steps, {args.threads} torch threads, native kernels: "
                  f"{rows['native_kernels']}")  # fmt: skip
        for name, r in () if args.json else nets.items():
            print(f"{name}: load average {r['load_average_1min']} after the run")
            for mode in ("dense", "sparse"):
                e = r[mode]
                print(f"{name} {mode}: lava {r['lava_ms_per_step']:.1f} ms/step; emulator single "
                      f"{e['single_ms_per_step']:.2f} ms/step ({e['single_ratio']:.0f}x), batch "
                      f"{args.batch}: {e['batched_ms_per_stream_step']:.3f} ms/stream-step "
                      f"({e['batched_ratio']:.0f}x); equal to Lava: {r['equal_lava']}")  # fmt: skip
        if not all(r["equal_lava"] for r in nets.values()):
            sys.exit("emulator messages differ from Lava's")
        return

    from snn_deploy.emulator import Emulator
    from snn_deploy.lava.run import run_netx

    def log(msg: str) -> None:
        if not args.json:
            print(msg, file=sys.stderr, flush=True)

    rng = np.random.default_rng(1)
    shape = (SIZE, SIZE, CHANNELS)
    # spikes as bool (what the emulator takes without a conversion pass); Lava gets the same
    # values as int64, the dtype its RingBuffer sends
    single = rng.random((*shape, args.steps)) >= args.sparsity
    batched = rng.random((args.batch, *shape, args.steps)) >= args.sparsity
    batched[0] = single
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.net")
        write_network(path, 0, args.weight_max, args.vth)
        log("lava: recording spikes (for the equality check)")
        lava_in = single.astype(np.int64)
        checked = run_netx(path, args.steps, input_spikes=lava_in, input_shape=shape, record=("s",))
        log("lava: timing run without recorders")
        lava = run_netx(path, args.steps, input_spikes=lava_in, input_shape=shape, record=())
        lava_step = lava.run_seconds / args.steps

        t0 = time.perf_counter()
        emu = Emulator.from_netx(path, input_shape=shape, device=args.device)
        build_s = time.perf_counter() - t0
        rows, equal, activity = {}, True, None
        # the step schedule's sparse mode is the layer-major one's baseline (same integers)
        for mode, schedule in (("dense", "auto"), ("sparse", "step"), ("sparse", "auto")):
            emu.mode, emu.schedule = mode, schedule
            mode = f"{mode}/{'layer' if emu._layer_major() else 'step'}"
            trace = emu.run(args.steps, input_spikes=single, record=("s",))
            pairs = zip(checked.trace.layers, trace.layers, strict=True)
            equal = equal and all(np.array_equal(a.s, b.s) for a, b in pairs)
            activity = [float(np.mean(layer.s)) for layer in trace.layers]
            log(f"emulator {mode}: single stream")
            t1 = timed_run(emu, args.steps, single, args.repeats) / args.steps
            log(f"emulator {mode}: batch {args.batch}")
            tb = timed_run(emu, args.steps, batched, args.repeats) / args.steps / args.batch
            rows[mode] = {
                "single_ms_per_step": t1 * 1e3,
                "single_ratio": lava_step / t1,
                "batched_ms_per_stream_step": tb * 1e3,
                "batched_ratio": lava_step / tb,
            }
    result = {
        "network": f"{LAYERS} conv layers 3x3, {SIZE}x{SIZE}x{CHANNELS}, CUBA",
        "steps": args.steps,
        "input_sparsity": args.sparsity,
        "layer_spike_rates": [round(a, 4) for a in activity],
        "device": args.device if args.device != "cuda" else torch.cuda.get_device_name(0),
        "torch_threads": args.threads,
        "load_average_1min": round(os.getloadavg()[0], 2),
        "spikes_equal_lava": equal,
        "lava_ms_per_step": lava_step * 1e3,
        "lava_build_s": round(lava.build_seconds, 2),
        "emulator_build_s": round(build_s, 3),
        "batch": args.batch,
        "emulator": rows,
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"{result['network']}, {args.steps} steps, input sparsity {args.sparsity}, "
          f"layer spike rates {result['layer_spike_rates']}, {result['device']}, "
          f"{args.threads} torch threads, load {result['load_average_1min']}")  # fmt: skip
    print(f"lava (Loihi2SimCfg fixed_pt): {lava_step * 1e3:.1f} ms/step; "
          f"build+compile+start {lava.build_seconds:.1f} s; emulator build {build_s:.3f} s; "
          f"spikes equal: {equal}")  # fmt: skip
    for mode, r in rows.items():
        print(f"emulator {mode:12s}: single {r['single_ms_per_step']:.3f} ms/step "
              f"({r['single_ratio']:.0f}x), batch {args.batch}: "
              f"{r['batched_ms_per_stream_step']:.4f} ms/stream-step "
              f"({r['batched_ratio']:.0f}x)")  # fmt: skip
    if not equal:
        sys.exit("emulator spikes differ from Lava's")


if __name__ == "__main__":
    main()
