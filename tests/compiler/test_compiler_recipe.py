"""``snn-deploy compile CKPT --recipe R``: a trained checkpoint compiled for another recipe's
range (the same network, another grid), refused by name where the networks differ."""

from __future__ import annotations

import copy
import json

import h5py
import numpy as np
import pytest
import yaml
from cli_runner import cli
from compiler_fixtures import TINY_RECIPE

from snn_deploy.fsutil import sha256_file


def run(capsys, *args):
    return cli(args, capsys)


def _recipe(tmp_path, name="wide.yaml", **changes):
    """TINY_RECIPE on a wider range (x 0-2.4 m, y -1..1 m: 24 x 20 cells), with ``changes``
    (dotted paths) on top."""
    r = copy.deepcopy(TINY_RECIPE)
    r["name"] = "compiler-wide"
    r["encoding"]["grid"]["x_range"] = [0.0, 2.4]
    r["encoding"]["grid"]["y_range"] = [-1.0, 1.0]
    r["model"]["head"]["top_k"] = 7  # a decoder setting: it may differ
    for dotted, value in changes.items():
        node = r
        *parents, last = dotted.split(".")
        for p in parents:
            node = node[p]
        node[last] = value
    path = tmp_path / name
    path.write_text(yaml.safe_dump(r))
    return path


def _weights(deploy):
    with h5py.File(deploy / "backbone.net") as f:
        return [np.asarray(f[f"layer/{i}/weight"]) for i in range(len(f["layer"]))]


def test_compiled_for_another_range(tiny_checkpoint, tiny_deploy, tmp_path, capsys):
    recipe = _recipe(tmp_path)
    out = tmp_path / "wide"
    code, stdout, _ = run(capsys, "compile", str(tiny_checkpoint), "--recipe", str(recipe),
                          "-o", str(out), "--quiet")  # fmt: skip
    assert code == 0, stdout
    assert f"weights trained on recipe compiler-tiny, compiled for the range of {recipe}" in stdout
    m = json.loads((out / "manifest.json").read_text())
    assert m["checkpoint"] == {
        "name": tiny_checkpoint.name,
        "sha256": sha256_file(tiny_checkpoint),
        "recipe_file": {"path": str(recipe), "sha256": sha256_file(recipe),
                        "trained_recipe": "compiler-tiny"},
    }  # fmt: skip
    assert m["recipe"]["name"] == "compiler-wide" and m["recipe"]["model"]["head"]["top_k"] == 7
    assert m["input_shape"] == [24, 20, 1]
    assert m["layers"][0]["out_shape"][:2] == [12, 10]  # netx (x, y, f): stride 2
    # the same integer network: every layer's weights are the checkpoint's own compile's
    for a, b in zip(_weights(out), _weights(tiny_deploy), strict=True):
        assert np.array_equal(a, b)
    own = json.loads((tiny_deploy / "manifest.json").read_text())
    assert "recipe_file" not in own["checkpoint"]  # its own recipe: nothing more is written
    for a, b in zip(m["layers"], own["layers"], strict=True):
        assert (a["vth"], a["du"], a["dv"]) == (b["vth"], b["du"], b["dv"])
    # the deployment opens and runs like any other
    from snn_deploy.deploy import load_deployment

    dep = load_deployment(out)
    assert dep.manifest.checkpoint.recipe_file.trained_recipe == "compiler-tiny"
    x = np.zeros((*dep.input_shape, dep.schedule.num_steps), dtype=np.int64)
    x[3, 4, 0, 0] = 5
    dep.emulator("cpu", "sparse").run(dep.schedule.num_steps, input_spikes=x)


@pytest.mark.parametrize(
    "changes, named",
    [
        ({"model.channels": 16}, "model.channels"),
        ({"model.num_blocks": 4, "model.channels": 8}, "model.num_blocks"),
        ({"model.classes": ["Car", "Pedestrian"]}, "model.classes"),
        ({"model.head.channels": 16}, "model.head.channels"),
        ({"encoding.dz": 0.1}, "encoding.dz"),
        ({"encoding.grid.dx": 0.2}, "encoding.grid.dx"),
        ({"encoding.encoding": "combined"}, "encoding.encoding"),
    ],
)
def test_another_network_is_refused_by_name(tiny_checkpoint, tmp_path, capsys, changes, named):
    recipe = _recipe(tmp_path, **changes)
    out = tmp_path / "refused"
    code, _, err = run(capsys, "compile", str(tiny_checkpoint), "--recipe", str(recipe),
                       "-o", str(out), "--quiet")  # fmt: skip
    assert code == 1
    assert "not the checkpoint's network, its weights do not carry over" in err
    assert named in err and str(recipe) in err
    assert not out.exists()


def test_a_bad_recipe_file_is_one_error(tiny_checkpoint, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("model: {chanels: 8}\n")
    code, _, err = run(capsys, "compile", str(tiny_checkpoint), "--recipe", str(bad),
                       "-o", str(tmp_path / "d"), "--quiet")  # fmt: skip
    assert code == 1 and "model.chanels" in err
    code, _, err = run(capsys, "compile", str(tiny_checkpoint), "--recipe",
                       str(tmp_path / "none.yaml"), "-o", str(tmp_path / "d"))  # fmt: skip
    assert code == 1 and "none.yaml" in err
    assert not (tmp_path / "d").exists()
