"""Pass 5: the partitioner, alone (pure function of geometries and a target), and on netx files."""

import math
from dataclasses import replace

import pytest

from snn_deploy.compiler.partition import (
    CoreModel,
    LayerGeometry,
    mesh_position,
    partition,
    tile_load,
)
from snn_deploy.errors import UserError
from snn_deploy.targets import load_target

TARGET = load_target("loihi2")
MODEL = CoreModel.from_target(TARGET)


def conv(name, shape, in_shape, stride=(2, 2), padding=(0, 0)):
    return LayerGeometry(name, "conv", shape, in_shape, (3, 3), stride, padding)


PILOTNET = [  # lava-dl's PilotNet LIF (tutorial netx/pilotnet_snn), shapes as netx prints them
    LayerGeometry("input", "input", (200, 66, 3)),
    conv("conv1", (99, 32, 24), (200, 66, 3)),
    conv("conv2", (49, 15, 36), (99, 32, 24)),
    conv("conv3", (24, 7, 48), (49, 15, 36)),
    conv("conv4", (22, 4, 64), (24, 7, 48), (1, 2), (0, 1)),
    conv("conv5", (20, 2, 64), (22, 4, 64), (1, 1)),
    LayerGeometry("dense1", "dense", (1, 1, 100), (20, 2, 64)),
    LayerGeometry("dense2", "dense", (1, 1, 50), (1, 1, 100)),
    LayerGeometry("dense3", "dense", (1, 1, 10), (1, 1, 50)),
    LayerGeometry("dense4", "dense", (1, 1, 1), (1, 1, 10)),
]
PILOTNET_CORES = 74  # Intel's compiler, lava-dl PilotNet LIF benchmark on Loihi 2


def test_small_layer_takes_one_core():
    cm = partition([conv("c", (8, 8, 4), (16, 16, 2), padding=(1, 1))], TARGET)
    assert cm.total_cores == 1 and cm.layers[0].tile == (8, 8, 4)
    assert cm.layers[0].positions == ((0, 0, 0),)


def test_neuron_bound_layer_uses_the_fewest_cores():
    # an input layer only holds neurons: ceil(n / max(neurons per core)) cores
    layer = LayerGeometry("in", "input", (100, 100, 2))
    per_core = min(MODEL.max_neurons, MODEL.max_fan_out_axons)
    cm = partition([layer], TARGET)
    assert cm.total_cores == math.ceil(100 * 100 * 2 / per_core)
    for pos in cm.layers[0].positions:
        assert 0 <= pos[1] < 8 and 0 <= pos[2] < 16
    assert cm.layers[0].load.neurons <= per_core


def test_every_tile_respects_every_limit():
    for layer, place in zip(PILOTNET, partition(PILOTNET, TARGET).layers, strict=True):
        load = tile_load(layer, place.tile, MODEL)
        assert load.neurons <= MODEL.max_neurons
        assert load.memory_bytes <= MODEL.memory_bytes
        assert load.axons_in <= MODEL.max_fan_in_axons
        assert load.axons_out <= MODEL.max_fan_out_axons
        # and the tiles cover the layer
        assert all(g * t >= s for g, t, s in zip(place.grid, place.tile, layer.shape, strict=True))


def test_dense_layer_is_memory_bound():
    layer = LayerGeometry("d", "dense", (1, 1, 100), (20, 2, 64))
    cm = partition([layer], TARGET)
    place = cm.layers[0]
    assert place.binding == "memory" or cm.total_cores == 1
    # the dense synapses of one core are its neurons x 2560 fan-in at 8 bits
    assert place.load.synapse_bytes == place.tile[2] * 2560
    assert cm.total_cores == math.ceil(100 / place.tile[2])


def test_placement_is_a_snake_over_the_mesh_then_the_next_chip():
    assert [mesh_position(i, MODEL) for i in (0, 15, 16, 31, 32)] == [
        (0, 0, 0),
        (0, 0, 15),
        (0, 1, 15),
        (0, 1, 0),
        (0, 2, 0),
    ]
    assert mesh_position(MODEL.usable_cores_per_chip, MODEL) == (1, 0, 0)


def test_multi_chip_and_unique_positions():
    big = [LayerGeometry("in", "input", (400, 400, 8))]  # 1.28 M neurons: more than one chip
    cm = partition(big, TARGET)
    assert cm.chips_used > 1
    assert len(set(cm.layers[0].positions)) == cm.total_cores


def test_network_that_does_not_fit_names_what_overflows():
    huge = [LayerGeometry("grid", "input", (2000, 2000, 16))]
    with pytest.raises(UserError, match=r"needs \d+ neuro cores .* 8 chips x 120 .* grid"):
        partition(huge, TARGET)


def test_layer_whose_neuron_does_not_fit_is_named():
    wide = LayerGeometry("fc", "dense", (1, 1, 10), (1, 1, 200_000))
    with pytest.raises(UserError, match=r"layer fc .* one neuron does not fit a core .*memory"):
        partition([wide], TARGET)


def test_limits_come_from_the_target(tmp_path):
    text = TARGET.path.read_text().replace("max_neurons: {value: 8192", "max_neurons: {value: 1024")
    small = tmp_path / "small.yaml"
    small.write_text(text)
    layer = LayerGeometry("in", "input", (64, 64, 1))
    assert partition([layer], load_target(small)).total_cores == 4
    assert partition([layer], TARGET).total_cores == 1


def test_hops_are_short_between_neighbouring_layers():
    cm = partition(PILOTNET, TARGET)
    for place in cm.layers[:-1]:
        assert 0 <= place.mean_hops_out < sum(MODEL.mesh)


def test_pilotnet_anchor():
    """The core model against Intel's own mapping of PilotNet LIF (74 cores); docs/compiler.md
    has the per-layer comparison. The model is not fitted to it."""
    cm = partition(PILOTNET, TARGET)
    assert abs(cm.total_cores - PILOTNET_CORES) <= 0.25 * PILOTNET_CORES


def test_conv_without_weight_sharing_needs_more_cores():
    shared = MODEL
    explicit = replace(MODEL, conv_weight_sharing=False)
    layer = PILOTNET[2]
    a = tile_load(layer, (4, 15, 36), shared)
    b = tile_load(layer, (4, 15, 36), explicit)
    assert a.synapse_bytes == 3 * 3 * 24 * 36 and b.synapse_bytes == 4 * 15 * 36 * 3 * 3 * 24
