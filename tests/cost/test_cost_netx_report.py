"""``energy`` for any netx file: spikes from a .npy, or an input layer driven by its bias."""

from __future__ import annotations

import numpy as np
import pytest

from snn_deploy.errors import UserError


def test_netx_report_from_input_spikes(small_net, tmp_path):
    from snn_deploy.app.energy import netx_report

    rng = np.random.default_rng(1)
    spikes = (rng.random((8, 6, 1, 5)) < 0.4).astype(np.int64)
    npy = tmp_path / "in.npy"
    np.save(npy, spikes)
    doc = netx_report(small_net, npy, progress=False, target_names=("loihi2", "rtx2080"))
    loihi = doc["targets"]["loihi2"]
    # layer 0 sees every input spike with its fan-out (4 output channels, borders thinned)
    assert doc["layers"][0]["synops"] > 0 and doc["layers"][0]["acs"] == doc["layers"][0]["synops"]
    assert doc["network"]["steps_per_frame"] == 5
    # no sensor: steps back to back, so the whole latency is backbone time
    assert loihi["T_BbTot"]["value"] == pytest.approx(loihi["T_Bb"]["value"])
    assert doc["targets"]["rtx2080"]["T_Bb"]["basis"] == "modelled"


def test_netx_report_from_an_input_layer_bias(tmp_path, netx_writer):
    from snn_deploy.app.energy import netx_report

    net = tmp_path / "biased.net"
    netx_writer(net, (6, 6, 2), [(3, 3, 1, 1)], input_layer=True)
    bias = np.full((6, 6, 2), 30, dtype=np.int64)  # netx input-layer bias_mant, Lava order
    npy = tmp_path / "bias.npy"
    np.save(npy, bias)
    with pytest.raises(UserError, match="--steps"):
        netx_report(net, npy, progress=False)
    doc = netx_report(net, npy, num_steps=6, progress=False, target_names=("loihi2",))
    assert doc["network"]["input_kind"] == "input-layer bias"
    assert [lc["kind"] for lc in doc["layers"]] == ["input", "conv"]
    assert doc["layers"][0]["out_spikes"] > 0  # the bias drives the input layer
    assert doc["layers"][1]["synops"] > 0


def _dense_file(path, rec: bool):
    import h5py

    rng = np.random.default_rng(0)
    with h5py.File(path, "w") as f:
        layers = f.create_group("layer")
        for key, (kind, n, n_in) in enumerate([("dense", 64, 64), ("dense", 3000, 64)]):
            g = layers.create_group(str(key))
            kind = "dense_rec" if rec and key == 1 else kind
            g.create_dataset("type", data=[kind.encode()])
            g.create_dataset("shape", data=np.array([n]))
            w = 2 * rng.integers(-60, 60, size=(n, n_in))
            g.create_dataset("weight", data=w.astype(np.float32))
            if kind == "dense_rec":
                w_rec = 2 * rng.integers(-60, 60, size=(n, n))
                g.create_dataset("weight_rec", data=w_rec.astype(np.float32))
            neuron = g.create_group("neuron")
            for k, v in dict(type=b"CUBA", iDecay=1024, vDecay=512, vThMant=80, refDelay=1,
                             gradedSpike=0).items():  # fmt: skip
                neuron.create_dataset(k, data=v)


@pytest.mark.parametrize("rec", [False, True])
def test_energy_prices_the_cores_partition_places(tmp_path, rec):
    """One core map: the energy report's cores per layer are the partitioner's for the file
    (a dense layer of 3000 neurons over several cores; recurrent or not). A file the emulator
    cannot run is refused with a UserError, never priced on other cores."""
    from snn_deploy.app.energy import netx_report
    from snn_deploy.compiler.netx_layers import read_netx_layers
    from snn_deploy.compiler.partition import partition
    from snn_deploy.targets import load_target

    net = tmp_path / "d.net"
    _dense_file(net, rec)
    npy = tmp_path / "in.npy"
    np.save(npy, (np.random.default_rng(1).random((64, 4)) < 0.2).astype(np.int32))
    layers, _ = read_netx_layers(net, None, 8)
    placed = [p.num_cores for p in partition(layers, load_target("loihi2")).layers]
    assert placed[1] > 1
    try:
        doc = netx_report(net, npy, progress=False, target_names=("loihi2",))
    except UserError as exc:
        assert rec, exc  # only the recurrent file may be refused (by the emulator)
        return
    assert [lc["cores"] for lc in doc["layers"]] == placed


def test_energy_net_prices_the_run_emulate_makes_with_the_same_reset(tmp_path, netx_writer):
    """energy NET takes netx's run options as emulate and verify do: with --reset-interval the
    counted spikes are those of the emulator run with that reset, not of a run without."""
    from snn_deploy.app.energy import netx_report
    from snn_deploy.emulator.inputs import load_netx_input, run_input

    net = tmp_path / "biased.net"
    netx_writer(net, (6, 6, 2), [(3, 3, 1, 1)], input_layer=True)
    npy = tmp_path / "bias.npy"
    np.save(npy, np.full((6, 6, 2), 30, dtype=np.int64))

    def spikes(**reset):
        doc = netx_report(net, npy, num_steps=12, progress=False, target_names=("loihi2",),
                          repeats=1, **reset)  # fmt: skip
        return [lc["out_spikes"] for lc in doc["layers"]], doc["network"]["netx_keywords"]

    plain, _ = spikes()
    reset, keywords = spikes(reset_interval=3, reset_offset=1)
    assert keywords == {"reset_interval": 3, "reset_offset": 1, "num_layers": None}
    assert reset != plain
    trace = run_input(load_netx_input(net, npy, 12, reset_interval=3, reset_offset=1))
    assert reset == [int(layer.s.sum()) for layer in trace.layers]
