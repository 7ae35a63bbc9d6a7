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
bit-identical spikes and potentials.
"""

from __future__ import annotations

import math

import torch
from torch import nn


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
        alpha = ctx.alpha
        grad = alpha / 2 / (1 + (math.pi / 2 * alpha * x).square())
        return grad_out * grad, None


def spike_fn(x: torch.Tensor, alpha: float = 2.0) -> torch.Tensor:
    """``H(x)`` (1 where ``x >= 0``) with the arctangent surrogate gradient of width ``alpha``."""
    return _ATanSpike.apply(x, alpha)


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
        """Multi-step: ``x`` [B, T, ...] -> spikes [B, T, ...], starting from ``v = 0``."""
        if x.dim() < 2:
            raise ValueError(f"PLIF multi-step input needs [B, T, ...], got shape {tuple(x.shape)}")
        state = None
        spikes = []
        # unbind, not x[:, t]: its backward is one stack, not T zero-filled full-size buffers
        for x_t in x.unbind(1):
            s, state = self.step(x_t, state)
            spikes.append(s)
        return torch.stack(spikes, dim=1)

    def extra_repr(self) -> str:
        return f"threshold={self.threshold}, surrogate_alpha={self.surrogate_alpha}"
