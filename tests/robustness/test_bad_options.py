"""Options honoured or refused, and the inputs of a netx run, through the CLI, one line per case:
the rows of the robustness table for options a run would not use (refused by name, never
ignored), misleading errors, ``.npz`` and FIFO inputs, ``--activity`` files, output files onto
an input, and files whose values netx cannot build. Each row is checked exactly like a row of
``test_bad_inputs`` (exit 1, one ``error:`` line naming the file, layer or option, no traceback,
nothing written, every input unchanged)."""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable

import h5py
import numpy as np
import pytest

from . import test_bad_inputs as table
from .test_bad_inputs import Case, text
from .test_bad_values import NET, dataset, netx, target

ENERGY = "energy {deploy} --data {data} --frames 1"
ENERGY_NET = "energy " + NET + " --input {tmp}/in.npy --steps 2"
ACTIVITY = "energy " + NET + " --activity {tmp}/a.json"
EMULATE = "emulate " + NET + " --input {tmp}/in.npy -o {tmp}/t.npz"
VERIFY_NET = "verify " + NET + " --input {tmp}/in.npy"
RUN = "run {deploy} --data {data} -o {tmp}/o"
TGT = "partition " + NET + " --target {tmp}/t.yaml"
W0 = "layer/0/weight"


# --- damage ---------------------------------------------------------------------------------------


def npz(*keys: str) -> Callable[[dict], None]:
    """An input .npz of the deployment's input shape, holding one array per key."""

    def f(p):
        netx(lambda fh: None)(p)
        x = np.load(p["tmp"] / "in.npy")
        np.savez(p["tmp"] / "in.npz", **{k: x for k in keys})

    return f


def fifo(name: str) -> Callable[[dict], None]:
    def f(p):
        os.mkfifo(p["tmp"] / name)

    return f


def wrong_input(p):
    """An input array of 3 channels for the deployment's 1-channel backbone."""
    shape = json.loads((p["deploy"] / "manifest.json").read_text())["input_shape"]
    np.save(p["tmp"] / "in.npy", np.zeros((shape[0] + 1, shape[1], 3, 2), np.int64))


def activity(doc, name: str = "a.json") -> Callable[[dict], None]:
    return text("tmp", name, doc if isinstance(doc, str) else json.dumps(doc))


def rehashed(edit: Callable[[h5py.File], None]) -> Callable[[dict], None]:
    """Edit backbone.net and record its new hash in the manifest, so the deployment still opens
    and the edit reaches the reader (a manifest whose hash is stale is refused before)."""

    def f(p):
        path = p["deploy"] / "backbone.net"
        with h5py.File(path, "r+") as fh:
            edit(fh)
        manifest = p["deploy"] / "manifest.json"
        doc = json.loads(manifest.read_text())
        doc["hashes"]["backbone.net"] = hashlib.sha256(path.read_bytes()).hexdigest()
        manifest.write_text(json.dumps(doc, indent=2))

    return f


def _weight_5d(w):
    return np.repeat(np.asarray(w)[..., None], 2, axis=-1)  # a trailing axis of 2: not netx's


def _neuron_type(name: bytes):
    return dataset("layer/0/neuron/type", lambda v: name)


CASES = [
    # options a run does not use: refused by name, never silently ignored
    Case("energy-deploy-input", ENERGY + " --input {tmp}/in.npy",
         "--input is for a netx file, not a DEPLOY directory", netx(lambda fh: None)),
    Case("energy-deploy-reset-interval", ENERGY + " --reset-interval 4",
         "--reset-interval is for a netx file", None),
    Case("energy-net-data", ENERGY_NET + " --data {data}", "--data is for a DEPLOY directory",
         netx(lambda fh: None)),
    Case("energy-net-frames-split", ENERGY_NET + " --frames 2 --split val",
         "--frames, --split are for a DEPLOY directory", netx(lambda fh: None)),
    Case("energy-net-baseline", ENERGY_NET + " --baseline", "--baseline is for a DEPLOY",
         netx(lambda fh: None)),
    Case("energy-activity-reset", "energy " + NET + " --activity 0.1 --reset-interval 4",
         "--reset-interval is for a run on --input"),
    Case("energy-frames-beyond-the-tree", "energy {deploy} --data {data} --frames 9",
         "--frames 9: split 'all' of"),
    Case("run-frames-beyond-the-tree", RUN + " --frames 9", "--frames 9: split 'all' of"),
    Case("eval-frames-beyond-the-tree", "eval {deploy} --data {data} --split all --frames 9",
         "--frames 9: split 'all' of"),
    Case("verify-frames-beyond-the-tree", "verify {deploy} --data {data} --frames 9",
         "--frames 9: split 'all' of"),
    Case("verify-deploy-input", "verify {deploy} --input {tmp}/in.npy",
         "--input is for a netx file", netx(lambda fh: None)),
    # errors that say what was meant
    Case("energy-not-a-deploy", "energy {tmp} --data {data}", "not a DEPLOY directory"),
    Case("partition-deploy-dir", "partition {deploy}",
         "is a DEPLOY directory; partition takes a netx file: give"),
    Case("compile-packaged-name-typo", "compile egde -o {tmp}/d",
         "the packaged checkpoints are 'default', 'edge'"),
    Case("eval-split-test-without-testing", "eval {deploy} --data {data} --split test",
         "which this tree does not have; its splits: all"),
    Case("emulate-deploy-wrong-shape", EMULATE, "layer0 (conv) takes input spikes of shape (",
         wrong_input),
    # .npz and FIFO inputs: read, or refused by name; never an internal error or a hang
    Case("emulate-npz-two-arrays", EMULATE.replace("in.npy", "in.npz"),
         "must hold exactly one array, this one holds 2 ('a', 'b')", npz("a", "b")),
    Case("energy-net-npz-two-arrays", ENERGY_NET.replace("in.npy", "in.npz"),
         "must hold exactly one array", npz("a", "b")),
    Case("verify-net-npz-two-arrays", VERIFY_NET.replace("in.npy", "in.npz"),
         "must hold exactly one array", npz("a", "b")),
    Case("emulate-fifo-input", EMULATE, "in.npy: is a FIFO", fifo("in.npy")),
    Case("energy-net-fifo-input", ENERGY_NET, "in.npy: is a FIFO", fifo("in.npy")),
    Case("verify-net-fifo-input", VERIFY_NET, "in.npy: is a FIFO", fifo("in.npy")),
    # --activity files: one key scheme, every missing entry at once, no RecursionError
    Case("energy-activity-missing-layers", ACTIVITY, "no activity for 2 of 3 entries: input, "
         "layer1", activity({"layer0": 0.1})),
    Case("energy-activity-nested-deep", ACTIVITY, "a.json: JSON nested too deep",
         activity("[" * 100_000 + "]" * 100_000)),
    Case("energy-activity-out-onto-it", ACTIVITY + " -o {tmp}/a.json",
         "a.json: the -o is the input", activity({"input": 0.1, "0": 0.1, "1": 0.1})),
    Case("energy-activity-plot-onto-it", "energy " + NET + " --activity {tmp}/a.png --plot "
         "{tmp}/a.png", "a.png: the --plot is the input",
         activity({"input": 0.1, "0": 0.1, "1": 0.1}, "a.png")),
    # files netx cannot build: refused, never a masked crash or a table
    Case("partition-target-sources-list", TGT, "'sources' must be a mapping of name: citation, "
         "found a list", target("sources: [a, b]")),
    Case("partition-target-sources-string", TGT, "'sources' must be a mapping",
         target("sources: x")),
    Case("partition-netx-weight-5d", "partition " + NET, "layer/0: conv weight must be (out, in, "
         "ky, kx)", netx(dataset(W0, _weight_5d))),
    Case("run-netx-weight-5d", RUN, "layer/0: conv weight must be (out, in, ky, kx)",
         rehashed(dataset(W0, _weight_5d))),
    Case("partition-netx-unknown-neuron", "partition " + NET, "layer/0: neuron type 'NOSUCH' is "
         "not one netx builds", netx(_neuron_type(b"NOSUCH"))),
]  # fmt: skip


@pytest.mark.parametrize("case", table.case_params(CASES))
def test_bad_option_is_refused_cleanly(case, inputs, tmp_path, capsys):
    table.test_bad_input_is_refused_cleanly(case, inputs, tmp_path, capsys)
