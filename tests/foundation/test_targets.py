import pytest

from snn_deploy.errors import UserError
from snn_deploy.targets import CoreLimits, load_target


def test_loihi2_loads_with_sources():
    t = load_target("loihi2")
    assert t.kind == "neuromorphic"
    assert t.core_limits.max_neurons == 8192
    assert t.mesh == (8, 16)
    assert t.neuro_cost.time_synop_ns == pytest.approx(0.66)
    # every figure that cites a source cites a known one, and estimates say so
    assert t.figure("cost.energy_synop_pj").estimate
    assert t.figure("cost.energy_synop_pj").source in t.sources


def test_missing_field_is_named(tmp_path):
    src = load_target("loihi2").path.read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(src.replace("  time_barrier_us:", "  renamed_barrier_us:"))
    with pytest.raises(UserError, match="cost.time_barrier_us"):
        load_target(bad)


def test_unknown_target_and_source(tmp_path):
    with pytest.raises(UserError, match="unknown target 'nope'"):
        load_target("nope")
    bad = tmp_path / "t.yaml"
    bad.write_text("name: x\nkind: gpu\nsources: {a: b}\nperf: {tops: {value: 1, source: zz}}\n")
    with pytest.raises(UserError, match="unknown source 'zz'"):
        load_target(bad)


def test_core_limits_fits_names_each_overflow():
    lim = CoreLimits(
        max_neurons=10,
        memory_bytes=100,
        neuron_state_bytes=6,
        max_fan_in_axons=5,
        max_fan_out_axons=5,
    )
    assert lim.fits(10, 100, 5, 5)
    v = lim.violations(11, 101, 6, 6)
    assert len(v) == 4 and "neurons 11 > 10" in v[0]
