"""Geometry, SynOps, per-core SynOps and hops: hand-computed cases and brute-force checks."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from snn_deploy.compiler.partition import CoreMap, LayerPlacement
from snn_deploy.compiler.resources import CoreRegisters
from snn_deploy.cost.coremap import CoreSlice, CoreSlices
from snn_deploy.cost.counts import ActivityCounter
from snn_deploy.errors import UserError
from snn_deploy.netx import LayerGeometry, read_netx
from snn_deploy.netx.format import conv_output_size
from snn_deploy.netx.geometry import box as box_shape


def conv(index, in_shape, out_c, k=3, s=1, p=1, bits=0):
    xo, yo = (conv_output_size(n, k, s, p, 1) for n in in_shape[:2])
    return LayerGeometry(
        index, f"layer{index}", "conv", tuple(in_shape), (xo, yo, out_c), (k, k), (s, s), (p, p),
        in_message_bits=bits,
    )  # fmt: skip


def one_core(layer, pos=(0, 0), core=0, chip=0):
    x, y, f = box_shape(layer.out_shape)
    return CoreSlice(core, chip, pos, (0, x), (0, y), (0, f))


def test_axis_fanout_borders_and_stride():
    g = conv(0, (4, 4, 1), 2)
    assert g.axis_fanout(0).tolist() == [2, 3, 3, 2]
    g2 = conv(0, (4, 4, 1), 2, s=2)  # outputs at x = 0, 1 read inputs (-1,0,1) and (1,2,3)
    assert g2.out_shape == (2, 2, 2)
    assert g2.axis_fanout(0).tolist() == [1, 2, 1, 1]


def test_synops_corner_and_centre_spike():
    g = conv(0, (4, 4, 1), 2)
    counter = ActivityCounter([g], CoreSlices(((one_core(g),),)))
    for pos in [(0, 0), (1, 1)]:
        x = np.zeros((4, 4, 1))
        x[pos] = 1
        counter.observe(x, [np.zeros(g.out_shape)])
    counts = counter.result()
    # corner: 2 x 2 outputs x 2 channels; centre: 3 x 3 x 2
    assert counts.layers[0].synops.tolist() == [[8, 18]]
    assert counts.layers[0].in_events.tolist() == [[1, 1]]


def test_synops_split_over_cores_by_neuron_box():
    g = conv(0, (4, 4, 1), 2)
    by_rows = CoreSlices(
        ((CoreSlice(0, 0, (0, 0), (0, 2), (0, 4), (0, 2)),
          CoreSlice(1, 0, (0, 1), (2, 4), (0, 4), (0, 2))),)
    )  # fmt: skip
    by_channel = CoreSlices(
        ((CoreSlice(0, 0, (0, 0), (0, 4), (0, 4), (0, 1)),
          CoreSlice(1, 0, (0, 1), (0, 4), (0, 4), (1, 2))),)
    )  # fmt: skip
    results = {}
    for name, cmap in [("rows", by_rows), ("channel", by_channel)]:
        counter = ActivityCounter([g], cmap)
        for pos in [(0, 0), (1, 1)]:
            x = np.zeros((4, 4, 1))
            x[pos] = 1
            counter.observe(x, [np.zeros(g.out_shape)])
        results[name] = counter.result().layers[0].synops_core[0].tolist()
    # (1,1) feeds output rows x = 0, 1 (core 0: 2x3 positions x 2 ch) and x = 2 (core 1: 3x2)
    assert results["rows"] == [[8, 0], [12, 6]]
    # one channel per core: each gets half of every spike's fan-out
    assert results["channel"] == [[4, 4], [9, 9]]


def test_messages_and_hops_follow_the_destination_cores():
    a = LayerGeometry(0, "in", "input", (4, 4, 1), (4, 4, 1))
    b = conv(1, (4, 4, 1), 2)
    cmap = CoreSlices(
        (
            (one_core(a),),
            (CoreSlice(1, 0, (0, 1), (0, 2), (0, 4), (0, 2)),
             CoreSlice(2, 0, (0, 3), (2, 4), (0, 4), (0, 2))),
        )
    )  # fmt: skip
    counter = ActivityCounter([a, b], cmap)
    for pos in [(0, 0), (1, 1), (3, 3)]:
        s = np.zeros((4, 4, 1))
        s[pos] = 1
        counter.observe(s, [s, np.zeros(b.out_shape)])
    lc = counter.result().layers[0]
    assert lc.messages.tolist() == [[1, 2, 1]]
    assert lc.hops.tolist() == [[1, 1 + 3, 3]]
    assert lc.chip_crossings.sum() == 0


def test_chip_crossings_counted():
    a = LayerGeometry(0, "in", "input", (2, 2, 1), (2, 2, 1))
    b = LayerGeometry(1, "fc", "dense", (4,), (3,))
    cmap = CoreSlices(((one_core(a),), (one_core(b, chip=1),)))
    counter = ActivityCounter([a, b], cmap)
    s = np.ones((2, 2, 1))
    counter.observe(s, [s, np.zeros(3)])
    counts = counter.result()
    assert counts.layers[0].chip_crossings.tolist() == [[4]]
    assert counts.layers[1].synops.tolist() == [[12]]  # 4 spikes x 3 outputs


def test_macs_for_graded_input_acs_for_spikes():
    g0 = conv(0, (4, 4, 1), 2, bits=8)
    g1 = conv(1, g0.out_shape, 2)
    cmap = CoreSlices(((one_core(g0),), (one_core(g1, core=1),)))
    counter = ActivityCounter([g0, g1], cmap, taps=(1,))
    x = np.zeros((4, 4, 1))
    x[1, 1] = 3.0  # a graded payload
    s = np.zeros(g0.out_shape)
    s[0, 0, 0] = 1
    counter.observe(x, [s, s[:, :, :2]])
    counts = counter.result()
    assert counts.layers[0].macs == 18 and counts.layers[0].acs == 0
    assert counts.layers[1].acs == 8 and counts.layers[1].macs == 0
    assert counts.layers[1].host_spikes.tolist() == [[1]]
    assert counts.layers[0].host_spikes.tolist() == [[0]]


def brute_force_core_synops(g: LayerGeometry, active: np.ndarray, cores) -> list[int]:
    """Loop over every output neuron and kernel tap."""
    xo, yo, co = g.out_shape
    per_neuron = np.zeros(g.out_shape, np.int64)
    for i in range(xo):
        for j in range(yo):
            total = 0
            for kx in range(g.kernel[0]):
                for ky in range(g.kernel[1]):
                    x = i * g.stride[0] - g.padding[0] + kx
                    y = j * g.stride[1] - g.padding[1] + ky
                    if 0 <= x < g.in_shape[0] and 0 <= y < g.in_shape[1]:
                        total += int(active[x, y, :].sum())
            per_neuron[i, j, :] = total
    return [int(per_neuron[c.x[0] : c.x[1], c.y[0] : c.y[1], c.f[0] : c.f[1]].sum()) for c in cores]


def _cuts(n: int, fractions) -> list[tuple[int, int]]:
    edges = sorted({0, n, *(int(f * n) for f in fractions)})
    return list(zip(edges[:-1], edges[1:], strict=True))


@settings(max_examples=25, deadline=None)
@given(
    x=st.integers(2, 7),
    y=st.integers(2, 7),
    cin=st.integers(1, 3),
    cout=st.integers(1, 4),
    k=st.sampled_from([1, 3]),
    s=st.integers(1, 2),
    cuts=st.lists(st.floats(0.01, 0.99), min_size=3, max_size=3),
    seed=st.integers(0, 1000),
)
def test_core_synops_match_brute_force(x, y, cin, cout, k, s, cuts, seed):
    g = conv(0, (x, y, cin), cout, k=k, s=s, p=k // 2)
    xo, yo, co = g.out_shape
    boxes = [
        (bx, by, bf)
        for bx in _cuts(xo, cuts[:1])
        for by in _cuts(yo, cuts[1:2])
        for bf in _cuts(co, cuts[2:])
    ]
    cores = tuple(CoreSlice(n, 0, (0, n), *b) for n, b in enumerate(boxes))
    active = np.random.default_rng(seed).random((x, y, cin)) < 0.3
    counter = ActivityCounter([g], CoreSlices((cores,)))
    counter.observe(active.astype(float), [np.zeros(g.out_shape)])
    lc = counter.result().layers[0]
    assert lc.synops_core[0, 0].tolist() == brute_force_core_synops(g, active, cores)
    assert lc.synops[0, 0] == lc.synops_core[0, 0].sum()


def test_read_netx_geometry(small_net):
    layers = read_netx(small_net, input_shape=(8, 6, 1), input_message_bits=7).geometry
    assert [g.out_shape for g in layers] == [(8, 6, 4), (4, 3, 4)]
    assert layers[0].in_message_bits == 7 and layers[1].in_message_bits == 0
    assert layers[1].stride == (2, 2) and layers[1].kernel == (3, 3)
    assert layers[1].dense_macs == 4 * 3 * 4 * 9 * 4
    with pytest.raises(UserError, match="input shape"):
        read_netx(small_net)


def test_core_map_must_tile_the_neurons():
    g = conv(0, (4, 4, 1), 2)
    gap = CoreSlices(((CoreSlice(0, 0, (0, 0), (0, 2), (0, 4), (0, 2)),
                    CoreSlice(1, 0, (0, 1), (3, 4), (0, 4), (0, 2))),))  # fmt: skip
    with pytest.raises(UserError, match="8 neurons are on no core"):
        gap.validate([g])
    overlap = CoreSlices(((one_core(g), one_core(g, core=1)),))
    with pytest.raises(UserError, match="on two cores"):
        overlap.validate([g])


def _placement(tile, positions) -> LayerPlacement:
    """A partitioner record with the fields ``CoreSlices.from_partition`` reads."""
    return LayerPlacement(
        name="l", kind="conv", shape=(1, 1, 1), neurons=0, synapses=0, fan_in=0,
        stored_weights=0, weight_bits=8, stored_bits=8, tile=tile, grid=(0, 0, 0),
        registers=CoreRegisters(0, 0, 0, 0), binding="", positions=positions,
    )  # fmt: skip


def test_core_map_from_the_partition_document():
    g0 = conv(0, (4, 4, 1), 2)
    g1 = LayerGeometry(1, "fc", "dense", (32,), (3,))
    p0 = _placement((2, 4, 2), ((0, 0, 0), (0, 0, 1)))
    p1 = _placement((1, 1, 3), ((1, 2, 3),))
    cmap = CoreSlices.from_partition(CoreMap("t", (p0, p1), 120, (8, 16)), [g0, g1])
    assert [c.x for c in cmap.layers[0]] == [(0, 2), (2, 4)]
    assert cmap.layers[1][0].chip == 1 and cmap.layers[1][0].position == (2, 3)
    short = replace(p0, positions=p0.positions[:1])
    with pytest.raises(UserError, match="2 tiles but 1 positions"):
        CoreSlices.from_partition(CoreMap("t", (short, p1), 120, (8, 16)), [g0, g1])


def test_place_a_bare_network_with_the_partitioner():
    from snn_deploy.targets import load_target

    g0 = conv(0, (64, 64, 1), 16)
    g1 = conv(1, g0.out_shape, 16, s=2)
    cmap = CoreSlices.place([g0, g1], load_target("loihi2"))
    cmap.validate([g0, g1])
    assert all(c.neurons <= 8192 for cores in cmap.layers for c in cores)
    assert len(cmap.layers[0]) >= 64 * 64 * 16 // 8192


def brute_force_routes(g1: LayerGeometry, spikes: np.ndarray, src, dst):
    """Loop over every spike of layer 0 and every core of layer 1: the messages (one per
    destination core its window reaches), their hops, and the messages per (source chip,
    destination chip) pair under both rules."""
    messages = hops = 0
    per_core, per_chip = {}, {}
    for x, y, c in zip(*np.nonzero(spikes), strict=True):
        a = next(s for s in src if s.x[0] <= x < s.x[1] and s.y[0] <= y < s.y[1]
                 and s.f[0] <= c < s.f[1])  # fmt: skip
        reached = set()
        for b in dst:
            feeds = any(
                b.x[0] <= i < b.x[1] and b.y[0] <= j < b.y[1]
                for i in range(g1.out_shape[0]) for j in range(g1.out_shape[1])
                for kx in range(g1.kernel[0]) for ky in range(g1.kernel[1])
                if i * g1.stride[0] - g1.padding[0] + kx == x
                and j * g1.stride[1] - g1.padding[1] + ky == y
            )  # fmt: skip
            if not feeds:
                continue
            messages += 1
            hops += abs(a.position[0] - b.position[0]) + abs(a.position[1] - b.position[1])
            if b.chip != a.chip:
                per_core[(a.chip, b.chip)] = per_core.get((a.chip, b.chip), 0) + 1
                reached.add(b.chip)
        for chip in reached:
            per_chip[(a.chip, chip)] = per_chip.get((a.chip, chip), 0) + 1
    return messages, hops, per_core, per_chip


@settings(max_examples=20, deadline=None)
@given(
    x=st.integers(2, 6),
    c0=st.integers(1, 3),
    cout=st.integers(1, 4),
    k=st.sampled_from([1, 3]),
    s=st.integers(1, 2),
    cuts=st.lists(st.floats(0.01, 0.99), min_size=4, max_size=4),
    seed=st.integers(0, 1000),
)
def test_routes_between_chips_match_brute_force(x, c0, cout, k, s, cuts, seed):
    """Messages, hops, each core's spikes and the messages between every chip pair (both
    rules) against a loop over every spike and destination core, on cores cut unevenly along
    x, y and f and spread over three chips (the source cores' channel cuts differ by column)."""
    g0 = LayerGeometry(0, "in", "input", (x, x, c0), (x, x, c0))
    g1 = conv(1, (x, x, c0), cout, k=k, s=s, p=k // 2)
    rng = np.random.default_rng(seed)
    xs = _cuts(x, cuts[:1])
    src = []
    for n, bx in enumerate(xs):  # every column of cores has its own channel cuts
        fcuts = _cuts(c0, [cuts[1] if n % 2 else cuts[2]])
        src += [(bx, (0, x), bf) for bf in fcuts]
    src = tuple(CoreSlice(n, int(rng.integers(3)), (n % 4, n // 4), *b)
                for n, b in enumerate(src))  # fmt: skip
    xo, yo, _ = g1.out_shape
    boxes = [(bx, by, (0, cout)) for bx in _cuts(xo, cuts[3:]) for by in _cuts(yo, cuts[2:3])]
    dst = tuple(CoreSlice(len(src) + n, int(rng.integers(3)), (n % 3, n // 3), *b)
                for n, b in enumerate(boxes))  # fmt: skip
    spikes = rng.random((x, x, c0)) < 0.4
    counter = ActivityCounter([g0, g1], CoreSlices((src, dst)))
    counter.observe(spikes.astype(float), [spikes.astype(float), np.zeros(g1.out_shape)])
    lc = counter.result().layers[0]
    messages, hops, per_core, per_chip = brute_force_routes(g1, spikes, src, dst)
    assert lc.messages[0, 0] == messages and lc.hops[0, 0] == hops
    pairs = [tuple(p) for p in lc.chip_pairs.tolist()]
    got = {p: int(m) for p, m in zip(pairs, lc.pair_messages[0, 0], strict=True) if m}
    got_chip = {p: int(m) for p, m in zip(pairs, lc.pair_messages_chip[0, 0], strict=True) if m}
    assert got == per_core and got_chip == per_chip
    want = [int(spikes[c.x[0] : c.x[1], c.y[0] : c.y[1], c.f[0] : c.f[1]].sum()) for c in src]
    assert lc.out_spikes_core[0, 0].tolist() == want
