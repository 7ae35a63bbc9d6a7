"""The board as a mesh of chips, neuron updates as the chip counts them, and calibration ranges."""

from __future__ import annotations

import numpy as np
import pytest

from snn_deploy.cost.board import chip_position, chip_positions, link_incidence, route
from snn_deploy.cost.coremap import CoreSlice, CoreSlices
from snn_deploy.cost.counts import ActivityCounter
from snn_deploy.cost.estimate import chip_neuron_updates, estimate_neuromorphic
from snn_deploy.errors import UserError
from snn_deploy.netx import LayerGeometry
from snn_deploy.targets import load_target
from snn_deploy.timeline import ScanTiming


@pytest.mark.parametrize("box", [(4, 2, 1), (12, 12, 8), (3, 3, 3), (2, 3, 5), (1, 1, 1)])
def test_the_snake_visits_every_position_once_and_steps_to_a_neighbour(box):
    pos = chip_positions(int(np.prod(box)), box)
    assert len({tuple(p) for p in pos}) == len(pos)
    assert (np.abs(np.diff(pos, axis=0)).sum(axis=1) == 1).all()
    with pytest.raises(ValueError):
        chip_position(int(np.prod(box)), box)


def test_dimension_order_goes_along_x_then_y_then_z():
    box = (3, 3, 2)
    # chip 14: board row 4 (even: x runs forward, x = 2), plane 1 (its rows run back: y = 1)
    assert chip_position(14, box) == (2, 1, 1)
    links = route(0, 14, box)
    steps = [np.subtract(chip_position(b, box), chip_position(a, box)) for a, b in links]
    assert [tuple(s) for s in steps] == [(1, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
    assert route(5, 5, box) == []


def test_link_incidence_loads_every_link_of_every_route():
    box = (4, 2, 1)
    pairs = np.array([[0, 2], [1, 2], [2, 0]])
    m, links = link_incidence(pairs, box)
    assert links == sorted({*route(0, 2, box), *route(1, 2, box), *route(2, 0, box)})
    loads = np.array([8.0, 1.0, 3.0]) @ m
    assert dict(zip(links, loads.tolist(), strict=True)) == {
        (0, 1): 8, (1, 2): 9, (2, 1): 3, (1, 0): 3,
    }  # fmt: skip


def test_shipped_boards_hold_their_chips_and_a_wrong_arrangement_is_named(tmp_path):
    assert load_target("hala-point").board.box == (12, 12, 8)
    assert load_target("kapoho-point").board.box == (4, 2, 1)
    assert load_target("oheo-gulch").board.box == (1, 1, 1)
    bad = tmp_path / "b.yaml"
    bad.write_text("name: b\nbase: kapoho-point\nboard: {arrangement: {value: [3, 2, 1]}}\n")
    with pytest.raises(UserError, match="board.*arrangement .3, 2, 1. holds 6 chips, not 8"):
        load_target(bad)


def test_a_range_must_hold_its_value_and_the_ends_replace_it(tmp_path):
    t = load_target("loihi2")
    assert set(t.ranged_figures) == {
        "cost.time_synmem_word_ns", "cost.energy_calibration", "power.static_w_per_chip",
    }  # fmt: skip
    low, high = t.calibration_end("low"), t.calibration_end("high")
    fig = t.figure("cost.energy_calibration")
    assert low.cost.energy_calibration == fig.range[0] < t.cost.energy_calibration
    assert high.cost.energy_calibration == fig.range[1] > t.cost.energy_calibration
    assert low.cost.time_synop_ns == t.cost.time_synop_ns  # unranged figures stay
    bad = tmp_path / "r.yaml"
    bad.write_text("name: r\nbase: loihi2\ncost: {time_synop_ns: {value: 1, range: [2, 3]}}\n")
    with pytest.raises(UserError, match=r"cost.time_synop_ns.*low <= value"):
        load_target(bad)


def test_neuron_updates_count_the_allocated_tile_per_pass_and_each_spike():
    """A CUBA layer of 5 x 4 neurons cut into tiles of 3 x 4: the edge core holds 2 x 4 real
    neurons and is counted as a full tile, twice per step, plus one update per spike."""
    g = LayerGeometry(0, "in", "input", (5, 4, 1), (5, 4, 1))
    cmap = CoreSlices(((CoreSlice(0, 0, (0, 0), (0, 3), (0, 4), (0, 1)),
                        CoreSlice(1, 0, (0, 1), (3, 5), (0, 4), (0, 1))),))  # fmt: skip
    counter = ActivityCounter([g], cmap)
    spikes = np.zeros((5, 4, 1))
    spikes[4, 0] = spikes[4, 1] = 1  # two spikes on the edge core
    counter.observe(spikes, [spikes])
    lc = counter.result().layers[0]
    target = load_target("oheo-gulch")
    core = target.core
    assert core.neuron_passes_cuba == 2 and core.neuron_updates_per_spike_cuba == 1
    assert chip_neuron_updates(lc, target)[0, 0].tolist() == [12 * 2, 12 * 2 + 2]
    assert lc.neuron_updates.tolist() == [[20]]  # the real neurons, one update each


def test_every_modelled_figure_has_a_range_around_it():
    g = LayerGeometry(0, "c", "conv", (4, 4, 1), (4, 4, 2), (3, 3), (1, 1), (1, 1))
    counter = ActivityCounter(
        [g], CoreSlices(((CoreSlice(0, 0, (0, 0), (0, 4), (0, 4), (0, 2)),),))
    )
    x = np.zeros((4, 4, 1))
    x[1, 1] = 1
    counter.observe(x, [np.zeros(g.out_shape)])
    target = load_target("loihi2")
    r = estimate_neuromorphic(counter.result(), target, ScanTiming(1, 1, 0, 0.0))
    values = {"T_Bb": r.t_bb_s, "T_BbTot": r.t_bbtot_s, "E_dyn": r.e_dyn_j,
              "E_static": r.e_static_j, "EDP": r.edp_js}  # fmt: skip
    for name, v in values.items():
        lo, hi = r.ranges[name]
        assert lo <= v <= hi, name
    # E_dyn scales with the energy factor: its range is the factor's
    k = target.figure("cost.energy_calibration")
    assert r.ranges["E_dyn"][0] == pytest.approx(r.e_dyn_j * k.range[0] / k.value)
    assert r.ranges["E_dyn"][1] == pytest.approx(r.e_dyn_j * k.range[1] / k.value)


def test_one_rule_for_macs_over_a_frame():
    """Dense MACs per layer count the dense updates a GPU row counts (one per scanline, no
    flush steps), and expected MACs at an assumed activity are not floored, as SynOps are not."""
    from snn_deploy.cost.estimate import estimate_host_streaming

    g = LayerGeometry(0, "c", "conv", (4, 4, 1), (4, 4, 2), (3, 3), (1, 1), (1, 1),
                      in_message_bits=8)  # fmt: skip
    counter = ActivityCounter(
        [g], CoreSlices(((CoreSlice(0, 0, (0, 0), (0, 4), (0, 4), (0, 2)),),))
    )
    counter.observe_rates(0.3, [0.0], steps=3)
    counts = counter.result()
    lc = counts.layers[0]
    assert lc.macs == pytest.approx(float(lc.synops.sum())) and lc.macs % 1 != 0
    sched = ScanTiming(2, 1, 1, scanline_period_s=0.001)  # 2 scanlines + 1 flush step
    loihi = estimate_neuromorphic(counts, load_target("loihi2"), sched)
    gpu = estimate_host_streaming([g.dense_macs], load_target("rtx2080"), sched)
    assert loihi.layers[0].dense_macs == gpu.macs == 2 * g.dense_macs
    assert loihi.macs == pytest.approx(lc.macs)


def test_markdown_and_csv_print_each_range_beside_its_value():
    from snn_deploy.cost.tables import build_report, ranged, render_csv, render_markdown

    assert ranged({"value": 4.3412, "range": [2.2, 5.5]}) == "4.34 (2.2-5.5)"
    assert ranged({"value": 4.3412}) == "4.34"
    g = LayerGeometry(0, "c", "conv", (4, 4, 1), (4, 4, 2), (3, 3), (1, 1), (1, 1))
    counter = ActivityCounter(
        [g], CoreSlices(((CoreSlice(0, 0, (0, 0), (0, 4), (0, 4), (0, 2)),),))
    )
    counter.observe(np.ones((4, 4, 1)), [np.zeros(g.out_shape)])
    r = estimate_neuromorphic(counter.result(), load_target("loihi2"), ScanTiming(1, 1, 0, 0.0))
    report = build_report({"name": "n", "steps_per_frame": 1, "num_scanlines": 1}, [r])
    row = report["targets"]["loihi2"]
    lo, hi = row["E_dyn"]["range"]
    assert f"{row['E_dyn']['value']:.3g} ({lo:.3g}-{hi:.3g}) (model)" in render_markdown(report)
    header, line = render_csv(report).splitlines()[:2]
    cells = dict(zip(header.split(","), line.split(","), strict=True))
    assert float(cells["E_dyn_low_mJ"]) == pytest.approx(lo, rel=1e-5)
    assert float(cells["E_dyn_high_mJ"]) == pytest.approx(hi, rel=1e-5)


def test_a_target_without_calibration_ranges_prints_none(tmp_path):
    """A board whose file carries no range (every ranged figure given as a plain value)."""
    path = tmp_path / "flat.yaml"
    path.write_text(
        "name: flat\nbase: loihi2\ncost: {time_synmem_word_ns: {value: 15.0},"
        " energy_calibration: {value: 0.7}}\npower: {static_w_per_chip: {value: 0.3}}\n"
    )
    target = load_target(path)
    assert target.ranged_figures == []
    g = LayerGeometry(0, "in", "input", (2, 2, 1), (2, 2, 1))
    counter = ActivityCounter(
        [g], CoreSlices(((CoreSlice(0, 0, (0, 0), (0, 2), (0, 2), (0, 1)),),))
    )
    counter.observe(np.zeros((2, 2, 1)), [np.ones((2, 2, 1))])
    r = estimate_neuromorphic(counter.result(), target, ScanTiming(1, 1, 0, 0.0))
    assert r.ranges == {} and r.e_dyn_j > 0
