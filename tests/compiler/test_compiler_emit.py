"""Pass 6: the DEPLOY directory (netx, ONNX, NIR, manifest, report), determinism, atomicity."""

import json
import shutil

import h5py
import numpy as np
import pytest
import torch

from snn_deploy.compiler.pipeline import CompileOptions, compile_checkpoint
from snn_deploy.deploy import load_deployment
from snn_deploy.errors import UserError

QUIET = CompileOptions(progress=False)


def test_deploy_files_and_manifest(tiny_deploy):
    for name in ("backbone.net", "host.onnx", "manifest.json", "report.md", "backbone.nir"):
        assert (tiny_deploy / name).is_file()
    man = json.loads((tiny_deploy / "manifest.json").read_text())
    assert man["format"] == "snn-deploy.deployment" and man["format_version"] == 1
    assert man["input_shape"] == [16, 12, 1] and man["input_message_bits"] == 8
    assert man["input_quantisation"]["clip"] == 255
    assert [t["layer"] for t in man["taps"]] == [3, 4]
    assert man["taps"][0]["shape"] == [4, 3, 8] and man["taps"][0]["torch_shape"] == [8, 4, 3]
    assert [t["stride"] for t in man["taps"]] == [4, 8]
    sch = man["schedule"]
    assert sch["num_scanlines"] == 6 and sch["steps_per_scanline"] == 1
    assert sch["num_steps"] == 6 + sch["flush_steps"] == sch["reset_interval"]
    assert sch["tap_windows"] == [[4, 10], [5, 11]]
    assert [t["delay"] for t in man["taps"]] == [4, 5]
    assert man["host"]["inputs"][0]["shape"] == ["batch", 8, 4, 3]
    assert man["core_map"]["total_cores"] == sum(l["cores"] for l in man["layers"])
    assert set(man["hashes"]) == {"backbone.net", "host.onnx", "report.md", "backbone.nir"}
    assert man["recipe"]["model"]["num_blocks"] == 5
    assert man["checkpoint"]["name"] == "tiny.pt"


def test_netx_file_has_even_integer_weights(tiny_deploy):
    with h5py.File(tiny_deploy / "backbone.net") as f:
        layers = f["layer"]
        assert sorted(layers, key=int) == ["0", "1", "2", "3", "4"]
        for k in layers:
            w = layers[k]["weight"][()].astype(np.float64)
            assert np.all(w == np.round(w)) and np.all(np.mod(w, 2) == 0)
            assert w.min() >= -256 and w.max() <= 254
            assert int(layers[k]["neuron/iDecay"][()]) == 4096


@pytest.mark.lava
def test_lava_loads_the_netx_file(tiny_deploy):
    from lava.lib.dl import netx

    dep = load_deployment(tiny_deploy)
    net = netx.hdf5.Network(**dep.netx_network_kwargs())
    assert len(net) == 5
    assert tuple(net.layers[0].inp.shape) == (16, 12, 1)
    assert tuple(net.layers[3].out.shape) == tuple(dep.taps[0].shape)


def test_netx_weights_are_the_ir_weights_in_lava_order(tiny_deploy):
    """netx's own transform of the stored kernel, applied to our file, gives the IR's weights."""
    from compiler_fixtures import compile_graph

    g = compile_graph(stage="quantised")
    with h5py.File(tiny_deploy / "backbone.net") as f:
        stored = f["layer/1/weight"][()]
    lava_w = stored[:, :, ::-1, ::-1].transpose(0, 3, 2, 1)  # netx: (out, kx, ky, in), flipped
    ours = g.layers[1].weight  # (out, in, kX, kY)
    assert np.array_equal(lava_w[:, ::-1, ::-1, :].transpose(0, 3, 1, 2), ours)


def test_two_compiles_are_byte_identical(tiny_checkpoint, tiny_deploy, tmp_path):
    other = tmp_path / "again"
    compile_checkpoint(str(tiny_checkpoint), other, CompileOptions(emit_nir=True, progress=False))
    for name in ("backbone.net", "manifest.json", "host.onnx", "report.md"):
        assert (other / name).read_bytes() == (tiny_deploy / name).read_bytes(), name


def test_existing_deploy_is_refused_without_force(tiny_checkpoint, tmp_path):
    force = CompileOptions(force=True, progress=False)
    out = tmp_path / "d"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    for options in (QUIET, force):  # not a deployment: left alone even with --force
        with pytest.raises(UserError, match="left alone even with --force"):
            compile_checkpoint(str(tiny_checkpoint), out, options)
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    (out / "keep.txt").unlink()
    compile_checkpoint(str(tiny_checkpoint), out, QUIET)  # an empty directory is claimed
    (out / "report.md").write_text("edited")
    with pytest.raises(UserError, match="use --force to replace it"):
        compile_checkpoint(str(tiny_checkpoint), out, QUIET)
    compile_checkpoint(str(tiny_checkpoint), out, force)  # an earlier deployment is replaced
    assert (out / "report.md").read_text() != "edited" and (out / "manifest.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]


def test_failed_compile_leaves_nothing(tiny_checkpoint, tmp_path, monkeypatch):
    import snn_deploy.compiler.emit.onnx as onnx_emit

    def broken(*args, **kwargs):
        raise RuntimeError("export failed")

    monkeypatch.setattr(onnx_emit, "export_host", broken)
    with pytest.raises(RuntimeError, match="export failed"):
        compile_checkpoint(str(tiny_checkpoint), tmp_path / "d", QUIET)
    assert list(tmp_path.iterdir()) == []


def test_unknown_target_writes_nothing(tiny_checkpoint, tmp_path):
    with pytest.raises(UserError, match="unknown target 'loihi9'"):
        compile_checkpoint(str(tiny_checkpoint), tmp_path / "d", CompileOptions(target="loihi9"))
    assert list(tmp_path.iterdir()) == []


def test_onnx_host_agrees_with_torch(tiny_checkpoint, tiny_deploy):
    import onnxruntime

    from snn_deploy.models.checkpoint import load_checkpoint
    from snn_deploy.models.decode import HEAD_OUTPUTS

    man = load_deployment(tiny_deploy).manifest
    host = load_checkpoint(str(tiny_checkpoint)).model.host
    g = torch.Generator().manual_seed(0)
    feeds = {
        i.name: torch.randint(0, 7, [2, *i.shape[1:]], generator=g).float() for i in man.host.inputs
    }
    sess = onnxruntime.InferenceSession(str(tiny_deploy / "host.onnx"))
    got = sess.run(None, {k: v.numpy() for k, v in feeds.items()})
    with torch.no_grad():
        want = host(feeds["fine"], feeds["coarse"])
    assert [o.name for o in sess.get_outputs()] == list(HEAD_OUTPUTS)
    for a, b in zip(got, want, strict=True):
        assert np.max(np.abs(a - b.numpy())) < 1e-4


def test_nir_graph_reads_back(tiny_deploy):
    import nir

    g = nir.read(str(tiny_deploy / "backbone.nir"))
    assert {"input", "conv0", "lif4", "output"} <= set(g.nodes)
    assert [n for n, v in g.nodes.items() if isinstance(v, nir.Output)] == ["output"]
    assert ("lif4", "output") in g.edges
    assert float(g.metadata["dt"]) == 1e-3
    taps = [t.decode() if isinstance(t, bytes) else str(t) for t in g.metadata["taps"]]
    assert taps == [f"lif{t.layer}" for t in load_deployment(tiny_deploy).manifest.taps]
    w = g.nodes["conv1"].weight
    assert np.all(np.mod(w, 2) == 0)
    man = load_deployment(tiny_deploy).manifest
    assert float(g.nodes["lif2"].v_threshold.flat[0]) == man.layers[2].vth


def test_report_has_the_per_layer_table(tiny_deploy):
    text = (tiny_deploy / "report.md").read_text()
    assert "| # | layer | out (x, y, f) | w exp |" in text
    assert text.count("| backbone.blocks.") == 10  # layer table + core map
    assert "SynOps" in text and "**total**" in text


def test_load_deployment_checks_files_and_hashes(tiny_deploy, tmp_path):
    d = tmp_path / "copy"
    shutil.copytree(tiny_deploy, d)
    assert load_deployment(d).input_shape == (16, 12, 1)
    with open(d / "report.md", "a") as fh:
        fh.write("edited\n")
    with pytest.raises(UserError, match=r"report\.md: sha256 does not match"):
        load_deployment(d)
    (d / "host.onnx").unlink()
    with pytest.raises(UserError, match=r"host\.onnx: missing"):
        load_deployment(d)
    (d / "manifest.json").unlink()
    with pytest.raises(UserError, match=r"manifest\.json: missing"):
        load_deployment(d)
    with pytest.raises(UserError, match="not a deployment directory"):
        load_deployment(tmp_path / "nope")
