"""PLIF neuron: Eq. 2-4 by hand, multi-step == single-step, surrogate gradients."""

import math

import pytest
import torch

from snn_deploy.models.plif import PLIF, spike_fn


def test_plif_equations_by_hand():
    plif = PLIF(init_decay=0.75, threshold=1.0)
    assert math.isclose(float(plif.decay), 0.75, rel_tol=1e-6)
    x = torch.tensor([[1.0], [2.0], [0.0], [4.0], [0.0]]).T.reshape(1, 5, 1)  # [B=1, T=5, 1]
    s = plif(x).reshape(-1).tolist()
    # v1 = 0.25*1 = 0.25; v2 = 0.75*0.25 + 0.25*2 = 0.6875; v3 = 0.515625;
    # v4 = 0.75*0.515625 + 1 = 1.38671875 -> spike, reset to 0; v5 = 0
    assert s == [0.0, 0.0, 0.0, 1.0, 0.0]
    v = None
    potentials = []
    for t in range(5):
        _, v = plif.step(x[:, t], v)
        potentials.append(float(v))
    assert potentials == pytest.approx([0.25, 0.6875, 0.515625, 0.0, 0.0])


def test_plif_fires_at_threshold_exactly():
    plif = PLIF(init_decay=0.5, threshold=1.0)
    s, v = plif.step(torch.tensor([2.0]))  # v = 0.5 * 2 = 1.0 >= threshold
    assert s.item() == 1.0 and v.item() == 0.0


def test_plif_multi_step_equals_single_step():
    torch.manual_seed(0)
    plif = PLIF(init_decay=0.3, threshold=0.7)
    x = torch.randn(3, 12, 4, 5, 6) * 2
    multi = plif(x)
    state, singles = None, []
    for t in range(x.shape[1]):
        s, state = plif.step(x[:, t], state)
        singles.append(s)
    assert torch.equal(multi, torch.stack(singles, 1))
    assert 0 < float(multi.mean()) < 1


def test_plif_surrogate_gradient_reaches_input_and_decay():
    plif = PLIF()
    x = torch.randn(2, 6, 8, requires_grad=True)
    plif(x).sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all() and x.grad.abs().sum() > 0
    assert plif.decay_logit.grad is not None and plif.decay_logit.grad.abs() > 0


def test_spike_fn_surrogate_is_atan_derivative():
    x = torch.tensor([0.0, 0.5, -1.0], requires_grad=True)
    spike_fn(x, 2.0).sum().backward()
    expected = 2.0 / 2 / (1 + (math.pi / 2 * 2.0 * x.detach()) ** 2)
    assert torch.allclose(x.grad, expected)


@pytest.mark.parametrize("bad", [{"init_decay": 0.0}, {"init_decay": 1.0}, {"threshold": 0.0}])
def test_plif_rejects_bad_settings(bad):
    with pytest.raises(ValueError):
        PLIF(**bad)


def test_fused_bptt_gradient_equals_autograd_through_steps():
    torch.manual_seed(4)
    plif = PLIF(init_decay=0.4, threshold=0.8)
    x = torch.randn(2, 9, 3, 5, requires_grad=True)
    weight = torch.randn(2, 9, 3, 5)  # a loss that weighs every step differently
    (plif(x) * weight).sum().backward()
    fused_x, fused_a = x.grad.clone(), plif.decay_logit.grad.clone()
    x.grad = None
    plif.decay_logit.grad = None
    state, out = None, []
    for t in range(x.shape[1]):
        s, state = plif.step(x[:, t], state)
        out.append(s)
    (torch.stack(out, 1) * weight).sum().backward()
    assert torch.allclose(fused_x, x.grad, atol=1e-6)
    assert torch.allclose(fused_a, plif.decay_logit.grad, rtol=1e-5, atol=1e-6)
