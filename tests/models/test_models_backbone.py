"""SCNet backbone: block structure, strides and taps, multi-step == single-step."""

import pytest
import torch
from torch import nn

from snn_deploy.models.backbone import SCNet, cumulative_strides


@pytest.mark.parametrize("n, taps, strides", [(5, (3, 4), (4, 8)), (7, (5, 6), (8, 16))])
def test_scnet_taps_and_strides(n, taps, strides):
    net = SCNet(1, [4] * n)
    assert net.tap_indices == taps
    assert net.tap_strides == strides
    assert cumulative_strides(n)[:5] == [2, 2, 4, 4, 8]
    for i, block in enumerate(net.blocks):
        assert isinstance(block.conv, nn.Conv2d) and block.conv.bias is None
        assert block.conv.kernel_size == (3, 3) and block.conv.padding == (1, 1)
        assert block.conv.stride == ((2, 2) if i % 2 == 0 else (1, 1))
        assert isinstance(block.bn, nn.BatchNorm2d)
        assert block.plif.decay_logit.shape == ()


def test_scnet_output_shapes_odd_grid():
    net = SCNet(2, [3, 4, 5, 6, 7])
    x = torch.rand(2, 3, 2, 37, 29)
    taps, spikes = net(x, return_all=True)
    assert [tuple(s.shape) for s in spikes] == [
        (2, 3, c, xs, ys) for c, xs, ys in net.output_shapes(37, 29)
    ]
    assert tuple(taps[0].shape) == (2, 3, 6, 10, 8)  # ceil(37/4), ceil(29/4)
    assert tuple(taps[1].shape) == (2, 3, 7, 5, 4)


def test_scnet_multi_step_equals_single_step():
    torch.manual_seed(0)
    net = SCNet(1, [8, 8, 8, 8, 8], init_decay=0.6, threshold=0.5)
    net.eval()  # BN with running statistics: both modes see the same affine map
    for block in net.blocks:
        block.bn.running_mean.uniform_(-0.2, 0.2)
        block.bn.bias.data.fill_(0.3)  # enough drive that every block fires
    x = (torch.rand(2, 10, 1, 32, 24) < 0.1).float() * 3
    with torch.no_grad():
        multi = net(x)
        state = net.initial_state()
        steps = []
        for t in range(x.shape[1]):
            taps, state = net.step(x[:, t], state)
            steps.append(taps)
    for k in range(2):
        single = torch.stack([s[k] for s in steps], dim=1)
        assert torch.equal(multi[k], single)
    assert 0 < float(multi[0].mean()) < 1, "the test input must make the taps fire, not all"
