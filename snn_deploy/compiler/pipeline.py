"""``compile``: checkpoint -> DEPLOY directory, pass by pass.

``import -> fuse_bn -> map_neurons -> quantise -> [finetune] -> partition -> emit``. The output is
written into a temporary sibling directory and swapped into place only when every file is
complete (``snn_deploy.fsutil``: claimed and locked first; an existing DEPLOY is replaced only with
``force`` and only when it is a deployment; never a path that is, holds or lies in an input).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from snn_deploy.compiler.emit import manifest as man
from snn_deploy.compiler.emit import onnx as onnx_emit  # by module: the tests replace export_host
from snn_deploy.compiler.emit.netx import layer_geometry, netx_blocks
from snn_deploy.compiler.emit.nir import write_nir
from snn_deploy.compiler.emit.report import render_report
from snn_deploy.compiler.importer import import_checkpoint
from snn_deploy.compiler.partition import partition
from snn_deploy.compiler.passes import finetune as ft
from snn_deploy.compiler.passes.fuse_bn import fuse_bn
from snn_deploy.compiler.passes.map_neurons import map_neurons
from snn_deploy.compiler.passes.quantise import quantise
from snn_deploy.compiler.schedule import lava_schedule
from snn_deploy.deploy import Manifest
from snn_deploy.errors import UserError
from snn_deploy.fsutil import atomic_write, claim_output_dir, sha256_file, signals_held
from snn_deploy.netx import write_netx
from snn_deploy.targets import load_target

#: what an output directory of ``compile`` is called in messages (``fsutil.claim_output_dir``)
DEPLOY_WHAT = "a deployment (snn-deploy compile)"


@dataclass(frozen=True)
class CompileOptions:
    """Options of ``snn-deploy compile`` (see the command's help)."""

    target: str = "loihi2"
    input_message_bits: int = 8
    data: str | None = None
    finetune_epochs: int = 0
    emit_nir: bool = False
    force: bool = False
    progress: bool = True
    device: str = "cpu"
    train_split: str = "train"
    eval_split: str = "val"
    max_frames: int | None = None
    recipe: str | None = None  # another recipe's range for the checkpoint's weights


@dataclass
class CompileResult:
    """What a compile produced: the DEPLOY path, the manifest and seconds per pass."""

    out_dir: Path
    manifest: Manifest
    timings: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict:
        m = self.manifest
        return {
            "deploy": str(self.out_dir),
            "target": m.target,
            "checkpoint": m.checkpoint.model_dump(),
            "layers": len(m.layers),
            "cores": m.core_map.total_cores,
            "chips": m.core_map.chips_used,
            "input_shape": list(m.input_shape),
            "input_message_bits": m.input_message_bits,
            "num_steps": m.schedule.num_steps,
            "overflow_risk_layers": [
                layer.index for layer in m.layers if layer.saturation.overflow_risk
            ],
            "metrics": m.metrics.model_dump(mode="json"),
            "files": m.hashes,
            "timings_s": {k: round(v, 3) for k, v in self.timings.items()},
        }


class _Progress:
    """One tqdm bar over the passes, on stderr (silent when disabled)."""

    def __init__(self, names: list[str], enabled: bool) -> None:
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=len(names), desc="compile", unit="pass", file=sys.stderr)
        self.timings: dict[str, float] = {}

    def run(self, name: str, fn, *args, **kwargs):
        if self.bar is not None:
            self.bar.set_postfix_str(name)
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        self.timings[name] = time.perf_counter() - t0
        if self.bar is not None:
            self.bar.update(1)
        return out

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def emit_deployment(
    tmp: Path,
    graph,
    imported,
    core_map,
    target_name: str,
    metrics: dict,
    emit_nir: bool,
    host_module=None,
    activity=None,
    progress=None,
) -> dict:
    """Write every DEPLOY file into ``tmp``; returns the manifest."""
    run = progress.run if progress is not None else (lambda _n, fn, *a, **k: fn(*a, **k))
    schedule = lava_schedule(graph)
    with signals_held():  # a Ctrl-C inside h5py's native writer can crash the process
        run("emit netx", lambda: write_netx(tmp / "backbone.net", netx_blocks(graph)))
    host = host_module if host_module is not None else imported.checkpoint.model.host
    tap_shapes = [graph.layers[t].out_shape for t in graph.taps]
    host_info = run("emit onnx", onnx_emit.export_host, host, tap_shapes, tmp / "host.onnx")
    files = ["backbone.net", "host.onnx", "report.md"]
    if emit_nir:
        with signals_held():  # HDF5 too
            run("emit nir", write_nir, graph, tmp / "backbone.nir")
        files.append("backbone.nir")
    checkpoint = {"name": imported.name, "sha256": imported.sha256}
    if imported.recipe_file is not None:
        checkpoint["recipe_file"] = imported.recipe_file
    report = render_report(graph, schedule, core_map, checkpoint, target_name, metrics, activity)
    atomic_write(tmp / "report.md", report)
    hashes = {f: sha256_file(tmp / f) for f in sorted(files)}
    manifest = man.build_manifest(
        graph,
        schedule,
        core_map,
        host_info,
        imported.checkpoint.recipe.to_dict(),
        target_name,
        checkpoint,
        hashes,
        metrics,
    )
    atomic_write(tmp / "manifest.json", manifest.dumps())
    return manifest


def compile_checkpoint(
    checkpoint: str, out_dir: str | Path, options: CompileOptions
) -> CompileResult:
    """Compile ``checkpoint`` (a path or a packaged name) into ``out_dir``; see the module doc."""
    out_dir = Path(out_dir)
    files = (options.target, options.recipe)
    inputs = (checkpoint, options.data, *(f for f in files if f and Path(f).exists()))
    claim = claim_output_dir(
        out_dir, "deploy", options.force, inputs, option="-o DEPLOY", what=DEPLOY_WHAT
    )
    with claim:
        return _compile(checkpoint, claim, options)


def _compile(checkpoint: str, claim, options: CompileOptions) -> CompileResult:
    out_dir = claim.out
    target = load_target(options.target)
    if target.kind != "neuromorphic":
        raise UserError(f"target {target.name} is a {target.kind} target, not a neuromorphic one")
    if options.finetune_epochs and not options.data:
        raise UserError("--finetune-epochs needs --data (the dataset to finetune on)")
    if options.finetune_epochs < 0:
        raise UserError("--finetune-epochs must be >= 0")

    names = ["import", "fuse_bn", "map_neurons", "quantise"]
    if options.data:
        names += ["evaluate", "finetune"] if options.finetune_epochs else ["evaluate"]
    names += ["partition", "emit netx", "emit onnx"] + (["emit nir"] if options.emit_nir else [])
    bar = _Progress(names, options.progress)
    try:
        imported = bar.run("import", import_checkpoint, checkpoint, options.recipe)
        fused = bar.run("fuse_bn", fuse_bn, imported.graph)
        mapped = bar.run("map_neurons", map_neurons, fused)
        graph = bar.run("quantise", quantise, mapped, target, options.input_message_bits)
        metrics: dict = {"finetune_epochs": int(options.finetune_epochs)}
        host_module, activity = None, None
        if options.data:
            ctx = ft.DataContext.load(imported.checkpoint.recipe, options.data, options)
            ap = bar.run("evaluate", ft.evaluate_stages, imported.checkpoint.model, graph, ctx)
            if options.finetune_epochs:
                result = bar.run(
                    "finetune",
                    ft.finetune,
                    graph,
                    mapped,
                    imported.checkpoint.model,
                    ctx,
                    target,
                    options.finetune_epochs,
                )
                graph, host_module = result.graph, result.host
                ap["finetuned"] = ft.evaluate_fixed(
                    graph, host_module, imported.checkpoint.model, ctx
                )
                metrics["finetune_history"] = result.history
            metrics["ap"] = {k: ap[k] for k in ("float", "quantised", "finetuned") if k in ap}
            metrics["ap_metric"] = ft.AP_METRIC
            metrics["ap_scored"] = ap["scored"]  # split, frames, counted objects, warnings
            activity = ft.measure_activity(graph, ctx)
        core_map = bar.run("partition", partition, layer_geometry(graph), target)
        manifest = emit_deployment(
            claim.make_tmp(),
            graph,
            imported,
            core_map,
            target.name,
            metrics,
            options.emit_nir,
            host_module,
            activity,
            bar,
        )
        claim.install()  # the temporary directory is removed by the claim on any failure
    finally:
        bar.close()
    return CompileResult(out_dir=out_dir, manifest=manifest, timings=bar.timings)
