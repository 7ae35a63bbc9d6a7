"""A small PointNet (Qi et al. 2017) on raw segment points: paper 001's deep comparison model.

Input per segment: ``num_points`` points resampled from the segment (seeded), in a view-aligned
frame: x, y relative to the segment centroid and rotated so that the sensor-to-centroid direction
is +x; z the height above the local ground (absolute height tells a person from a table), and the
reflectivity. Network: a shared per-point MLP (4 -> widths) with batch norm and ReLU, max-pool over
points, then a two-layer head to 2 classes. No input/feature transform nets: segments are already
gravity-aligned and view-aligned, and the model is meant to be small. Trained with Adam on
class-weighted cross entropy, on one CPU thread.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PointNetConfig:
    """Size and training schedule of the small PointNet."""

    num_points: int = 64
    widths: tuple[int, ...] = (32, 64, 128)
    head: int = 64
    epochs: int = 20
    batch_size: int = 64
    lr: float = 3e-3

    def __post_init__(self) -> None:
        if self.num_points < 1 or self.epochs < 1 or self.batch_size < 2 or self.head < 1:
            raise ValueError("PointNetConfig sizes must be positive (batch_size >= 2)")
        if not self.widths or min(self.widths) < 1 or self.lr <= 0:
            raise ValueError("PointNetConfig.widths must be positive and lr > 0")


def canonical_points(
    xyz: np.ndarray, reflectivity: np.ndarray, height: np.ndarray, num_points: int, seed: int
) -> np.ndarray:
    """(num_points, 4) float32 network input of one segment (see module doc)."""
    n = len(xyz)
    rng = np.random.default_rng(seed)
    idx = rng.choice(n, size=num_points, replace=n < num_points)
    centre = xyz[:, :2].mean(axis=0)
    angle = float(np.arctan2(centre[1], centre[0]))
    c, s = np.cos(angle), np.sin(angle)
    d = xyz[idx, :2] - centre
    local = np.stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c], axis=1)
    return np.concatenate([local, height[idx, None], reflectivity[idx, None]], axis=1).astype(
        np.float32
    )


def _network(config: PointNetConfig):
    import torch.nn as nn

    class TinyPointNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            layers, prev = [], 4
            for w in config.widths:
                layers += [nn.Conv1d(prev, w, 1), nn.BatchNorm1d(w), nn.ReLU()]
                prev = w
            self.shared = nn.Sequential(*layers)
            self.head = nn.Sequential(
                nn.Linear(prev, config.head), nn.ReLU(), nn.Linear(config.head, 2)
            )

        def forward(self, x):  # x: (B, P, 4)
            return self.head(self.shared(x.transpose(1, 2)).amax(dim=2))

    return TinyPointNet()


class PointNetClassifier:
    """fit / predict on (K, P, 4) point sets, the interface of the scikit-learn models."""

    def __init__(self, config: PointNetConfig, seed: int) -> None:
        self.config = config
        self.seed = seed
        self.net = None

    def fit(self, x: np.ndarray, y: np.ndarray) -> PointNetClassifier:
        import torch

        torch.set_num_threads(1)
        y = np.asarray(y, dtype=np.int64)
        counts = np.bincount(y, minlength=2).astype(np.float64)
        weight = torch.tensor(counts.sum() / (2 * np.maximum(counts, 1)), dtype=torch.float32)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            net = _network(self.config)
        gen = torch.Generator().manual_seed(self.seed)
        opt = torch.optim.Adam(net.parameters(), lr=self.config.lr)
        loss_fn = torch.nn.CrossEntropyLoss(weight=weight)
        xt, yt = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)), torch.from_numpy(y)
        bs = self.config.batch_size
        net.train()
        for _ in range(self.config.epochs):
            perm = torch.randperm(len(xt), generator=gen)
            for start in range(0, len(xt), bs):
                batch = perm[start : start + bs]
                if len(batch) < 2:  # batch norm needs two samples
                    continue
                opt.zero_grad()
                loss_fn(net(xt[batch]), yt[batch]).backward()
                opt.step()
        net.eval()
        self.net = net
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        import torch

        if self.net is None:
            raise RuntimeError("PointNetClassifier.predict before fit")
        if len(x) == 0:
            return np.zeros(0, dtype=np.int64)
        with torch.no_grad():
            logits = self.net(torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)))
        return logits.argmax(dim=1).numpy().astype(np.int64)
