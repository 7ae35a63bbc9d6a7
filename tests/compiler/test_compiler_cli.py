"""``snn-deploy compile`` and ``snn-deploy partition`` from the command line."""

import json

import h5py
import numpy as np
import pytest

from snn_deploy.cli.main import main


def run(capsys, *args):
    with pytest.raises(SystemExit) as exc:
        main(list(args))
        raise SystemExit(0)
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def test_compile_json_summary(tiny_checkpoint, tmp_path, capsys):
    code, out, _ = run(
        capsys,
        "compile",
        str(tiny_checkpoint),
        "--target",
        "loihi2",
        "-o",
        str(tmp_path / "d"),
        "--json",
        "--quiet",
    )
    assert code == 0
    summary = json.loads(out)
    assert (
        summary["layers"] == 5 and summary["cores"] >= 5 and summary["input_shape"] == [16, 12, 1]
    )
    assert set(summary["timings_s"]) >= {
        "import",
        "fuse_bn",
        "map_neurons",
        "quantise",
        "partition",
    }
    code, _, err = run(capsys, "compile", str(tiny_checkpoint), "-o", str(tmp_path / "d"))
    assert code == 1 and "use --force to replace it" in err


def test_compile_bad_input_exits_1_and_writes_nothing(tiny_checkpoint, tmp_path, capsys):
    code, _, err = run(capsys, "compile", str(tmp_path / "no.pt"), "-o", str(tmp_path / "d"))
    assert code == 1 and "checkpoint file not found" in err
    code, _, err = run(
        capsys, "compile", str(tiny_checkpoint), "--target", "nope", "-o", str(tmp_path / "d")
    )
    assert code == 1 and "unknown target 'nope'" in err
    code, _, err = run(
        capsys, "compile", str(tiny_checkpoint), "-o", str(tmp_path / "d"), "--finetune-epochs", "2"
    )
    assert code == 1 and "needs --data" in err
    assert list(tmp_path.iterdir()) == []


def test_partition_of_the_compiled_backbone(tiny_deploy, capsys):
    code, out, _ = run(capsys, "partition", str(tiny_deploy / "backbone.net"), "--json")
    assert code == 0
    j = json.loads(out)
    man = json.loads((tiny_deploy / "manifest.json").read_text())
    assert j["total_cores"] == man["core_map"]["total_cores"]  # same placement as compile
    assert [l["cores"] for l in j["layers"]] == [l["cores"] for l in man["core_map"]["layers"]]
    code, out, _ = run(capsys, "partition", str(tiny_deploy / "backbone.net"))
    assert code == 0 and "total" in out and "cores" in out


def _write_foreign_netx(path):
    """A netx file written the way lava-dl's slayer blocks export (input layer with neurons,
    conv, flatten, dense), without the compiler's writer."""
    rng = np.random.default_rng(0)
    with h5py.File(path, "w") as f:
        layer = f.create_group("layer")

        def neuron(g):
            for k, v in {"iDecay": 4096, "vDecay": 410, "vThMant": 6, "refDelay": 1}.items():
                g.create_dataset(f"neuron/{k}", data=v)
            g.create_dataset("neuron/type", data="CUBA")
            g.create_dataset("neuron/gradedSpike", data=False)

        g = layer.create_group("0")
        g.create_dataset("type", (1,), "S10", [b"input"])
        g.create_dataset("shape", data=np.array([3, 30, 40]))
        neuron(g)
        g = layer.create_group("1")
        g.create_dataset("type", (1,), "S10", [b"conv"])
        g.create_dataset("shape", data=np.array([4, 14, 19]))
        for k, v in {"stride": [2, 2], "padding": [0, 0], "dilation": [1, 1]}.items():
            g.create_dataset(k, data=np.array(v))
        g.create_dataset("groups", data=1)
        g.create_dataset("weight", data=rng.integers(-4, 4, (4, 3, 3, 3)).astype(np.float32) * 2)
        neuron(g)
        g = layer.create_group("2")
        g.create_dataset("type", (1,), "S10", [b"flatten"])
        g.create_dataset("shape", data=np.array([1064, 1, 1]))
        g = layer.create_group("3")
        g.create_dataset("type", (1,), "S10", [b"dense"])
        g.create_dataset("shape", data=np.array([10]))
        g.create_dataset("weight", data=np.zeros((10, 1064), np.float32))
        neuron(g)


def test_partition_of_a_foreign_netx_file(tmp_path, capsys):
    path = tmp_path / "foreign.net"
    _write_foreign_netx(path)
    code, out, _ = run(capsys, "partition", str(path), "--json")
    assert code == 0
    j = json.loads(out)
    kinds = [(l["kind"], l["shape"]) for l in j["layers"]]
    assert kinds == [("input", [40, 30, 3]), ("conv", [19, 14, 4]), ("dense", [1, 1, 10])]
    assert j["layers"][1]["fan_in"] == 27 and j["layers"][2]["fan_in"] == 1064
    assert "cores" in out
    assert j["total_cores"] == sum(l["cores"] for l in j["layers"])


def test_partition_names_a_layer_that_cannot_fit(tmp_path, capsys):
    path = tmp_path / "wide.net"
    with h5py.File(path, "w") as f:
        f.create_dataset("layer/0/type", (1,), "S10", [b"dense"])
        f.create_dataset("layer/0/shape", data=np.array([10]))
        f.create_dataset("layer/0/weight", data=np.zeros((10, 100_000), np.float32))
    code, _, err = run(capsys, "partition", str(path))
    assert code == 1 and "layer layer0" in err and "one neuron does not fit a core" in err


def test_partition_bad_files(tmp_path, capsys):
    code, _, err = run(capsys, "partition", str(tmp_path / "none.net"))
    assert code == 1 and "no such netx file" in err
    bad = tmp_path / "pool.net"
    with h5py.File(bad, "w") as f:
        f.create_dataset("layer/0/type", (1,), "S10", [b"pool"])
        f.create_dataset("layer/0/shape", data=np.array([1, 2, 2]))
    code, _, err = run(capsys, "partition", str(bad))
    assert code == 1 and "type 'pool' is not implemented by netx" in err


@pytest.mark.slow
@pytest.mark.lava
def test_partition_of_a_lava_dl_slayer_export(tmp_path, capsys):
    """lava-dl's PilotNet LIF architecture built with slayer blocks and exported by their own
    ``export_hdf5``: the partitioner reads the file and lands near Intel's 74 cores for it."""
    import torch
    from lava.lib.dl import slayer

    params = {"threshold": 0.1, "current_decay": 1, "voltage_decay": 0.1}
    blocks = torch.nn.ModuleList(
        [
            slayer.block.cuba.Input(params),
            slayer.block.cuba.Conv(params, 3, 24, 3, padding=0, stride=2, weight_norm=False),
            slayer.block.cuba.Conv(params, 24, 36, 3, padding=0, stride=2, weight_norm=False),
            slayer.block.cuba.Conv(params, 36, 48, 3, padding=0, stride=2, weight_norm=False),
            # (H, W) order in slayer: stride 2 along y, padding 1 along y
            slayer.block.cuba.Conv(
                params, 48, 64, 3, padding=(1, 0), stride=(2, 1), weight_norm=False
            ),
            slayer.block.cuba.Conv(params, 64, 64, 3, padding=0, stride=1, weight_norm=False),
            slayer.block.cuba.Flatten(),
            slayer.block.cuba.Dense(params, 64 * 2 * 20, 100, weight_norm=False),
            slayer.block.cuba.Dense(params, 100, 50, weight_norm=False),
            slayer.block.cuba.Dense(params, 50, 10, weight_norm=False),
            slayer.block.cuba.Dense(params, 10, 1, weight_norm=False),
        ]
    )
    x = torch.zeros(1, 3, 66, 200, 1)
    with torch.no_grad():
        for b in blocks:
            x = b(x)
    path = tmp_path / "slayer.net"
    with h5py.File(path, "w") as f:
        layer = f.create_group("layer")
        for i, b in enumerate(blocks):
            b.export_hdf5(layer.create_group(f"{i}"))
    capsys.readouterr()  # lava-dl prints import warnings to stdout
    code, out, _ = run(capsys, "partition", str(path), "--json")
    assert code == 0
    j = json.loads(out)
    shapes = [l["shape"] for l in j["layers"]]
    assert shapes[:6] == [
        [200, 66, 3],
        [99, 32, 24],
        [49, 15, 36],
        [24, 7, 48],
        [22, 4, 64],
        [20, 2, 64],
    ]
    assert [l["fan_in"] for l in j["layers"][6:]] == [2560, 100, 50, 10]
    assert abs(j["total_cores"] - 74) <= 0.25 * 74
