"""Pass 5: the partitioner, alone (pure function of geometries and a target), and on netx files.

The register and hop checks use oracles written here from the core model's definition
(explicit enumeration of each core's neurons, weight rows and connections), not the
partitioner's own functions."""

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from snn_deploy.compiler.partition import CoreMap, mesh_position, partition
from snn_deploy.errors import UserError
from snn_deploy.netx import LayerGeometry as Geometry
from snn_deploy.targets import load_target

TARGET = load_target("loihi2")
CORE = TARGET.core


def geom(name, kind, shape, in_shape=None, kernel=(1, 1), stride=(1, 1), padding=(0, 0),
                  groups=1, on_cores=True):  # fmt: skip
    """A layer as netx prints it: ``shape`` (x, y, f) (a dense layer (1, 1, n)), ``in_shape`` what
    its synapses receive (None for an input layer)."""
    out = shape if kind != "dense" else (shape[2],)
    inp = (
        shape if in_shape is None else (in_shape if kind != "dense" else (int(np.prod(in_shape)),))
    )
    return Geometry(0, name, kind, tuple(inp), tuple(out), kernel, stride, padding,
                    groups=groups, on_cores=on_cores)  # fmt: skip


def conv(name, shape, in_shape, stride=(2, 2), padding=(0, 0), groups=1):
    return geom(name, "conv", shape, in_shape, (3, 3), stride, padding, groups=groups)


PILOTNET = [  # lava-dl's PilotNet LIF (tutorial netx/pilotnet_snn), shapes as netx prints them
    geom("input", "input", (200, 66, 3)),
    conv("conv1", (99, 32, 24), (200, 66, 3)),
    conv("conv2", (49, 15, 36), (99, 32, 24)),
    conv("conv3", (24, 7, 48), (49, 15, 36)),
    conv("conv4", (22, 4, 64), (24, 7, 48), (1, 2), (0, 1)),
    conv("conv5", (20, 2, 64), (22, 4, 64), (1, 1)),
    geom("dense1", "dense", (1, 1, 100), (20, 2, 64)),
    geom("dense2", "dense", (1, 1, 50), (1, 1, 100)),
    geom("dense3", "dense", (1, 1, 10), (1, 1, 50)),
    geom("dense4", "dense", (1, 1, 1), (1, 1, 10)),
]
INTEL_CORES = [13, 25, 13, 3, 3, 2, 12, 1, 1, 1]  # Intel's compiler log, same order


def board(tmp_path, **core):
    """loihi2 with some ``core`` limits replaced (a file whose base is loihi2)."""
    body = "".join(f"  {k}: {{value: {v}}}\n" for k, v in core.items())
    path = tmp_path / "small.yaml"
    path.write_text(f"name: small\nbase: {TARGET.path}\ncore:\n{body}")
    return load_target(path)


# -- oracles -------------------------------------------------------------------------------
def boxes(shape, tile):
    """Every core's (x, y, f) ranges, tiles in (x, y, f) order."""
    r = [[(a, min(n, a + t)) for a in range(0, n, t)] for n, t in zip(shape, tile, strict=True)]
    return list(itertools.product(*r))


def oracle_synmem_words(layer, box, core, bits=8):
    """SynMem words of one core, enumerated: one row per (group, kernel tap, input channel) the
    core's channels read, or per input of a dense layer; a row packs its weights into words."""
    (f0, f1) = box[2]
    word = core.synmem_word_bits
    if layer.kind == "input":
        return 0
    if layer.kind == "dense":
        n = (box[0][1] - box[0][0]) * (box[1][1] - box[1][0]) * (f1 - f0)
        return sum(
            math.ceil(n * core.dense_synapse_bits / word) for _ in range(layer.input_neurons)
        )
    cin_g = layer.in_shape[2] // layer.groups
    cout_g = layer.shape[2] // layer.groups
    per_row = {}
    for c in range(f0, f1):
        g = c // cout_g
        for ky, kx, ci in itertools.product(range(layer.kernel[1]), range(layer.kernel[0]),
                                            range(cin_g)):  # fmt: skip
            per_row[(g, ky, kx, ci)] = per_row.get((g, ky, kx, ci), 0) + 1
    return sum(math.ceil(n * bits / word) for n in per_row.values())


def test_every_tile_respects_every_limit():
    for layer, place in zip(PILOTNET, partition(PILOTNET, TARGET).layers, strict=True):
        cover = np.zeros(layer.shape, np.int32)
        bxs = boxes(layer.shape, place.tile)
        assert len(bxs) == place.num_cores
        for (x0, x1), (y0, y1), (f0, f1) in bxs:
            cover[x0:x1, y0:y1, f0:f1] += 1
            assert cover[x0:x1, y0:y1, f0:f1].size <= CORE.max_neurons
            words = oracle_synmem_words(layer, ((x0, x1), (y0, y1), (f0, f1)), CORE)
            assert words <= CORE.synmem_words, (layer.name, words)
            if layer.kind == "dense":
                assert layer.input_neurons <= CORE.max_axon_in
        assert cover.min() == 1 and cover.max() == 1  # the tiles cover the layer exactly once
        # the busiest core's reported registers are what the oracle finds for the first tile
        assert place.registers.synapses == oracle_synmem_words(layer, bxs[0], CORE)
        assert place.registers.neurons == math.prod(b - a for a, b in bxs[0])


@pytest.mark.parametrize(
    "layer, synmem",
    [
        (conv("c", (16, 12, 8), (33, 25, 6)), 200),
        (conv("g", (12, 12, 16), (12, 12, 16), (1, 1), (1, 1), groups=4), 200),
        (conv("g2", (8, 8, 16), (8, 8, 16), (1, 1), (1, 1), groups=2), 400),
        (geom("in", "input", (40, 10, 3)), 200),
        (geom("d", "dense", (1, 1, 40), (1, 1, 60)), 200),
    ],
)
def test_search_against_brute_force_on_small_layers(tmp_path, layer, synmem):
    """Every tile (x in powers of two, any y and f) checked by the oracle: the chosen one fits,
    uses at most twice the fewest cores any fitting tile needs, and doubling its columns breaks
    a limit. (Splits of f by the ratio may overshoot, as Intel's do: its 2560-input dense layer
    takes 12 cores where 7 would hold it.)"""
    small = board(tmp_path, max_neurons=96, synmem_words=synmem, conv_synapse_words=synmem)
    core = small.core

    def fits(tile):
        return all(
            math.prod(b - a for a, b in bx) <= core.max_neurons
            and oracle_synmem_words(layer, bx, core) <= synmem
            for bx in boxes(layer.shape, tile)
        )

    x, y, f = layer.shape
    xs = [1 << k for k in range(x.bit_length()) if 1 << k <= x] if layer.kind != "dense" else [1]
    best = min(
        math.prod(math.ceil(s / t) for s, t in zip(layer.shape, tile, strict=True))
        for tile in itertools.product(xs, range(1, y + 1), range(1, f + 1))
        if fits(tile)
    )
    place = partition([layer], small).layers[0]
    assert fits(place.tile)
    first = boxes(layer.shape, place.tile)[0]
    assert place.registers.synapses == oracle_synmem_words(layer, first, core)
    assert best <= place.num_cores <= 2 * best
    tx, ty, tf = place.tile
    if layer.kind != "dense" and tx < max(xs):
        assert not fits((2 * tx, ty, tf))


DILATED = Geometry(0, "d1", "conv", (12, 10, 2), (8, 6, 4), (3, 3), dilation=(2, 2))


@pytest.mark.parametrize(
    "second",
    [conv("c1", (5, 4, 4), (12, 10, 2)), DILATED],
    ids=["strided", "dilated"],
)
def test_hops_are_short_between_neighbouring_layers(tmp_path, second):
    """Mean mesh hops per connected (source core, destination core) pair, from an explicit walk
    over every destination neuron's synapses (dilation included), against what the partitioner
    records."""
    small = board(tmp_path, max_neurons=40)
    net = [
        geom("in", "input", (12, 10, 2)),
        second,
        geom("fc", "dense", (1, 1, 30), second.out_shape),
    ]
    cm = partition(net, small)
    for i in range(len(net) - 1):
        src, dst, g = cm.layers[i], cm.layers[i + 1], net[i + 1]
        s_owner = np.empty(src.shape, np.int64)
        for k, ((x0, x1), (y0, y1), (f0, f1)) in enumerate(boxes(src.shape, src.tile)):
            s_owner[x0:x1, y0:y1, f0:f1] = k
        pairs = set()
        for d, ((x0, x1), (y0, y1), _f) in enumerate(boxes(dst.shape, dst.tile)):
            for ox, oy in itertools.product(range(x0, x1), range(y0, y1)):
                if g.kind == "dense":
                    pairs |= {(int(s), d) for s in np.unique(s_owner)}
                    continue
                for kx, ky in itertools.product(range(g.kernel[0]), range(g.kernel[1])):
                    ix = ox * g.stride[0] - g.padding[0] + kx * g.dilation[0]
                    iy = oy * g.stride[1] - g.padding[1] + ky * g.dilation[1]
                    if 0 <= ix < src.shape[0] and 0 <= iy < src.shape[1]:
                        pairs |= {(int(s), d) for s in np.unique(s_owner[ix, iy, :])}
        hops = [
            abs(src.positions[s][1] - dst.positions[d][1])
            + abs(src.positions[s][2] - dst.positions[d][2])
            for s, d in pairs
        ]
        assert src.mean_hops_out == pytest.approx(np.mean(hops))
        assert src.mean_hops_out < sum(small.mesh) / 2  # neighbours, not across the chip


def test_small_layer_takes_one_core():
    cm = partition([conv("c", (8, 8, 4), (16, 16, 2), padding=(1, 1))], TARGET)
    assert cm.total_cores == 1 and cm.layers[0].tile == (8, 8, 4)
    assert cm.layers[0].positions == ((0, 0, 0),)


def test_columns_are_cut_in_powers_of_two():
    # 20 columns would fit one core (2560 neurons), but tiles are cut in powers of two
    place = partition([PILOTNET[5]], TARGET).layers[0]
    assert place.tile == (16, 2, 64) and place.num_cores == 2


def test_dense_layer_is_split_by_the_synmem_ratio():
    """The 2560-input dense layer: 1 core needs 2560 x 25 words (ratio 6 over 12000), 17 neurons
    still need 2560 x 5, so 9 neurons per core: 12 cores, as in Intel's log."""
    place = partition([PILOTNET[6]], TARGET).layers[0]
    assert place.tile == (1, 1, 9) and place.num_cores == 12
    assert place.registers.synapses == 2560 * 3
    assert place.binding == "SynMem 64.0 %"  # 7680 of the core's 12000 words, as conv layers say


def test_pilotnet_per_layer_against_intels_compiler():
    """The calibration anchor: every layer within 25 % (or 1 core) of Intel's, total within 10 %."""
    cm = partition(PILOTNET, TARGET)
    ours = [p.num_cores for p in cm.layers]
    assert all(abs(o - t) <= max(1, 0.25 * t) for o, t in zip(ours, INTEL_CORES, strict=True)), ours
    assert abs(cm.total_cores - 74) <= 7.4


def test_placement_is_a_snake_over_the_mesh_then_the_next_chip():
    per_chip, mesh = TARGET.chip.usable_neuro_cores, TARGET.mesh
    assert [mesh_position(i, per_chip, mesh) for i in (0, 15, 16, 31, 32)] == [
        (0, 0, 0),
        (0, 0, 15),
        (0, 1, 15),
        (0, 1, 0),
        (0, 2, 0),
    ]
    assert mesh_position(per_chip, per_chip, mesh) == (1, 0, 0)


def test_multi_chip_crossings_and_unique_positions():
    big = [geom("in", "input", (512, 400, 3)), conv("c", (255, 199, 8), (512, 400, 3))]
    cm = partition(big, TARGET)
    assert cm.chips_used > 1
    positions = [p for layer in cm.layers for p in layer.positions]
    assert len(set(positions)) == cm.total_cores
    assert cm.layers[0].chip_crossings_out > 0


def test_boards_differ_only_in_their_chips():
    net = [geom("in", "input", (512, 400, 3))]  # (32, 37, 3) tiles: 16 x 11 = 176 cores
    kapoho = partition(net, load_target("kapoho-point"))
    assert kapoho.total_cores == partition(net, TARGET).total_cores == 176
    with pytest.raises(UserError, match=r"oheo-gulch has 1 chip x 120"):
        partition(net, load_target("oheo-gulch"))


def test_network_that_does_not_fit_names_each_layers_cores():
    huge = [geom("grid", "input", (2048, 2000, 16))]
    with pytest.raises(UserError, match=r"needs \d+ neuro cores .* 8 chips x 120 .* grid \d+"):
        partition(huge, TARGET)


def test_layer_whose_neuron_does_not_fit_names_the_register():
    wide = geom("fc", "dense", (1, 1, 10), (1, 1, 20_000))
    with pytest.raises(
        UserError, match=r"layer fc .* one neuron does not fit a core .*AxonIn 20000 > 4096"
    ):
        partition([wide], TARGET)


def test_limits_come_from_the_target(tmp_path):
    layer = geom("in", "input", (64, 64, 1))
    assert partition([layer], board(tmp_path, max_neurons=1024)).total_cores == 4
    assert partition([layer], TARGET).total_cores == 2  # 64 x 64 > 3584 neurons


def test_input_adapter_layer_takes_no_core():
    adapter = geom("in", "input", (17, 9, 3), on_cores=False)
    cm = partition([adapter, conv("c", (8, 4, 8), (17, 9, 3))], TARGET)
    assert [p.num_cores for p in cm.layers] == [0, 1]


def test_partition_is_deterministic():
    assert partition(PILOTNET, TARGET).as_dict() == partition(PILOTNET, TARGET).as_dict()


@pytest.fixture
def lava_dl_gts():
    import site

    for sp in site.getsitepackages():
        p = Path(sp) / "tests/lava/lib/dl/netx/gts"
        if p.is_dir():
            return p
    pytest.skip("lava-dl's test vectors are not installed")


def test_pilotnet_netx_files(lava_dl_gts):
    """lava-dl's PilotNet-LIF and the tutorial's PilotNet-SDNN (input through an adapter)."""
    from snn_deploy.compiler.netx_layers import read_netx_layers

    layers, _ = read_netx_layers(lava_dl_gts / "pilotnet_lif" / "network.net")
    ours = [p.num_cores for p in partition(layers, TARGET).layers]
    assert all(abs(o - t) <= max(1, 0.25 * t) for o, t in zip(ours, INTEL_CORES, strict=True)), ours
    sdnn = Path(__file__).resolve().parents[1] / "data" / "pilotnet_sdnn_200x66.net"
    layers, _ = read_netx_layers(sdnn)
    assert abs(partition(layers, TARGET).total_cores - 61) <= 6


def test_core_map_document_reads_back_as_the_same_core_map():
    """The manifest's ``core_map`` (``as_dict``) reads back into the partitioner's typed record
    that wrote it; a malformed layer is a ``UserError`` naming it."""
    cm = partition(PILOTNET, TARGET)
    doc = cm.as_dict()
    back = CoreMap.from_dict(doc)
    assert back.as_dict() == doc
    assert (
        back.layers[1].positions == cm.layers[1].positions
        and back.layers[1].tile == cm.layers[1].tile
    )
    del doc["layers"][2]["tile"]
    with pytest.raises(UserError, match=f"layer {cm.layers[2].name}: malformed"):
        CoreMap.from_dict(doc)
    with pytest.raises(UserError, match="no 'layers' list"):
        CoreMap.from_dict({"target": "loihi2"})
