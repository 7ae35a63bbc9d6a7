"""Scan time line and per-target estimates against hand-computed numbers."""

from __future__ import annotations

import numpy as np
import pytest

from snn_deploy.cost.coremap import CoreSlice, CoreSlices
from snn_deploy.cost.counts import ActivityCounter
from snn_deploy.cost.estimate import (
    estimate_host_full_scan,
    estimate_host_streaming,
    estimate_neuromorphic,
)
from snn_deploy.errors import UserError
from snn_deploy.netx import LayerGeometry
from snn_deploy.targets import load_target
from snn_deploy.timeline import ScanTiming, full_scan_pipeline, streaming_pipeline


def test_streaming_pipeline_hides_updates_inside_the_scan():
    p = streaming_pipeline([0.002, 0.002, 0.002], final_s=0.005, scanline_period_s=0.01)
    assert p.start_s == pytest.approx((0.01, 0.02, 0.03))
    assert p.finish_s == pytest.approx((0.012, 0.022, 0.032))
    assert p.t_bbtot_s == pytest.approx(0.037)
    assert p.t_bb_s == pytest.approx(0.011)
    assert p.scan_time_s == pytest.approx(0.03)
    assert p.missed_slots == ()


def test_a_slow_update_misses_its_slot_and_delays_the_next():
    p = streaming_pipeline([0.025, 0.001], final_s=0.0, scanline_period_s=0.01)
    assert p.finish_s == pytest.approx((0.035, 0.036))
    # update 1 is quick but starts late (35 ms), so it too ends after its slot (30 ms)
    assert p.missed_slots == (0, 1)
    assert p.t_bbtot_s == pytest.approx(0.036)


def test_full_scan_waits_for_the_whole_scan():
    p = full_scan_pipeline(20, 0.0424, 0.005)
    assert p.t_bbtot_s == pytest.approx(0.1424)
    assert p.t_bb_s == pytest.approx(0.0424)


def test_schedule_groups_steps_into_scanline_updates():
    s = ScanTiming(num_scanlines=2, steps_per_scanline=2, flush_steps=1, scanline_period_s=0.01)
    assert s.num_steps == 5
    assert s.update_times([1, 2, 3, 4, 5]) == ([3.0, 7.0], 5.0)
    with pytest.raises(ValueError):
        s.update_times([1, 2])


def toy_costs(tmp_path, name="toy", **extra):
    """loihi2 with round per-op costs (a file whose base is loihi2), so the estimate can be
    computed by hand; ``extra`` replaces more ``cost`` figures."""
    values = dict(time_synop_ns=1000.0, time_neuron_update_ns=10.0, time_barrier_us=5.0,
                  time_synmem_word_ns=0.0, time_spike_ns=0.0, energy_synop_pj=1.0,
                  energy_neuron_update_pj=2.0, energy_calibration=1.0)  # fmt: skip
    values.update(extra)
    body = "".join(f"  {k}: {{value: {v}}}\n" for k, v in values.items())
    # one neuron update per neuron and step, none per spike, for sums by hand
    core = "".join(f"  {k}: {{value: {v}}}\n" for k, v in dict(
        neuron_passes_cuba=1, neuron_passes_sigma_delta=1, neuron_updates_per_spike_cuba=0,
        neuron_updates_per_spike_sigma_delta=0).items())  # fmt: skip
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"name: {name}\nbase: {load_target('loihi2').path}\ncost:\n{body}core:\n{core}")
    return load_target(path)


@pytest.fixture
def toy_neuro_target(tmp_path):
    return toy_costs(tmp_path)


def test_neuromorphic_estimate_by_hand(toy_neuro_target):
    g = LayerGeometry(0, "c", "conv", (4, 4, 1), (4, 4, 2), (3, 3), (1, 1), (1, 1))
    counter = ActivityCounter(
        [g], CoreSlices(((CoreSlice(0, 0, (0, 0), (0, 4), (0, 4), (0, 2)),),))
    )
    for pos in [(1, 1), (0, 0), None]:  # scanline 0, scanline 1, flush step
        x = np.zeros((4, 4, 1))
        if pos:
            x[pos] = 1
        counter.observe(x, [np.zeros(g.out_shape)])
    sched = ScanTiming(2, 1, 1, scanline_period_s=0.001)
    r = estimate_neuromorphic(counter.result(), toy_neuro_target, sched)
    # step = slowest core + 5 us barrier: 18 synops x 1 us, 8 x 1 us, then 32 neurons x 10 ns
    assert r.t_bb_s == pytest.approx((18 + 5 + 8 + 5 + 0.32 + 5) * 1e-6)
    assert r.t_bbtot_s == pytest.approx(0.002 + (8 + 5 + 0.32 + 5) * 1e-6)
    # static power of the one chip over the frame's run time, apart from E_dyn
    assert r.e_static_j == pytest.approx(toy_neuro_target.power.static_w_per_chip * r.t_bb_s)
    # 26 synops x 1 pJ + 32 neurons x 3 steps x 2 pJ; no messages leave a single layer
    assert r.e_dyn_j == pytest.approx(26e-12 + 192e-12)
    assert r.edp_js == pytest.approx(r.e_dyn_j * r.t_bbtot_s)
    assert r.synops == 26
    assert r.time_basis == "modelled"
    assert r.layers[0].synops == 26 and r.layers[0].neuron_updates == 96


def test_synaptic_memory_reads_bound_the_step(tmp_path):
    """A 2-channel conv tile holds 2 weights of 8 bits per row: one 64-bit word per 2 synops."""
    target = toy_costs(tmp_path, "reads", time_synop_ns=0.0, time_synmem_word_ns=1000.0)
    g = LayerGeometry(0, "c", "conv", (4, 4, 1), (4, 4, 2), (3, 3), (1, 1), (1, 1))
    counter = ActivityCounter(
        [g], CoreSlices(((CoreSlice(0, 0, (0, 0), (0, 4), (0, 4), (0, 2)),),))
    )
    x = np.zeros((4, 4, 1))
    x[1, 1] = 1  # 9 positions x 2 channels = 18 synops = 9 words
    counter.observe(x, [np.zeros(g.out_shape)])
    r = estimate_neuromorphic(counter.result(), target, ScanTiming(1, 1, 0, 0.001))
    assert r.t_bb_s == pytest.approx((9 + 5) * 1e-6)


def test_energy_calibration_scales_the_dynamic_energy_only(tmp_path):
    g = LayerGeometry(0, "c", "conv", (4, 4, 1), (4, 4, 2), (3, 3), (1, 1), (1, 1))
    cmap = CoreSlices(((CoreSlice(0, 0, (0, 0), (0, 4), (0, 4), (0, 2)),),))
    rows = []
    for k in (1.0, 0.5):
        counter = ActivityCounter([g], cmap)
        x = np.zeros((4, 4, 1))
        x[1, 1] = 1
        counter.observe(x, [np.zeros(g.out_shape)])
        target = toy_costs(tmp_path, f"k{k}", energy_calibration=k)
        rows.append(estimate_neuromorphic(counter.result(), target, ScanTiming(1, 1, 0, 0.001)))
    assert rows[1].e_dyn_j == pytest.approx(0.5 * (18e-12 + 32 * 2e-12))
    assert rows[0].e_dyn_j == pytest.approx(18e-12 + 32 * 2e-12)
    assert rows[1].e_static_j == pytest.approx(rows[0].e_static_j)


def test_neuromorphic_estimate_rejects_a_schedule_of_another_length(toy_neuro_target):
    g = LayerGeometry(0, "in", "input", (2, 2, 1), (2, 2, 1))
    counter = ActivityCounter(
        [g], CoreSlices(((CoreSlice(0, 0, (0, 0), (0, 2), (0, 2), (0, 1)),),))
    )
    counter.observe(np.zeros((2, 2, 1)), [np.zeros((2, 2, 1))])
    with pytest.raises(UserError, match="the run has 1 step per frame, the schedule 3"):
        estimate_neuromorphic(counter.result(), toy_neuro_target, ScanTiming(3, 1, 0, 0.01))


@pytest.fixture
def toy_gpu(tmp_path):
    path = tmp_path / "gpu.yaml"
    path.write_text(
        "name: toygpu\nkind: gpu\nsources: {s: 'made up'}\n"
        "compute:\n  time_basis: {value: modelled}\n  peak_flops: {value: 1.0e9, source: s}\n"
        "  efficiency: {value: 0.5}\n  kernel_overhead_us: {value: 5000.0}\n"
        "power:\n  dynamic_w: {value: 2.0, source: s}\n"
    )
    return load_target(path)


def test_host_streaming_and_full_scan_by_hand(toy_gpu):
    sched = ScanTiming(2, 1, 3, scanline_period_s=0.01)  # flush steps do not exist on a host
    # per update: max(4 ms, 5 ms overhead) + max(12 ms, 5 ms) = 17 ms
    r = estimate_host_streaming([1e6, 3e6], toy_gpu, sched)
    assert r.t_bb_s == pytest.approx(0.034)
    assert r.t_bbtot_s == pytest.approx(0.044)  # 10 -> 27 ms, then 27 -> 44 ms
    assert r.missed_slots == (0, 1)  # 17 ms updates in 10 ms slots
    assert r.e_dyn_j == pytest.approx(2.0 * 0.034)
    m = estimate_host_streaming([1e6, 3e6], toy_gpu, sched, measured_update_s=0.001)
    assert m.time_basis == "measured" and m.t_bbtot_s == pytest.approx(0.021)
    d = estimate_host_full_scan([1e6, 3e6], toy_gpu, sched)
    assert d.t_bbtot_s == pytest.approx(0.02 + 0.017)
    assert d.e_dyn_j == pytest.approx(2.0 * 0.017)


def test_host_target_missing_field_is_named(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: x\nkind: gpu\ncompute:\n  time_basis: {value: modelled}\n")
    with pytest.raises(UserError, match="compute.peak_flops"):
        load_target(path)


def test_shipped_host_targets_load_with_sources():
    for name in ("agx-orin-15w", "rtx2080", "cpu"):
        t = load_target(name)
        hc = t.host_cost
        assert hc.peak_flops > 0 and hc.dynamic_w > 0
        for section in ("compute", "power"):
            for key, fig in t.figures[section].items():
                assert key == "time_basis" or fig.source in t.sources, f"{name}.{key}"


def test_the_busiest_link_on_the_route_bounds_the_step(toy_neuro_target, tmp_path):
    """Chips 0, 1, 2 sit in a row of the board (its snake); a message from chip 0 to chip 2
    crosses the links 0->1 and 1->2, so 1->2 carries chip 1's messages and chip 0's."""
    target = toy_costs(tmp_path, "slowlink", chip_link_bytes_per_s=800000)  # 100 k binary/s
    a = LayerGeometry(0, "in", "input", (4, 4, 1), (4, 4, 1))
    b = LayerGeometry(1, "fc", "dense", (16,), (2,))
    cmap = CoreSlices(
        (
            (CoreSlice(0, 0, (0, 0), (0, 2), (0, 4), (0, 1)),
             CoreSlice(1, 1, (0, 0), (2, 4), (0, 4), (0, 1))),
            (CoreSlice(2, 2, (0, 0), (0, 1), (0, 1), (0, 2)),),
        )
    )  # fmt: skip
    counter = ActivityCounter([a, b], cmap)
    s = np.zeros((4, 4, 1))
    s[:2] = 1  # 8 spikes from chip 0
    s[2, 0] = 1  # 1 from chip 1
    counter.observe(s, [s, np.zeros(2)])
    counts = counter.result()
    assert counts.layers[0].chip_crossings_out[0, 0].tolist() == [8, 1, 0]
    r = estimate_neuromorphic(counts, target, ScanTiming(1, 1, 0, 0.001))
    # link 1->2 carries 8 + 1 messages at 100 k/s: 90 us, more than the dense layer's core
    # (18 synops x 1 us) plus the 5 us barrier; the per-sending-chip rule would say 80 us
    assert r.t_bb_s == pytest.approx(90e-6)
    assert [(ln["from"], ln["to"]) for ln in r.link_loads] == [(1, 2), (0, 1)]
    assert [ln["messages_per_step"] for ln in r.link_loads] == [9, 8]
    assert r.step_bound_by == {"chip link 1->2": 1}
    assert r.step_parts_us["busiest chip link 1->2"] == pytest.approx(90)


def test_no_sensor_means_no_slots_to_miss():
    p = streaming_pipeline([0.001, 0.002], final_s=0.0, scanline_period_s=0.0)
    assert p.t_bbtot_s == pytest.approx(0.003) and p.missed_slots == ()
