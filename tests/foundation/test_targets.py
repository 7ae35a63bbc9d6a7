import pytest
import yaml

from snn_deploy.errors import UserError
from snn_deploy.targets import TARGETS_DIR, known_targets, load_target


def test_loihi2_loads_with_sources():
    t = load_target("loihi2")
    assert t.kind == "neuromorphic"
    assert t.core.synmem_words == 12000
    assert t.mesh == (8, 16)
    assert t.cost.time_synop_ns == pytest.approx(0.66)
    # every figure that cites a source cites a known one, and estimates say so
    assert t.figure("cost.energy_synop_pj").estimate
    assert t.figure("cost.energy_synop_pj").source in t.sources


def test_boards_share_one_chip_description():
    chips = {name: load_target(name).board.chips for name in
             ("oheo-gulch", "kapoho-point", "hala-point", "loihi2")}  # fmt: skip
    assert chips == {"oheo-gulch": 1, "kapoho-point": 8, "hala-point": 1152, "loihi2": 8}
    ref = load_target("oheo-gulch")
    for name in ("kapoho-point", "hala-point", "loihi2"):
        t = load_target(name)
        assert (t.core, t.bits, t.cost, t.chip) == (ref.core, ref.bits, ref.cost, ref.chip)
    # no board file repeats a section of the chip file: they only name it as their base
    chip = yaml.safe_load((TARGETS_DIR / "chips" / "loihi2.yaml").read_text())
    for name in ("oheo-gulch", "kapoho-point", "hala-point", "loihi2"):
        doc = yaml.safe_load((TARGETS_DIR / f"{name}.yaml").read_text())
        assert "base" in doc
        assert not {"chip", "core", "bits", "cost", "power"} & set(doc), name
    assert "chip" in chip and "board" not in chip
    hala = load_target("hala-point")
    assert hala.usable_cores == min(1152 * 120, 140544)


def test_every_figure_of_every_target_has_a_source():
    for name in known_targets():
        t = load_target(name)
        for section, figs in t.figures.items():
            for key, fig in figs.items():
                if key == "time_basis":
                    continue
                assert fig.source in t.sources, f"{name}: {section}.{key}"


def test_missing_field_is_named(tmp_path):
    bad = tmp_path / "bad.yaml"
    src = (TARGETS_DIR / "chips" / "loihi2.yaml").read_text()
    bad.write_text(src.replace("  time_barrier_us:", "  renamed_barrier_us:")
                   + "name: bad\nboard: {chips: 1}\n")  # fmt: skip
    with pytest.raises(UserError, match="cost.time_barrier_us"):
        load_target(bad)


def test_base_overrides_field_by_field(tmp_path):
    path = tmp_path / "two.yaml"
    path.write_text("name: two\nbase: oheo-gulch\nboard: {chips: {value: 2}}\n"
                    "core: {max_neurons: {value: 100}}\n")  # fmt: skip
    t = load_target(path)
    assert t.board.chips == 2 and t.core.max_neurons == 100
    assert t.core.synmem_words == load_target("oheo-gulch").core.synmem_words
    loop = tmp_path / "loop.yaml"
    loop.write_text(f"name: loop\nbase: {loop}\n")
    with pytest.raises(UserError, match="refers back to itself"):
        load_target(loop)


def test_bad_value_is_named(tmp_path):
    path = tmp_path / "neg.yaml"
    path.write_text("name: neg\nbase: oheo-gulch\ncore: {synmem_words: {value: -1}}\n")
    with pytest.raises(UserError, match=r"core.synmem_words"):
        load_target(path)


def test_unknown_target_and_source(tmp_path):
    with pytest.raises(UserError, match="unknown target 'nope'"):
        load_target("nope")
    bad = tmp_path / "t.yaml"
    bad.write_text("name: x\nkind: gpu\nsources: {a: b}\nperf: {tops: {value: 1, source: zz}}\n")
    with pytest.raises(UserError, match="unknown source 'zz'"):
        load_target(bad)


@pytest.mark.parametrize(
    "body, field",
    [
        ("cost: {time_synop_ns: .inf}", "cost.time_synop_ns"),
        ("cost: {energy_tile_hop_pj: .nan}", "cost.energy_tile_hop_pj"),
        ("cost: {time_barrier_us: 0}", "cost.time_barrier_us"),
        ("cost: {time_synop_ns: -1}", "cost.time_synop_ns"),
        ("cost: {chip_link_bytes_per_s: 0}", "cost.chip_link_bytes_per_s"),
        ("core: {max_neurons: true}", "core.max_neurons"),
        ("board: {chips: true}", "board.chips"),
        ("chip: {mesh: [0, 0]}", "chip.mesh"),
        ("chip: {usable_neuro_cores: 200}", "chip"),
        ("bits: {weight: 0}", "bits.weight"),
        ("bits: {weight: 16}", "bits.weight"),
        ("bits: {vth: 40}", "bits.vth"),
        ("bits: {weight_exp_min: 9}", "bits"),
        ("power: {static_w_per_chip: -0.1}", "power.static_w_per_chip"),
        ("anchors: {pilotnet_lif_step_us: .inf}", "anchors.pilotnet_lif_step_us"),
    ],
)
def test_every_number_is_finite_positive_and_within_the_formats_bits(tmp_path, body, field):
    path = tmp_path / "t.yaml"
    path.write_text(f"name: t\nbase: kapoho-point\n{body}\n")
    with pytest.raises(UserError, match=f"target {path}: field '{field}"):
        load_target(path)


def test_a_per_operation_cost_of_zero_switches_that_term_off(tmp_path):
    path = tmp_path / "t.yaml"
    path.write_text(
        "name: t\nbase: kapoho-point\ncost: {time_spike_ns: 0, energy_tile_hop_pj: 0}\n"
    )
    assert load_target(path).cost.time_spike_ns == 0.0
