"""Streaming vs full-scan timing of SpikeCloudNet, measured on this machine.

1. Per-scanline backbone update: ``SCNet.step`` on one time step, against the scanline period
   ``scan_period / T`` (T = the recipe's scanlines; scan period from the data's sensor.json,
   else 100 ms = 10 Hz). Ratio < 1: the backbone keeps up with the scanner.
2. End-to-end latency from the start of the scan to the boxes, for the same detector:
   - streaming: scanline t arrives at ``(t + 1) * period``; the backbone updates as soon as the
     line is there and the previous update is done; the host (bridge + neck + head) and decoding
     run once after the last update;
   - full scan: wait for the whole scan, then run the backbone multi-step over all T, then the
     host and decoding;
   - dense reference: wait for the whole scan, then a PillarNet-like BEV CNN of the same layout
     (untrained weights: timing only), then the same host.
   Printed as latencies and as ratios to the streaming latency.

    .venv/bin/python scripts/bench_model.py [--checkpoint default] [--data DIR] [--threads 1]
"""

from __future__ import annotations

import argparse
import statistics
import time


def _time(fn, repeat: int) -> float:
    fn()  # warm-up
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default="default", help="checkpoint path or name [default]")
    ap.add_argument(
        "--data", default=None, help="KITTI tree to take a frame (and sensor.json) from"
    )
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    ap.add_argument("--repeat", type=int, default=5, help="timed repetitions (median)")
    args = ap.parse_args()

    import torch

    from snn_deploy.encoding.spikecloud import spikeclouds_to_dense_tensor
    from snn_deploy.models.checkpoint import build_model, load_checkpoint

    torch.set_num_threads(args.threads)
    ckpt = load_checkpoint(args.checkpoint)
    model, recipe = ckpt.model, ckpt.recipe
    t_steps = recipe.encoding.num_scanlines
    scan_period, source = 0.1, "assumed 10 Hz scan"
    if args.data:
        from snn_deploy.data.kitti import read_sensor_meta
        from snn_deploy.dataset import FrameSet

        frames = FrameSet(args.data, "all", recipe)
        x = spikeclouds_to_dense_tensor([frames.sample(0)[0]])
        sensor = read_sensor_meta(args.data)
        if sensor and "scan_period_s" in sensor:
            scan_period, source = float(sensor["scan_period_s"]), f"{args.data}/sensor.json"
    else:
        # a synthetic scan of realistic sparsity: 1 % of the cells active per scanline
        gx, gy = recipe.encoding.grid.shape
        g = torch.Generator().manual_seed(0)
        x = torch.rand(1, t_steps, recipe.encoding.num_channels, gx, gy, generator=g) < 0.01
        x = x.float() * torch.randint(1, 4, x.shape, generator=g).float()
    period = scan_period / t_steps
    dense = build_model(recipe.with_architecture("dense-reference")).eval()

    with torch.no_grad():
        taps, _ = model.backbone(x, return_all=True)
        sums = [t.sum(1) for t in taps]
        state = model.backbone.initial_state()
        for t in range(t_steps - 1):  # a mid-scan state, so the timed step is a typical one
            _, state = model.backbone.step(x[:, t], state)
        last = x[:, t_steps - 1]
        t_step = _time(lambda: model.backbone.step(last, state), args.repeat * 4)
        t_full_bb = _time(lambda: model.backbone(x), args.repeat)
        t_host = _time(
            lambda: model.decode(dict(zip(_names(), model.host(*sums), strict=True))), args.repeat
        )
        t_dense = _time(lambda: dense.decode(dense(x)), args.repeat)

    # streaming pipeline: line t ready at (t+1)*period; each update waits for line and backbone
    done = 0.0
    for t in range(t_steps):
        done = max(done, (t + 1) * period) + t_step
    streaming = done + t_host
    full_scan = t_steps * period + t_full_bb + t_host
    dense_scan = t_steps * period + t_dense
    bb = model.backbone
    n_params = sum(p.numel() for p in model.parameters())
    gx, gy = recipe.encoding.grid.shape
    print(
        f"model        {recipe.name}: SCNet_{max(bb.channels)}^{len(bb.channels)}, "
        f"{n_params} parameters, input T={t_steps} x {gx} x {gy}, {args.threads} thread(s)"
    )
    print(
        f"scan         {scan_period * 1e3:.1f} ms ({source}), scanline period {period * 1e3:.3f} ms"
    )
    print(
        f"backbone     single step {t_step * 1e3:.3f} ms per scanline; "
        f"ratio to scanline period {t_step / period:.3f} "
        f"({'keeps up' if t_step <= period else 'falls behind'})"
    )
    print(
        f"backbone     full scan multi-step {t_full_bb * 1e3:.2f} ms; "
        f"host+decode {t_host * 1e3:.2f} ms; dense reference full pass {t_dense * 1e3:.2f} ms"
    )
    print(
        f"end-to-end   streaming {streaming * 1e3:.2f} ms, full-scan {full_scan * 1e3:.2f} ms, "
        f"dense reference {dense_scan * 1e3:.2f} ms"
    )
    print(
        f"ratio        full-scan / streaming {full_scan / streaming:.3f}; "
        f"dense reference / streaming {dense_scan / streaming:.3f}"
    )
    print(
        f"after scan   streaming {(streaming - t_steps * period) * 1e3:.2f} ms vs full-scan "
        f"{(full_scan - t_steps * period) * 1e3:.2f} ms: ratio "
        f"{(full_scan - t_steps * period) / max(streaming - t_steps * period, 1e-12):.2f}"
    )


def _names():
    from snn_deploy.models.decode import HEAD_OUTPUTS

    return HEAD_OUTPUTS


if __name__ == "__main__":
    main()
