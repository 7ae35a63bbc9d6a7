"""Rows of the bad-input table (``test_bad_inputs``) for a deployment whose files do not state
one build: the manifest is the compiler's statement of what it built, so each field is checked
against what the files and the schedule allow (a legal change, a larger ``top_k``, stands); the
manifest's JSON is read with bounds; and ``compile``'s checkpoint with an impossible BatchNorm.
Each must be refused by the same check (exit 1, one ``error:`` line naming the file and field,
nothing written, inputs unchanged)."""

from __future__ import annotations

import hashlib
import json

import h5py
import pytest

from robustness import test_bad_inputs as table
from robustness.test_bad_inputs import Case, checkpoint, manifest

EVAL = "eval {deploy} --data {data} --split all --frames 1"
RUN = "run {deploy} --data {data} --frames 1 --repeats 1 -o {tmp}/o"


def _backbone(edit):
    """``edit`` the deployment's ``backbone.net``, and record its new sha256 in the manifest (a
    deliberate change, not damage the hash check finds)."""

    def f(p):
        net = p["deploy"] / "backbone.net"
        with h5py.File(net, "r+") as fh:
            edit(fh)
        path = p["deploy"] / "manifest.json"
        m = json.loads(path.read_text())
        m["hashes"]["backbone.net"] = hashlib.sha256(net.read_bytes()).hexdigest()
        path.write_text(json.dumps(m))

    return f


def _neuron_type(name: bytes):
    def edit(fh):
        del fh["layer/1/neuron/type"]
        fh["layer/1/neuron/type"] = name

    return edit


def _raw_manifest(edit):
    def f(p):
        path = p["deploy"] / "manifest.json"
        path.write_text(edit(path.read_text()))

    return f


def _nested(text: str) -> str:
    return text.replace('"versions":', '"deep": ' + "[" * 100_000 + "]" * 100_000 + ', "versions":')


def _long_number(text: str) -> str:
    key = '"finetune_epochs": 0'
    assert key in text
    return text.replace(key, '"finetune_epochs": ' + "1" * 5001)


def _schedule(key: str, value):
    return manifest(lambda m: m["schedule"].__setitem__(key, value))


def _negative_variance(raw):
    name = next(k for k in raw["state_dict"] if k.endswith("bn.running_var"))
    raw["state_dict"][name][0] = -1.0


CASES = [
    Case("run-backbone-sigma-delta", RUN, "layer 1 has SDNN neurons, manifest.json says CUBA",
         _backbone(_neuron_type(b"SDNN"))),
    Case("eval-backbone-threshold-changed", EVAL, "layer 0 has vth 7, manifest.json says",
         _backbone(lambda fh: fh["layer/0/neuron/vThMant"].__setitem__((), 7))),
    Case("eval-manifest-classes-shorter-than-head", EVAL,
         "heatmap has 2 class channels, the deployment's recipe.model.classes",
         manifest(lambda m: m["recipe"]["model"].__setitem__("classes", ["Car"]))),
    Case("eval-manifest-nested-100000-deep", EVAL, "manifest.json: JSON nested too deeply",
         _raw_manifest(_nested)),
    Case("eval-manifest-5001-digit-number", EVAL, "manifest.json: a number of 5001 digits",
         _raw_manifest(_long_number)),
    Case("eval-manifest-input-message-bits-0", EVAL,
         "input_message_bits is 0, but layers[0] receives 8-bit messages",
         manifest(lambda m: m.__setitem__("input_message_bits", 0))),
    Case("run-manifest-input-message-bits-0-everywhere", RUN,
         "input_message_bits 0 gives binary spikes, but input_quantisation.clip is 255",
         manifest(lambda m: (m.__setitem__("input_message_bits", 0),
                             m["layers"][0].__setitem__("num_message_bits", 0)))),
    Case("eval-manifest-reset-offset-0", EVAL, "schedule.reset_offset is 0; the schedule of",
         _schedule("reset_offset", 0)),
    Case("run-manifest-reset-offset-past-interval", RUN, "schedule.reset_offset is 11",
         _schedule("reset_offset", 11)),
    Case("run-manifest-reset-interval-changed", RUN, "schedule.reset_interval is 20",
         _schedule("reset_interval", 20)),
    Case("compile-bn-negative-variance", "compile {trained} -o {tmp}/d",
         "bn.running_var has 1 negative entries", checkpoint(_negative_variance)),
]  # fmt: skip


@pytest.mark.parametrize("case", [pytest.param(c, id=c.id) for c in CASES])
def test_bad_deployment_is_refused_cleanly(case, inputs, tmp_path, capsys):
    table.test_bad_input_is_refused_cleanly(case, inputs, tmp_path, capsys)


def test_a_legal_change_to_the_manifest_stands(inputs, tmp_path):
    """The checks hold the manifest to the files, not to its bytes: a larger ``top_k`` is the
    user's to choose."""
    from snn_deploy.deploy import load_deployment

    p = table.copied_inputs(inputs, tmp_path)
    manifest(lambda m: m["recipe"]["model"]["head"].__setitem__("top_k", 500))(p)
    assert load_deployment(p["deploy"]).recipe.model.head.top_k == 500
