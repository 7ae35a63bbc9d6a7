"""Bad inputs through the CLI, one line per case.

Each case runs ``snn-deploy ARGV`` on fresh copies of the session's inputs (``{data}``,
``{deploy}``, ``{ckpt}``, ``{recipe}``, ``{trained}``; ``{tmp}`` is the case's scratch folder),
after ``damage`` has spoilt one of them, and asserts: exit code 1, one ``error:`` line that
names the file or field (``says``), no traceback and no internal error, the inputs
byte-identical afterwards, no file or directory added anywhere (no partial output, no temp or
lock file) and no new shared-memory segment.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

NO_CUDA = not torch.cuda.is_available()


@dataclass(frozen=True)
class Case:
    id: str
    argv: str
    says: str
    damage: Callable[[dict], None] | None = None
    xfail: str | None = None
    skip: str | None = None


# --- damage ---------------------------------------------------------------------------------------


def binary(key: str, rel: str) -> Callable[[dict], None]:
    def f(p):
        (p[key] / rel).write_bytes(np.random.default_rng(0).bytes(200))

    return f


def text(key: str, rel: str, content: str) -> Callable[[dict], None]:
    def f(p):
        path = p[key] / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(content)

    return f


def manifest(edit: Callable[[dict], None]) -> Callable[[dict], None]:
    def f(p):
        path = p["deploy"] / "manifest.json"
        m = json.loads(path.read_text())
        edit(m)
        path.write_text(json.dumps(m))

    return f


def _set_all(key: str, value):
    def edit(obj):
        if isinstance(obj, dict):
            for k in obj:
                if k == key:
                    obj[k] = value
                else:
                    edit(obj[k])
        elif isinstance(obj, list):
            for v in obj:
                edit(v)

    return edit


def checkpoint(edit: Callable[[dict], None]) -> Callable[[dict], None]:
    def f(p):
        raw = torch.load(p["trained"], map_location="cpu", weights_only=True)
        edit(raw)
        torch.save(raw, p["trained"])

    return f


def _first_weight(raw) -> str:
    return next(k for k, v in raw["state_dict"].items() if v.is_floating_point() and v.ndim > 1)


def _nan(raw):
    raw["state_dict"][_first_weight(raw)].view(-1)[0] = float("nan")


def _misshape(raw):
    k = _first_weight(raw)
    raw["state_dict"][k] = torch.zeros(*(n + 1 for n in raw["state_dict"][k].shape))


def _other_groups(raw):
    opt = raw["train_state"]["optimizer"]
    opt["param_groups"] = opt["param_groups"][:1]


def huge_recipe(p):
    recipe = p["tmp"] / "huge.yaml"
    shutil.copy(p["recipe"], recipe)
    text_ = recipe.read_text().replace("dx: 0.25", "dx: 5.0e-05").replace("dy: 0.25", "dy: 5.0e-05")
    recipe.write_text(text_)


def foreign_dir(p):
    (p["tmp"] / "foreign").mkdir()
    (p["tmp"] / "foreign" / "thesis.tex").write_text("keep me")


def plot_symlink(p):
    (p["tmp"] / "target.png").write_bytes(b"keep")
    (p["tmp"] / "link.png").symlink_to(p["tmp"] / "target.png")


RUN = "run {deploy} --data {data} --frames 1"
TRAIN = "train --recipe {recipe} --data {data}"
RESUME = "train --recipe {recipe} --data {data} -o {trained} --resume --epochs 2"

CASES = [
    # reading: binary files, ids that are paths
    Case("eval-binary-calib", "eval {ckpt} --data {data} --split all", "calib/000000.txt",
         binary("data", "training/calib/000000.txt")),
    Case("run-binary-label", RUN + " -o {tmp}/o", "label_2/000000.txt",
         binary("data", "training/label_2/000000.txt")),
    Case("run-binary-split", RUN + " --split train -o {tmp}/o", "train.txt",
         binary("data", "ImageSets/train.txt")),
    Case("run-split-id-is-a-path", RUN + " --split train -o {tmp}/o", "not a frame id",
         text("data", "ImageSets/train.txt", "../../../d/training/velodyne/000000\n")),
    Case("encode-frame-is-a-path", "encode {data} --frame ../../../d/training/velodyne/000000",
         "not a frame id"),
    Case("encode-binary-recipe", "encode {data} --frame 000000 --recipe {tmp}/bin.yaml",
         "bin.yaml", binary("tmp", "bin.yaml")),
    Case("train-binary-recipe", "train --recipe {tmp}/bin.yaml --data {data} -o {tmp}/m.pt",
         "bin.yaml", binary("tmp", "bin.yaml")),
    Case("verify-binary-sensor-json", "verify {deploy} --data {data}", "sensor.json",
         binary("data", "sensor.json")),
    # options
    Case("compile-device-bogus", "compile {ckpt} -o {tmp}/d --device bogus", "--device"),
    Case("run-device-bogus", RUN + " -o {tmp}/o --device bogus", "--device"),
    Case("verify-device-bogus", "verify {deploy} --data {data} --device bogus", "--device"),
    Case("train-device-bogus", TRAIN + " -o {tmp}/m.pt --device bogus", "--device"),
    Case("compile-device-cuda", "compile {ckpt} -o {tmp}/d --device cuda", "no CUDA device",
         skip=None if NO_CUDA else "a GPU is visible"),
    Case("run-device-cuda", RUN + " -o {tmp}/o --device cuda", "no CUDA device",
         skip=None if NO_CUDA else "a GPU is visible"),
    Case("verify-device-cuda", "verify {deploy} --data {data} --device cuda", "no CUDA device",
         skip=None if NO_CUDA else "a GPU is visible"),
    Case("train-device-cuda", TRAIN + " -o {tmp}/m.pt --device cuda", "no CUDA device",
         skip=None if NO_CUDA else "a GPU is visible"),
    Case("eval-device-cuda", "eval {ckpt} --data {data} --split all --device cuda",
         "no CUDA device", skip=None if NO_CUDA else "a GPU is visible"),
    Case("simulate-seed-negative", "simulate -o {tmp}/s --frames 1 --seed -1", "--seed"),
    Case("simulate-frames-zero", "simulate -o {tmp}/s --frames 0", "--frames"),
    Case("simulate-h-res-huge-scan", "simulate -o {tmp}/s --frames 1 --h-res 0.00001", "GiB"),
    Case("train-recipe-huge-tensors", "train --recipe {tmp}/huge.yaml --data {data} -o {tmp}/m.pt",
         "huge.yaml: one training step needs at least", huge_recipe),
    # output paths: inputs, foreign directories, files
    Case("run-out-is-data-force", RUN + " -o {data} --force", "is the input"),
    Case("run-out-is-data", RUN + " -o {data}", "is the input"),
    Case("run-out-is-deploy-force", RUN + " -o {deploy} --force", "is the input"),
    Case("run-out-inside-data", RUN + " -o {data}/training/out", "lies inside the input"),
    Case("run-out-contains-data", RUN + " -o {data}/.. --force", "contains the input"),
    Case("compile-out-is-data-force", "compile {ckpt} --data {data} -o {data} --force",
         "is the input"),
    Case("compile-out-is-cwd", "compile {ckpt} -o . --force", "current directory"),
    Case("compile-out-is-root", "compile {ckpt} -o / --force", "root directory"),
    Case("compile-out-is-home", "compile {ckpt} -o ~ --force", "home directory"),
    Case("compile-out-foreign-force", "compile {ckpt} -o {tmp}/foreign --force",
         "left alone even with --force", foreign_dir),
    Case("compile-out-existing-deploy", "compile {ckpt} -o {deploy}", "use --force"),
    Case("simulate-out-is-deploy-force", "simulate -o {deploy} --frames 1 --force",
         "holds a deployment"),
    Case("energy-plot-missing-dir", "energy {deploy} --data {data} --plot {tmp}/nodir/x.png",
         "nodir"),
    Case("energy-plot-extension", "energy {deploy} --data {data} --plot {tmp}/x.xyz", ".xyz"),
    Case("energy-plot-symlink", "energy {deploy} --data {data} --plot {tmp}/link.png",
         "symbolic link", plot_symlink),
    Case("energy-out-inside-deploy", "energy {deploy} --data {data} -o {deploy}/t.md",
         "lies inside the input"),
    Case("energy-out-missing-dir", "energy {deploy} --data {data} -o {tmp}/nodir/t.md", "nodir"),
    Case("energy-netx-empty-input", "energy {deploy}/backbone.net --input {tmp}/e.npy", "e.npy",
         text("tmp", "e.npy", "")),
    Case("encode-plot-missing-dir", "encode {data} --frame 000000 --plot {tmp}/nodir/x.png",
         "nodir"),
    Case("baseline-out-missing-dir", "baseline people-rfc --data {data} --out {tmp}/nodir/r.json",
         "nodir"),
    Case("train-out-exists-no-resume", TRAIN + " -o {trained} --epochs 2", "--resume"),
    Case("train-out-is-a-directory", TRAIN + " -o {data}", "directory"),
    # checkpoints that load but do not fit on --resume
    Case("resume-nan-weight", RESUME, "NaN", checkpoint(_nan)),
    Case("resume-missing-key", RESUME, "missing",
         checkpoint(lambda r: r["state_dict"].pop(_first_weight(r)))),
    Case("resume-extra-key", RESUME, "unexpected",
         checkpoint(lambda r: r["state_dict"].__setitem__("extra.weight", torch.zeros(2)))),
    Case("resume-misshapen-key", RESUME, "shape", checkpoint(_misshape)),
    Case("resume-recipe-string", RESUME, "recipe",
         checkpoint(lambda r: r.__setitem__("recipe", "oops"))),
    Case("resume-metrics-list", RESUME, "metrics",
         checkpoint(lambda r: r.__setitem__("metrics", [1, 2]))),
    Case("resume-optimizer-other-groups", RESUME, "optimizer", checkpoint(_other_groups)),
    # the deployment contract (manifest fields, netx files, targets): validated in deploy.py,
    # the netx package and targets.py
    Case("run-manifest-num-scanlines-0", RUN + " -o {tmp}/o", "num_scanlines",
         manifest(_set_all("num_scanlines", 0))),
    Case("run-manifest-recipe-string", RUN + " -o {tmp}/o", "recipe",
         manifest(lambda m: m.__setitem__("recipe", "oops"))),
    Case("run-manifest-host-string", RUN + " -o {tmp}/o", "host",
         manifest(lambda m: m.__setitem__("host", "oops"))),
    Case("run-manifest-hashes-null", RUN + " -o {tmp}/o", "hashes",
         manifest(lambda m: m.__setitem__("hashes", None))),
    Case("run-manifest-layers-null", RUN + " -o {tmp}/o", "layers",
         manifest(lambda m: m.__setitem__("layers", None))),
    Case("run-manifest-input-shape-strings", RUN + " -o {tmp}/o", "input_shape",
         manifest(lambda m: m.__setitem__("input_shape", ["a", "b", "c"]))),
    Case("run-manifest-tap-layer-99", RUN + " -o {tmp}/o", "taps",
         manifest(_set_all("layer", 99))),
    Case("run-manifest-flush-steps-negative", RUN + " -o {tmp}/o", "flush_steps",
         manifest(_set_all("flush_steps", -3))),
    Case("run-manifest-hash-outside-deploy", RUN + " -o {tmp}/o", "inside DEPLOY",
         manifest(lambda m: m["hashes"].__setitem__("../../etc/passwd", "0" * 64))),
    Case("run-manifest-host-file-absolute", RUN + " -o {tmp}/o", "host.file",
         manifest(lambda m: m["host"].__setitem__("file", "/etc/passwd"))),
    Case("compile-target-binary", "compile {ckpt} -o {tmp}/d --target {tmp}/t.yaml", "t.yaml",
         binary("tmp", "t.yaml")),
    Case("compile-target-string-number", "compile {ckpt} -o {tmp}/d --target {tmp}/t.yaml",
         "t.yaml", text("tmp", "t.yaml", "name: t\nkind: neuromorphic\ncore:\n  neurons: many\n"),),
    Case("partition-conv-first-zero-shape", "partition {deploy}/backbone.net --input-shape 0,0,1",
         "input"),
]  # fmt: skip


# --- the check ------------------------------------------------------------------------------------


def _tree(root: Path) -> dict[str, str]:
    """Every path under ``root`` (hidden ones included) -> sha256 of a file, 'dir', 'link' or
    'fifo' (a FIFO is listed, never opened: that would block)."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames:
            out[os.path.relpath(os.path.join(dirpath, name), root)] = "dir"
        for name in filenames:
            path = os.path.join(dirpath, name)
            rel, mode = os.path.relpath(path, root), os.lstat(path).st_mode
            if stat.S_ISLNK(mode):
                out[rel] = "link"
            elif stat.S_ISFIFO(mode):
                out[rel] = "fifo"
            else:
                with open(path, "rb") as fh:
                    out[rel] = hashlib.sha256(fh.read()).hexdigest()
    return out


def _shm() -> set[str]:
    return set(os.listdir("/dev/shm")) if os.path.isdir("/dev/shm") else set()


def case_params(cases):
    """The pytest params of a table of cases: xfail and skip as a case says, and the ``lava``
    marker on a ``verify`` case (the robustness tables share this)."""
    for case in cases:
        marks = []
        if case.xfail:
            marks.append(pytest.mark.xfail(reason=case.xfail, strict=False))
        if case.skip:
            marks.append(pytest.mark.skip(reason=case.skip))
        if case.argv.startswith("verify"):  # verify asks for Lava before it reads anything
            marks.append(pytest.mark.lava)
        yield pytest.param(case, id=case.id, marks=marks)


def copied_inputs(inputs, tmp_path) -> dict:
    """A case's own copy of the shared inputs (a case may damage them), and a scratch folder:
    {"tmp", "data", "deploy", "ckpt", "recipe", "trained"} -> path."""
    root = tmp_path / "in"
    p = {"tmp": tmp_path / "scratch"}
    p["tmp"].mkdir()
    for key in ("data", "deploy"):
        p[key] = root / key
        shutil.copytree(inputs[key], p[key])
    for key in ("ckpt", "recipe", "trained"):
        p[key] = root / inputs[key].name
        shutil.copy(inputs[key], p[key])
    return p


@pytest.mark.parametrize("case", case_params(CASES))
def test_bad_input_is_refused_cleanly(case, inputs, tmp_path, capsys):
    from snn_deploy.cli.main import main

    p = copied_inputs(inputs, tmp_path)
    if case.damage is not None:
        case.damage(p)
    argv = [a.replace("~", str(Path.home())) if a == "~" else a for a in case.argv.split()]
    argv = [a.format(**{k: str(v) for k, v in p.items()}) for a in argv]
    before, shm = _tree(tmp_path), _shm()
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    errors = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    assert "Traceback" not in err
    assert exc.value.code == 1, err[-2000:]
    assert len(errors) == 1, err[-2000:]
    assert "internal error" not in errors[0], errors[0]
    assert case.says in errors[0], errors[0]
    assert _tree(tmp_path) == before  # inputs unchanged, nothing written, no temp or lock file
    assert not {s for s in _shm() - shm if s.startswith("psm_")}
