"""The emitted backbone.net on Lava's CPU backend equals the compiler's integer reference.

One Lava run of the tiny deployment, two frames back to back with the manifest's schedule
(reset interval, tap windows): every layer's spikes inside its window must equal, bit for bit,
the delay-free fixed-point forward over the frame's T scanlines, so the spike sums the host gets
are those of the quantised torch-side model.
"""

import numpy as np
import pytest
from compiler_fixtures import random_density

from snn_deploy.compiler.importer import import_checkpoint
from snn_deploy.compiler.passes.fuse_bn import fuse_bn
from snn_deploy.compiler.passes.map_neurons import map_neurons
from snn_deploy.compiler.passes.quantise import quantise
from snn_deploy.compiler.reference import fixed_forward, quantised_input
from snn_deploy.deploy import load_deployment
from snn_deploy.targets import load_target


@pytest.mark.lava
def test_lava_runs_backbone_net_bit_exactly(tiny_checkpoint, tiny_deploy):
    from lava.lib.dl import netx
    from lava.magma.core.run_conditions import RunSteps
    from lava.magma.core.run_configs import Loihi2SimCfg
    from lava.proc.io.sink import RingBuffer as Sink
    from lava.proc.io.source import RingBuffer as Source

    dep = load_deployment(tiny_deploy)
    graph = quantise(
        map_neurons(fuse_bn(import_checkpoint(str(tiny_checkpoint)).graph)), load_target("loihi2")
    )
    sch = dep.schedule
    frames, steps = 2, sch.num_steps
    payload = random_density((frames, sch.num_scanlines, 1, 16, 12), seed=5, rate=0.3)
    want = fixed_forward(graph, payload).spikes
    q = quantised_input(graph, payload).numpy()  # [F, T, C, X, Y]
    data = np.zeros((*dep.input_shape, frames * steps), dtype=np.int32)
    for f in range(frames):
        for t in range(sch.num_scanlines):
            data[..., f * steps + t] = q[f, t].transpose(1, 2, 0)

    net = netx.hdf5.Network(**dep.netx_network_kwargs())
    source = Source(data=data)
    source.s_out.connect(net.inp)
    sinks = []
    for layer in net.layers:
        sink = Sink(shape=layer.out.shape, buffer=frames * steps)
        layer.out.connect(sink.a_in)
        sinks.append(sink)
    try:
        net.run(
            condition=RunSteps(num_steps=frames * steps),
            run_cfg=Loihi2SimCfg(select_tag="fixed_pt"),
        )
        got = [s.data.get() for s in sinks]
    finally:
        net.stop()
    delays = sch.layer_delays
    for k, spikes in enumerate(got):
        ref = want[k].numpy()  # [F, T, C, X, Y]
        assert ref.sum() > 0, f"layer {k} of the fixture never spikes"
        for f in range(frames):
            window = spikes[..., f * steps + delays[k] : f * steps + delays[k] + sch.num_scanlines]
            assert np.array_equal(window.astype(np.int64), ref[f].transpose(2, 3, 1, 0)), (k, f)
    for tap, (start, stop) in zip(dep.taps, sch.tap_windows, strict=True):
        k = tap.layer
        sums = got[k][..., start:stop].sum(-1)  # frame 0 spike sums, Lava (x, y, f)
        assert np.array_equal(sums, want[k][0].sum(0).numpy().transpose(1, 2, 0))
