"""Pricing at an assumed activity (``energy NET --activity R``) and the input layer in an adapter
or on cores: expected counts, the report's schema, and the input link."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from snn_deploy.cost.coremap import CoreSlice, CoreSlices
from snn_deploy.cost.counts import ActivityCounter
from snn_deploy.errors import UserError
from snn_deploy.netx import LayerGeometry
from snn_deploy.targets import load_target


def _valid_taps(g: LayerGeometry) -> int:
    """Synapses of a conv layer that exist (kernel taps landing inside the input), by brute
    force over output neurons and taps."""
    n = 0
    for i in range(g.out_shape[0]):
        for j in range(g.out_shape[1]):
            for kx in range(g.kernel[0]):
                for ky in range(g.kernel[1]):
                    x = i * g.stride[0] - g.padding[0] + kx * g.dilation[0]
                    y = j * g.stride[1] - g.padding[1] + ky * g.dilation[1]
                    n += 0 <= x < g.in_shape[0] and 0 <= y < g.in_shape[1]
    return n * g.in_shape[2] // g.groups * g.out_shape[2]


def _sdnn_file(path, size=8, channels=(3, 4, 6)):
    """A sigma-delta netx file in lava-dl's export layout: an input layer of delta encoders,
    then 3x3 stride-1 padding-1 convs."""
    rng = np.random.default_rng(0)
    with h5py.File(path, "w") as f:
        lay = f.create_group("layer")
        g = lay.create_group("0")
        g.create_dataset("type", data=[b"input"])
        g.create_dataset("shape", data=np.array([channels[0], size, size]))
        n = g.create_group("neuron")
        n.create_dataset("type", data=b"SDNN")
        n.create_dataset("activation", data=b"relu")
        n.create_dataset("vThMant", data=0)
        for i, (ci, co) in enumerate(zip(channels[:-1], channels[1:], strict=True), start=1):
            g = lay.create_group(str(i))
            g.create_dataset("type", data=[b"conv"])
            g.create_dataset("shape", data=np.array([co, size, size]))
            g.create_dataset("inChannels", data=ci)
            g.create_dataset("outChannels", data=co)
            for key, v in (("kernelSize", 3), ("stride", 1), ("padding", 1), ("dilation", 1)):
                g.create_dataset(key, data=np.array([v, v]))
            g.create_dataset("groups", data=1)
            w = 2 * rng.integers(-16, 16, size=(co, ci, 3, 3))
            g.create_dataset("weight", data=w.astype(np.float32))
            n = g.create_group("neuron")
            n.create_dataset("type", data=b"SDNN")
            n.create_dataset("activation", data=b"relu")
            n.create_dataset("vThMant", data=16)


def _two_layers():
    a = LayerGeometry(0, "in", "input", (4, 4, 2), (4, 4, 2))
    b = LayerGeometry(1, "c", "conv", (4, 4, 2), (4, 4, 3), kernel=(3, 3), padding=(1, 1))
    cmap = CoreSlices(
        (
            (CoreSlice(0, 0, (0, 0), (0, 2), (0, 4), (0, 2)),
             CoreSlice(1, 1, (0, 1), (2, 4), (0, 4), (0, 2))),
            (CoreSlice(2, 0, (0, 2), (0, 4), (0, 4), (0, 2)),
             CoreSlice(3, 1, (0, 3), (0, 4), (0, 4), (2, 3))),
        )
    )  # fmt: skip
    return [a, b], cmap


FIELDS = ("synops_in_bounds", "out_spikes_core", "messages", "hops", "chip_crossings_out")


def test_expected_counts_are_the_mean_of_the_counted_spike_patterns():
    """Counts are linear in the messages: at rate 1/2 the expected counts are the mean over a
    spike pattern and its complement, field by field and core by core (SynOps landing on
    neurons; the priced SynOps follow the nominal fan-out, see the next test)."""
    layers, cmap = _two_layers()
    rng = np.random.default_rng(3)
    s_in, s_out = rng.random((4, 4, 2)) < 0.5, rng.random((4, 4, 3)) < 0.5
    runs = []
    for a, b in ((s_in, s_out), (~s_in, ~s_out)):
        c = ActivityCounter(layers, cmap)
        c.observe(a, [a, b])
        runs.append(c.result())
    e = ActivityCounter(layers, cmap)
    e.observe_rates(0.5, [0.5, 0.5], steps=3)
    exp = e.result()
    assert exp.basis == "assumed" and exp.steps == 3
    for lc_e, lc_a, lc_b in zip(exp.layers, *(r.layers for r in runs), strict=True):
        for name in FIELDS:
            mean = (getattr(lc_a, name)[0, 0] + getattr(lc_b, name)[0, 0]) / 2
            for t in range(3):
                assert np.array_equal(getattr(lc_e, name)[0, t], mean), name
    assert exp.layers[1].synops[0, 0] > 0 and exp.layers[0].chip_crossings_out.sum() > 0
    # and they scale with the rate: a quarter of what every neuron sending gives
    full = ActivityCounter(layers, cmap)
    full.observe(np.ones((4, 4, 2)), [np.ones((4, 4, 2)), np.ones((4, 4, 3))])
    quarter = ActivityCounter(layers, cmap)
    quarter.observe_rates(0.25, [0.25, 0.25])
    for lc_q, lc_f in zip(quarter.result().layers, full.result().layers, strict=True):
        for name in FIELDS:
            assert np.array_equal(getattr(lc_q, name), 0.25 * getattr(lc_f, name)), name


def test_assumed_synops_are_activity_times_macs_padding_included():
    """An assumed activity prices every event against its layer's nominal fan-out: a conv
    layer's SynOps are input activity x MACs (taps into the padding included), spread over the
    cores as the taps that land are; a spike run counts only those."""
    layers, cmap = _two_layers()
    e = ActivityCounter(layers, cmap)
    e.observe_rates(0.5, [0.25, 0.5], steps=2)
    conv = e.result().layers[1]
    macs = layers[1].dense_macs
    assert macs == 4 * 4 * 3 * 9 * 2
    assert np.array_equal(conv.synops[0], [0.25 * macs] * 2)
    assert np.array_equal(conv.synops_in_bounds[0], [0.25 * _valid_taps(layers[1])] * 2)
    assert conv.synops_core[0, 0].sum() == pytest.approx(0.25 * macs)
    full = ActivityCounter(layers, cmap)
    full.observe(np.ones((4, 4, 2)), [np.ones((4, 4, 2)), np.ones((4, 4, 3))])
    conv_run = full.result().layers[1]
    assert conv_run.synops[0, 0] == conv_run.synops_in_bounds[0, 0] == _valid_taps(layers[1])
    ratio = conv.synops_core[0, 0] / conv_run.synops_core[0, 0]
    assert ratio == pytest.approx(np.full(2, 0.25 * macs / _valid_taps(layers[1])))


def test_a_counter_takes_spikes_or_rates_not_both():
    layers, cmap = _two_layers()
    c = ActivityCounter(layers, cmap)
    c.observe_rates(0.1, [0.1, 0.1])
    with pytest.raises(ValueError, match="not both"):
        c.observe(np.ones((4, 4, 2)), [np.ones((4, 4, 2)), np.ones((4, 4, 3))])


def test_activity_report_counts_rate_times_the_synapses_that_exist(tmp_path, netx_writer):
    from snn_deploy.app.energy import activity_report
    from snn_deploy.cost.tables import render_markdown
    from snn_deploy.netx import read_netx

    net = tmp_path / "n.net"
    netx_writer(net, (9, 7, 2), [(4, 3, 1, 1), (5, 3, 2, 1)], dense=6)
    doc = activity_report(net, "0.25", 4, ("loihi2", "rtx2080"))
    geometry = read_netx(net, input_shape=(9, 7, 2)).geometry
    synapses = [_valid_taps(g) if g.kind == "conv" else g.synapses for g in geometry]
    macs = [g.dense_macs for g in geometry]
    assert sum(synapses) < sum(macs)  # the padding matters here
    # no input layer: the network's input arrives at the same rate as every layer's output
    want = 0.25 * 4 * sum(macs)
    row = doc["targets"]["loihi2"]
    assert row["SynOps"] == {"value": pytest.approx(want), "unit": "ops/frame", "basis": "assumed"}
    assert [lc["synops"] for lc in doc["layers"]] == pytest.approx([0.25 * 4 * m for m in macs])
    in_bounds = doc["network"]["activity"]["SynOps_in_bounds"]
    assert in_bounds["value"] == pytest.approx(0.25 * 4 * sum(synapses))
    for key in ("T_Bb", "E_dyn", "T_BbTot", "EDP"):
        assert set(row[key]) == {"value", "unit", "basis", "range"} and row[key]["value"] > 0
        lo, hi = row[key]["range"]
        assert lo <= row[key]["value"] <= hi
    assert doc["targets"]["rtx2080"]["SynOps"]["basis"] == "assumed"
    assert doc["network"]["activity"]["assumed"] is True
    assert doc["network"]["steps_per_frame"] == 4
    assert "ASSUMED" in render_markdown(doc)
    assert set(row["step_parts_us"]) >= {"synaptic ops", "barrier", "chip links", "input link"}


def test_activity_per_layer_from_a_json_file(tmp_path, netx_writer):
    from snn_deploy.app.energy import activity_report

    net = tmp_path / "n.net"
    netx_writer(net, (6, 6, 2), [(4, 3, 1, 1)], dense=5)
    spec = tmp_path / "a.json"
    spec.write_text(json.dumps({"input": 0.5, "layer0": 0.2, "1": 0.0}))
    doc = activity_report(net, str(spec), 1, ("loihi2",))
    layer0, layer1 = doc["layers"]
    geometry0 = LayerGeometry(0, "x", "conv", (6, 6, 2), (6, 6, 4), kernel=(3, 3), padding=(1, 1))
    assert layer0["synops"] == pytest.approx(0.5 * geometry0.dense_macs)
    assert layer1["synops"] == pytest.approx(0.2 * 6 * 6 * 4 * 5)
    assert layer1["messages"] == 0  # its neurons send nothing


@pytest.mark.parametrize(
    "spec, match",
    [("1.5", "in \\[0, 1\\]"),
     # every missing entry at once; the file has no input layer, so "input" is one of them
     ('{"layer0": 0.1}', "no activity for 2 of 3 entries: input, layer1$"),
     ('{"input": 0, "layer0": 0.1, "layer2": 0.1, "nope": 1}',
      "unknown layers \\['layer2', 'nope'\\]"),
     ("[0.1]", "1 rates for 2"),
     # a list has no room for the input's rate, which a file without an input layer needs
     ("[0.1, 0.2]", "layer0 is not an input layer"),
     ('{"input": 0.1, "layer0": 0.1, "layer1": "x"}', "activity of layer1 must be a number"),
     ('{"input": 0.1, "layer0": 0.1, "0": 0.2, "layer1": 0}', "layer layer0 given twice"),
     ("[" * 100_000 + "]" * 100_000, "nested too deep"), ("not json", "not valid JSON")],
)  # fmt: skip
def test_bad_activity_names_the_layer_or_the_file(tmp_path, netx_writer, spec, match):
    from snn_deploy.app.energy import activity_report

    net = tmp_path / "n.net"
    netx_writer(net, (6, 6, 2), [(4, 3, 1, 1)], dense=5)
    arg = spec
    if not spec.replace(".", "").isdigit():
        arg = str(tmp_path / "a.json")
        (tmp_path / "a.json").write_text(spec)
    with pytest.raises(UserError, match=match):
        activity_report(net, arg, 1, ("loihi2",))


def test_sigma_delta_input_through_an_adapter_or_on_cores(tmp_path):
    """A sigma-delta file is priced without a run; its input layer in an adapter takes no
    core and no neuron update, its messages cross the input link; on cores its encoders are
    updated there and it sends over the mesh."""
    from snn_deploy.app.energy import activity_report

    net = tmp_path / "sd.net"
    _sdnn_file(net)
    adapter = activity_report(net, "0.1", 2, ("loihi2",), input_layer="adapter")
    cores = activity_report(net, "0.1", 2, ("loihi2",), input_layer="cores")
    a0, c0 = adapter["layers"][0], cores["layers"][0]
    assert adapter["network"]["input_layer"] == "adapter" and a0["cores"] == 0
    assert a0["neuron_updates"] == 0 and a0["messages"] > 0
    assert cores["network"]["input_layer"] == "cores" and c0["cores"] >= 1
    # a delta encoder is updated as the neuron units it takes (YOLO-KP's input row), once
    # per microcode pass of a sigma-delta neuron (Intel's profiler counts them so)
    t = load_target("loihi2")
    units, passes = t.core.input_encoder_units, t.core.neuron_passes_sigma_delta
    assert units > 1 and passes == 2
    assert c0["neuron_updates"] == 2 * 8 * 8 * 3 * units * passes
    assert c0["time_s"] == pytest.approx(
        2 * 8 * 8 * 3 * units * passes * t.cost.time_neuron_update_ns * 1e-9
    )
    # the messages are the same; the link carries them only from the adapter
    assert a0["messages"] == pytest.approx(c0["messages"])
    a_row, c_row = adapter["targets"]["loihi2"], cores["targets"]["loihi2"]
    assert a_row["step_parts_us"]["input link"] > 0 == c_row["step_parts_us"]["input link"]
    # everything downstream is the same work
    assert [lc["synops"] for lc in adapter["layers"][1:]] == pytest.approx(
        [lc["synops"] for lc in cores["layers"][1:]]
    )


def test_the_input_link_bounds_the_step_when_slowest(tmp_path):
    """Messages of an input adapter over a slow link: the step is the link's time."""
    from snn_deploy.cost.estimate import estimate_neuromorphic
    from snn_deploy.timeline import ScanTiming

    target = _slow_link(tmp_path)
    layers, _ = _two_layers()
    cmap = CoreSlices(
        ((), (CoreSlice(0, 0, (0, 0), (0, 4), (0, 4), (0, 3)),))
    )  # the input layer in an adapter, the conv layer on one core
    c = ActivityCounter(layers, cmap)
    s_in = np.zeros((4, 4, 2))
    s_in[0, 0, 0] = s_in[3, 3, 1] = 1
    c.observe(np.zeros((4, 4, 2)), [s_in, np.zeros((4, 4, 3))])
    counts = c.result()
    assert counts.layers[0].adapter_messages.tolist() == [[2]]  # one destination core each
    assert counts.layers[0].neuron_updates.tolist() == [[0]]
    r = estimate_neuromorphic(counts, target, ScanTiming(1, 1, 0, 0.0))
    assert r.t_bb_s == pytest.approx(2 / 1000)  # 2 messages at 1000 per second
    assert r.step_bound_by == {"input link": 1}


def _slow_link(tmp_path):
    """loihi2 with links of 8000 bytes/s: 1000 binary spikes (8 bytes) per second."""
    path = tmp_path / "slow.yaml"
    path.write_text("name: slow\nbase: loihi2\ncost:\n  chip_link_bytes_per_s: {value: 8000}\n")
    return load_target(path)


def test_synaptic_memory_reads_follow_the_bits_the_partitioner_stores(tmp_path, netx_writer):
    """A core reads a conv row at the precision the core map records for the layer (weights
    of small range take fewer bits), so fewer words per synaptic op than at 8 bits."""
    from snn_deploy.compiler.netx_layers import read_netx_layers
    from snn_deploy.compiler.partition import CoreMap, partition
    from snn_deploy.cost.estimate import words_per_synop

    net = tmp_path / "n.net"
    netx_writer(net, (6, 6, 2), [(16, 3, 1, 1)])
    target = load_target("loihi2")
    layers, _ = read_netx_layers(net, None, target.bits.weight)
    doc = partition(layers, target).as_dict()
    bits = doc["layers"][0]["stored_bits_per_weight"]
    assert bits < 8
    counter = ActivityCounter(layers, CoreSlices.from_partition(CoreMap.from_dict(doc), layers))
    counter.observe_rates(0.5, [0.5])
    lc = counter.result().layers[0]
    tf = lc.channels_core.astype(float)
    word = target.core.synmem_word_bits
    assert np.array_equal(words_per_synop(lc, target), np.ceil(tf * bits / word) / tf)
    assert (words_per_synop(lc, target) < np.ceil(tf * 8 / word) / tf).all()


def test_messages_per_destination_core_and_the_per_chip_alternative(tmp_path):
    """A spike bound for two cores of another chip crosses the link twice (the rule in use)
    and once under the alternative the JSON reports beside it; a conv layer's spike only for
    the chips its kernel window reaches."""
    from snn_deploy.cost.estimate import estimate_neuromorphic
    from snn_deploy.cost.tables import row_json
    from snn_deploy.timeline import ScanTiming

    a = LayerGeometry(0, "in", "input", (4, 4, 1), (4, 4, 1))
    b = LayerGeometry(1, "fc", "dense", (16,), (4,))
    cmap = CoreSlices(
        (
            (CoreSlice(0, 0, (0, 0), (0, 4), (0, 4), (0, 1)),),
            (CoreSlice(1, 1, (0, 0), (0, 1), (0, 1), (0, 2)),
             CoreSlice(2, 1, (0, 1), (0, 1), (0, 1), (2, 4))),
        )
    )  # fmt: skip
    c = ActivityCounter([a, b], cmap)
    s = np.zeros((4, 4, 1))
    s[0, :] = 1
    s[1, 0] = 1  # 5 spikes
    c.observe(s, [s, np.zeros(4)])
    lc = c.result().layers[0]
    assert lc.chip_crossings_out[0, 0].tolist() == [10, 0]
    assert lc.chip_crossings_chip_out[0, 0].tolist() == [5, 0]
    r = estimate_neuromorphic(c.result(), _slow_link(tmp_path), ScanTiming(1, 1, 0, 0.0))
    assert r.t_bb_s == pytest.approx(10 / 1000)
    alt = row_json(r)["if_one_message_per_destination_chip_us"]
    assert alt["chip links"] == pytest.approx(5 / 1000 * 1e6)
    assert alt["step"] == pytest.approx(5 / 1000 * 1e6)
    # conv: a spike reaches chip 1 only through the cores its window lands on there
    layers, conv_map = _two_layers()
    c = ActivityCounter(layers, conv_map)
    s_in = np.zeros((4, 4, 2))
    s_in[0, 0, 0] = 1  # on chip 0's source core; feeds both conv cores (chips 0 and 1)
    c.observe(s_in, [s_in, np.zeros((4, 4, 3))])
    lc = c.result().layers[0]
    assert lc.chip_crossings_out[0, 0].tolist() == [1, 0]
    assert lc.chip_crossings_chip_out[0, 0].tolist() == [1, 0]


def _flattened_input_net(path):
    """input layer -> conv -> flatten -> dense: the dense layer is HDF5 group 3, netx's
    Network.layers[2]."""
    from snn_deploy.netx.testing import conv_layer, dense_layer, input_layer, write_layers

    rng = np.random.default_rng(1)
    write_layers(path, [input_layer((4, 4, 2)),
                        conv_layer(2 * rng.integers(-4, 4, (3, 2, 3, 3)), (2, 2, 3)),
                        dense_layer(2 * rng.integers(-4, 4, (5, 12)), flatten=True)])  # fmt: skip


def test_activity_keys_by_number_and_by_name_are_the_same_layer(tmp_path):
    """``{"N": R}`` and ``{"layerN": R}`` set the same layer, the one partition names layerN
    (netx's order, not the HDF5 group: here the dense layer is group 3 and layer2)."""
    from snn_deploy.app.energy import activity_report
    from snn_deploy.compiler.netx_layers import read_netx_layers

    net = tmp_path / "n.net"
    _flattened_input_net(net)
    names = [g.name for g in read_netx_layers(net)[0]]
    assert names == ["layer0", "layer1", "layer2"]
    rates = {"layer0": 0.0, "layer1": 0.3, "layer2": 0.7}
    by_name, by_number = tmp_path / "name.json", tmp_path / "number.json"
    by_name.write_text(json.dumps(rates))
    by_number.write_text(json.dumps({k.removeprefix("layer"): r for k, r in rates.items()}))
    a = activity_report(net, str(by_name), 1, ("loihi2",))
    b = activity_report(net, str(by_number), 1, ("loihi2",))
    assert [lc["name"] for lc in a["layers"]] == names
    assert [lc["synops"] for lc in a["layers"]] == [lc["synops"] for lc in b["layers"]]
    assert a["network"]["activity"]["rates"] == rates
    assert b["network"]["activity"]["rates"] == rates


def test_an_input_key_on_a_file_with_an_input_layer_is_refused(tmp_path):
    """The input layer is driven by its bias or adapter: an "input" rate would change nothing,
    so it is refused rather than ignored."""
    from snn_deploy.app.energy import activity_report

    net = tmp_path / "n.net"
    _flattened_input_net(net)
    spec = tmp_path / "a.json"
    spec.write_text(json.dumps({"input": 0.5, "0": 0.1, "1": 0.1, "2": 0.1}))
    with pytest.raises(UserError, match="'input' has no effect on this network"):
        activity_report(net, str(spec), 1, ("loihi2",))
