"""Bad values through the CLI, one line per case: the rows of the robustness table for numbers
checked where they enter (netx files, target files, the manifest's recipe, ``sensor.json``,
numeric options). Each row is checked exactly like a row of ``test_bad_inputs`` (exit 1, one
``error:`` line naming the file, layer or field, no traceback, nothing written)."""

from __future__ import annotations

import json
from collections.abc import Callable

import h5py
import numpy as np
import pytest

from . import test_bad_inputs as table
from .test_bad_inputs import Case, manifest, text

NET = "{deploy}/backbone.net"
PARTITION = "partition " + NET
ENERGY_NET = "energy " + NET + " --input {tmp}/in.npy --steps 2"
EVAL = "eval {deploy} --data {data} --split all --frames 1"
RUN = "run {deploy} --data {data} --frames 1 -o {tmp}/o"


# --- damage ---------------------------------------------------------------------------------------


def netx(edit: Callable[[h5py.File], None]) -> Callable[[dict], None]:
    """Edit the deployment's backbone.net in place, and give the energy rows an input."""

    def f(p):
        with h5py.File(p["deploy"] / "backbone.net", "r+") as fh:
            edit(fh)
        shape = json.loads((p["deploy"] / "manifest.json").read_text())["input_shape"]
        np.save(p["tmp"] / "in.npy", np.zeros((*shape, 2), np.int64))  # (x, y, c, T) spikes

    return f


def dataset(key: str, value) -> Callable[[h5py.File], None]:
    """Replace ``key`` by ``value(old)`` (or set its first element to ``value``)."""

    def edit(fh):
        old = fh[key][()]
        new = value(old) if callable(value) else _first(old, value)
        del fh[key]
        fh[key] = new

    return edit


def _first(old, value):
    a = np.array(old, dtype=np.float64)
    a.flat[0] = value
    return a


def _object_weight(w):
    return np.array([b"1"] * w.size, dtype=object).reshape(w.shape)


def _link_loop(fh):
    del fh["layer/0/weight"]
    fh["layer/0/weight"] = h5py.SoftLink("/layer/0/weight")


def _flip_weight_bytes(p):
    """XOR the stored bytes of layer 0's first weight, on disk, the way a bad disk would."""
    path = p["deploy"] / "backbone.net"
    with h5py.File(path, "r") as fh:
        offset = fh["layer/0/weight"].id.get_offset()
    raw = bytearray(path.read_bytes())
    for i in range(offset, offset + 4):
        raw[i] ^= 0xFF
    path.write_bytes(bytes(raw))


def truncate(key: str, rel: str) -> Callable[[dict], None]:
    def f(p):
        path = p[key] / rel
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])

    return f


def target(body: str) -> Callable[[dict], None]:
    return text("tmp", "t.yaml", f"name: t\nbase: kapoho-point\n{body}\n")


def sensor(edit: Callable[[dict], None]) -> Callable[[dict], None]:
    def f(p):
        path = p["data"] / "sensor.json"
        meta = json.loads(path.read_text())
        edit(meta)
        path.write_text(json.dumps(meta))

    return f


def _set(*keys_and_value):
    *keys, value = keys_and_value

    def edit(doc):
        for k in keys[:-1]:
            doc = doc[k]
        doc[keys[-1]] = value

    return edit


def _del(*keys):
    def edit(doc):
        for k in keys[:-1]:
            doc = doc[k]
        del doc[keys[-1]]

    return edit


W0 = "layer/0/weight"
N0 = "layer/0/neuron"
TGT = PARTITION + " --target {tmp}/t.yaml"

CASES = [
    # netx files: every number of a layer, where it enters
    Case("partition-netx-nan-weight", PARTITION, "layer/0: 'weight' holds 1 NaN",
         netx(dataset(W0, float("nan")))),
    Case("energy-netx-nan-weight", ENERGY_NET, "layer/0: 'weight' holds 1 NaN",
         netx(dataset(W0, float("nan")))),
    Case("partition-netx-inf-weight", PARTITION, "'weight' holds 1 NaN or infinite",
         netx(dataset(W0, float("inf")))),
    Case("partition-netx-fractional-weight", PARTITION, "'weight' must hold integers",
         netx(dataset(W0, 0.5))),
    Case("partition-netx-huge-weight", PARTITION, "'weight' must be in [-2147483648",
         netx(dataset(W0, 1e30))),
    Case("partition-netx-object-weight", PARTITION, "'weight' must be numeric, found object",
         netx(dataset(W0, _object_weight))),
    Case("partition-netx-9-bit-weight", PARTITION, "beyond the target's 8-bit weights",
         netx(dataset(W0, 300.0))),
    Case("energy-netx-9-bit-weight", ENERGY_NET, "beyond the target's 8-bit weights",
         netx(dataset(W0, -258.0))),
    Case("partition-netx-vth-nan", PARTITION, "neuron: 'vThMant' holds 1 NaN",
         netx(dataset(f"{N0}/vThMant", lambda v: np.float64("nan")))),
    Case("partition-netx-vth-negative", PARTITION, "neuron: 'vThMant' must be in [0,",
         netx(dataset(f"{N0}/vThMant", lambda v: np.int64(-5)))),
    Case("partition-netx-message-bits-99", PARTITION, "'messageBits' must be in [0, 24], found 99",
         netx(lambda fh: fh[N0].create_dataset("messageBits", data=99))),
    Case("energy-netx-message-bits-negative", ENERGY_NET, "'messageBits' must be in [0, 24]",
         netx(lambda fh: fh[N0].create_dataset("messageBits", data=-1))),
    Case("partition-netx-idecay-5000", PARTITION, "'iDecay' must be in [0, 4096]",
         netx(dataset(f"{N0}/iDecay", lambda v: np.int64(5000)))),
    Case("partition-netx-padding-negative", PARTITION, "'padding' must be in [0,",
         netx(dataset("layer/0/padding", lambda v: np.array([-1, -1])))),
    Case("partition-netx-shape-negative", PARTITION, "'shape' must be in [1,",
         netx(dataset("layer/1/shape", lambda v: -np.asarray(v)))),
    Case("partition-netx-soft-link-loop", PARTITION, "backbone.net: damaged netx file",
         netx(_link_loop)),
    Case("partition-netx-flipped-bytes", PARTITION, "backbone.net: layer/0: 'weight'",
         _flip_weight_bytes),
    Case("energy-netx-steps-need-too-much-memory", ENERGY_NET.replace("2", "1000000000"),
         "GiB, this machine has", netx(lambda fh: None)),
    Case("partition-input-shape-huge", PARTITION + " --input-shape 99999999999,1,1",
         "input shape must be positive (at most 2147483647)"),
    # target files: every number finite, positive where it must be, within the chip's bits
    Case("partition-target-time-inf", TGT, "cost.time_synop_ns': inf is not a finite",
         target("cost: {time_synop_ns: .inf}")),
    Case("energy-target-time-inf", "energy {deploy} --data {data} --frames 1 --target {tmp}/t.yaml",
         "t.yaml: field 'cost.time_synop_ns'", target("cost: {time_synop_ns: .inf}")),
    Case("partition-target-energy-nan", TGT, "cost.energy_synop_pj': nan",
         target("cost: {energy_synop_pj: .nan}")),
    Case("partition-target-barrier-zero", TGT, "cost.time_barrier_us': Input should be greater",
         target("cost: {time_barrier_us: 0}")),
    Case("partition-target-link-rate-zero", TGT, "cost.chip_link_bytes_per_s'",
         target("cost: {chip_link_bytes_per_s: 0}")),
    Case("partition-target-calibration-zero", TGT, "cost.energy_calibration'",
         target("cost: {energy_calibration: 0}")),
    Case("partition-target-usable-cores-zero", TGT, "chip.usable_neuro_cores'",
         target("chip: {usable_neuro_cores: 0}")),
    Case("partition-target-chips-bool", TGT, "board.chips': must be a number",
         target("board: {chips: true}")),
    Case("partition-target-weight-bits-0", TGT, "bits.weight'", target("bits: {weight: 0}")),
    Case("partition-target-weight-bits-16", TGT, "bits.weight': Input should be less than",
         target("bits: {weight: 16}")),
    Case("partition-target-u-bits-3", TGT, "bits.u'", target("bits: {u: 3}")),
    Case("partition-target-mesh-zero", TGT, "chip.mesh'", target("chip: {mesh: [0, 0]}")),
    Case("partition-target-mesh-too-small", TGT, "holds fewer than 128 cores",
         target("chip: {mesh: [2, 2]}")),
    Case("partition-target-anchor-nan", TGT, "anchors.pilotnet_lif_cores': nan",
         target("anchors: {pilotnet_lif_cores: .nan}")),
    Case("compile-target-weight-bits-16", "compile {ckpt} -o {tmp}/d --target {tmp}/t.yaml",
         "bits.weight'", target("bits: {weight: 16}")),
    # the manifest: a typed recipe, stored whole; sizes bounded
    Case("eval-manifest-recipe-grid-deleted", EVAL, "encoding.grid is missing",
         manifest(_del("recipe", "encoding", "grid"))),
    Case("eval-manifest-recipe-grid-null", EVAL, "recipe.encoding.grid",
         manifest(_set("recipe", "encoding", "grid", None))),
    Case("eval-manifest-recipe-dz-negative", EVAL, "recipe.encoding.dz",
         manifest(_set("recipe", "encoding", "dz", -0.5))),
    Case("eval-manifest-recipe-top-k-deleted", EVAL, "model.head.top_k is missing",
         manifest(_del("recipe", "model", "head", "top_k"))),
    Case("eval-manifest-recipe-classes-null", EVAL, "recipe.model.classes",
         manifest(_set("recipe", "model", "classes", None))),
    Case("run-manifest-recipe-num-blocks-huge", RUN, "recipe.model.num_blocks",
         manifest(_set("recipe", "model", "num_blocks", 1e15))),
    Case("run-manifest-recipe-lr-inf", RUN, "train.lr is inf, not finite",
         manifest(_set("recipe", "train", "lr", float("inf")))),
    Case("run-manifest-recipe-other-grid", RUN, "is not the recipe's grid",
         manifest(_set("recipe", "encoding", "grid", "dx", 0.5))),
    Case("run-manifest-recipe-other-scanlines", RUN, "is not the recipe's",
         manifest(_set("recipe", "encoding", "dz", 0.25))),
    Case("run-manifest-saturation-bogus", RUN, "layers.0.saturation.binding",
         manifest(_set("layers", 0, "saturation", "binding", "x"))),
    Case("run-manifest-input-max-nan", RUN, "layers.0.input_max",
         manifest(_set("layers", 0, "input_max", float("nan")))),
    # sensor.json types
    Case("eval-sensor-scanlines-float", EVAL, "sensor.json: 'num_scanlines' must be an integer",
         sensor(_set("num_scanlines", 100.0))),
    Case("eval-sensor-scanlines-bool", EVAL, "sensor.json: 'num_scanlines' must be an integer",
         sensor(_set("num_scanlines", True))),
    Case("eval-sensor-scan-period-inf", EVAL, "'scan_period_s' must be a finite number",
         sensor(_set("scan_period_s", float("inf")))),
    Case("eval-sensor-fov-inverted", EVAL, "'v_fov_deg' must be [low, high]",
         sensor(_set("v_fov_deg", [4.0, -24.0]))),
    Case("eval-sensor-emission-order", EVAL, "'emission_order' is not an order",
         sensor(lambda m: m.__setitem__("emission_order", [0] * len(m["emission_order"])))),
    Case("eval-scanline-npz-truncated", EVAL, "scanline/000000.npz: cannot read scanline file",
         truncate("data", "training/scanline/000000.npz")),
    # numeric options: finite and within the range --help states
    Case("simulate-mount-height-nan", "simulate -o {tmp}/s --frames 1 --mount-height nan",
         "'--mount-height': 'nan' is not a finite number"),
    Case("simulate-mount-height-inf", "simulate -o {tmp}/s --frames 1 --mount-height inf",
         "'--mount-height'"),
    Case("simulate-mount-height-huge", "simulate -o {tmp}/s --frames 1 --mount-height 1e30",
         "'--mount-height': 1e+30 is not in the range 0<x<=100"),
    Case("simulate-v-fov-nan", "simulate -o {tmp}/s --frames 1 --v-fov nan 3", "'--v-fov'"),
    Case("run-frames-huge", "run {deploy} --data {data} --frames 99999999999999999999 -o {tmp}/o",
         "'--frames': 99999999999999999999 is not in the range"),
    Case("energy-steps-zero", ENERGY_NET.replace("2", "0"), "'--steps': 0 is not in the range",
         netx(lambda fh: None)),
    Case("baseline-seed-negative", "baseline people-rfc --data {data} --seed -1", "'--seed'"),
    Case("eval-score-threshold-nan", EVAL + " --score-threshold nan", "'--score-threshold'"),
    Case("run-score-threshold-nan", RUN + " --score-threshold nan", "'--score-threshold'"),
    Case("compile-input-message-bits-0", "compile {ckpt} -o {tmp}/d --input-message-bits 0",
         "'--input-message-bits'"),
    Case("energy-input-message-bits-99",
         "energy {deploy}/backbone.net --input {tmp}/in.npy --input-message-bits 99",
         "'--input-message-bits'", netx(lambda fh: None)),
    Case("train-threads-huge",
         "train --recipe {recipe} --data {data} -o {tmp}/m.pt --threads 99999999999",
         "'--threads'"),
]  # fmt: skip


@pytest.mark.parametrize("case", table.case_params(CASES))
def test_bad_value_is_refused_cleanly(case, inputs, tmp_path, capsys):
    table.test_bad_input_is_refused_cleanly(case, inputs, tmp_path, capsys)
