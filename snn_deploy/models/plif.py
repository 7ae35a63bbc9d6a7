"""Parametric leaky integrate-and-fire neuron (SpikeClouds Eq. 2-4).

One PLIF layer holds a single trainable scalar, ``decay_logit``; its decay is
``a = sigmoid(decay_logit)`` and the neuron runs, per element and time step t::

    charge  v[t] = a * v[t-1] + (1 - a) * x[t]        (Eq. 2: the decay also scales the input)
    fire    s[t] = H(v[t] - threshold)                 (Eq. 3: H(0) = 1, i.e. v >= threshold)
    reset   v[t] = v[t] * (1 - s[t])                   (Eq. 4: hard reset to zero)

with ``v[0] = 0`` and a constant threshold (default 1.0). The Heaviside step has no useful
derivative, so backpropagation through time replaces dH/dv by a surrogate: the arctangent of
SpikingJelly, ``dH/dv ~ alpha / 2 / (1 + (pi / 2 * alpha * (v - threshold))^2)``.

Two equivalent ways to run it: multi-step (``forward`` on ``[B, T, ...]``, the training path) and
single-step (``step`` on ``[B, ...]`` with an explicit state, the streaming path, one scanline
per call). Both apply exactly the same elementwise operations in the same order, so they give
bit-identical spikes; the multi-step path is one fused autograd node with a hand-written BPTT
backward (the gradient autograd would take through ``step``, at a fraction of its memory).
"""

from __future__ import annotations

import math

import torch
from torch import nn


def _surrogate_grad(u: torch.Tensor, alpha: float) -> torch.Tensor:
    """Arctangent surrogate of dH/du (SpikingJelly's ATan)."""
    return alpha / 2 / (1 + (math.pi / 2 * alpha * u).square())


class _ATanSpike(torch.autograd.Function):
    """Heaviside forward, arctangent surrogate backward."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, alpha: float) -> torch.Tensor:  # noqa: D102
        ctx.save_for_backward(x)
        ctx.alpha = alpha
        return (x >= 0).to(x.dtype)

    @staticmethod
    def backward(ctx, grad_out: torch.Tensor):  # noqa: D102
        (x,) = ctx.saved_tensors
        return grad_out * _surrogate_grad(x, ctx.alpha), None


def spike_fn(x: torch.Tensor, alpha: float = 2.0) -> torch.Tensor:
    """``H(x)`` (1 where ``x >= 0``) with the arctangent surrogate gradient of width ``alpha``."""
    return _ATanSpike.apply(x, alpha)


class _PLIFSequence(torch.autograd.Function):
    """PLIF over a whole [B, T, ...] sequence with backpropagation through time by hand.

    With h[t] the potential before the reset (Eq. 2), s[t] = H(h[t] - th) and
    v[t] = h[t] (1 - s[t]), and g = the surrogate dH/dh at h[t] - th::

        dL/dh[t]   = dL/ds[t] g + dL/dv[t] ((1 - s[t]) - h[t] g)
        dL/dx[t]   = (1 - a) dL/dh[t]
        dL/dv[t-1] = a dL/dh[t]
        dL/da      = sum_t dL/dh[t] (v[t-1] - x[t]),   da/dlogit = a (1 - a)

    i.e. exactly the gradient autograd takes through ``PLIF.step`` (reset not detached).
    """

    @staticmethod
    def forward(ctx, x, decay_logit, threshold, alpha):  # noqa: D102
        a = torch.sigmoid(decay_logit)
        h_all = torch.empty_like(x)
        spikes = torch.empty_like(x)
        v = None
        for t in range(x.shape[1]):
            # the operations of PLIF.step, in its order: identical spikes
            h = (1 - a) * x[:, t] if v is None else a * v + (1 - a) * x[:, t]
            s = (h - threshold >= 0).to(x.dtype)
            v = h * (1 - s)
            h_all[:, t] = h
            spikes[:, t] = s
        ctx.save_for_backward(x, h_all, a)
        ctx.threshold, ctx.alpha = threshold, alpha
        return spikes

    @staticmethod
    def backward(ctx, grad_s):  # noqa: D102
        x, h_all, a = ctx.saved_tensors
        th, alpha = ctx.threshold, ctx.alpha
        grad_x = torch.empty_like(x)
        grad_a = torch.zeros((), dtype=x.dtype, device=x.device)
        grad_v = None
        for t in range(x.shape[1] - 1, -1, -1):
            h = h_all[:, t]
            u = h - th
            s = (u >= 0).to(x.dtype)
            g = _surrogate_grad(u, alpha)
            grad_h = grad_s[:, t] * g
            if grad_v is not None:
                grad_h = grad_h + grad_v * ((1 - s) - h * g)
            grad_x[:, t] = (1 - a) * grad_h
            if t > 0:
                h_prev = h_all[:, t - 1]
                v_prev = h_prev * (1 - (h_prev - th >= 0).to(x.dtype))
                grad_a = grad_a + (grad_h * (v_prev - x[:, t])).sum()
            else:
                grad_a = grad_a - (grad_h * x[:, t]).sum()
            grad_v = a * grad_h
        return grad_x, grad_a * a * (1 - a), None, None


class PLIF(nn.Module):
    """PLIF neuron layer (Eq. 2-4), shared trainable decay ``a = sigmoid(decay_logit)``.

    Args:
        init_decay: initial decay ``a`` in (0, 1); 0.5 matches SpikingJelly's ``init_tau = 2``.
        threshold: firing threshold (constant, not trained).
        surrogate_alpha: width parameter of the arctangent surrogate gradient.
    """

    def __init__(
        self, init_decay: float = 0.5, threshold: float = 1.0, surrogate_alpha: float = 2.0
    ) -> None:
        super().__init__()
        if not 0.0 < init_decay < 1.0:
            raise ValueError(f"PLIF init_decay must lie in (0, 1), got {init_decay}")
        if threshold <= 0:
            raise ValueError(f"PLIF threshold must be positive, got {threshold}")
        self.decay_logit = nn.Parameter(torch.tensor(math.log(init_decay / (1 - init_decay))))
        self.threshold = float(threshold)
        self.surrogate_alpha = float(surrogate_alpha)

    @property
    def decay(self) -> torch.Tensor:
        """The decay ``a = sigmoid(decay_logit)`` (a 0-d tensor)."""
        return torch.sigmoid(self.decay_logit)

    def step(
        self, x: torch.Tensor, state: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One time step: input ``x`` [B, ...] and potential ``state`` (None = zeros).

        Returns ``(s, v)``: the spikes of this step and the potential after the reset.
        """
        a = self.decay
        v = (1 - a) * x if state is None else a * state + (1 - a) * x
        s = spike_fn(v - self.threshold, self.surrogate_alpha)
        return s, v * (1 - s)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Multi-step: ``x`` [B, T, ...] -> spikes [B, T, ...], starting from ``v = 0``.

        One fused autograd node for the whole sequence (``_PLIFSequence``): the same
        elementwise operations as ``step`` in the same order, so the spikes are identical, with
        a hand-written BPTT backward that keeps two tensors instead of a graph of 5 T nodes.
        """
        if x.dim() < 2:
            raise ValueError(f"PLIF multi-step input needs [B, T, ...], got shape {tuple(x.shape)}")
        return _PLIFSequence.apply(x, self.decay_logit, self.threshold, self.surrogate_alpha)

    def extra_repr(self) -> str:
        return f"threshold={self.threshold}, surrogate_alpha={self.surrogate_alpha}"
