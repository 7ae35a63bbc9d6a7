"""Feature-vector classifiers of paper 001: the Random Forest and the MLP baseline (scikit-learn).

Each is a scikit-learn estimator on the (K, 75) segment features, label 1 = person. Both run on
one thread (``n_jobs=1``) so that their times compare with the paper's single-device figures and
are not inflated by contention on a shared machine.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ForestConfig:
    """The paper's grid-searched Random Forest (100 trees, max_depth 20, min_samples_split 5)."""

    n_estimators: int = 100
    max_depth: int = 20
    min_samples_split: int = 5

    def __post_init__(self) -> None:
        if self.n_estimators < 1 or self.max_depth < 1 or self.min_samples_split < 2:
            raise ValueError(
                "ForestConfig needs n_estimators, max_depth >= 1, min_samples_split >= 2"
            )


@dataclass(frozen=True)
class MlpConfig:
    """MLP on standardised features (the paper gives no sizes; these are ours)."""

    hidden: tuple[int, ...] = (64, 32)
    max_iter: int = 500
    alpha: float = 1e-3

    def __post_init__(self) -> None:
        if not self.hidden or min(self.hidden) < 1 or self.max_iter < 1:
            raise ValueError("MlpConfig needs hidden sizes >= 1 and max_iter >= 1")


def make_forest(config: ForestConfig, seed: int):
    from sklearn.ensemble import RandomForestClassifier

    return RandomForestClassifier(
        n_estimators=config.n_estimators,
        max_depth=config.max_depth,
        min_samples_split=config.min_samples_split,
        random_state=seed,
        n_jobs=1,
    )


def make_mlp(config: MlpConfig, seed: int):
    from sklearn.neural_network import MLPClassifier
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    return make_pipeline(
        StandardScaler(),
        MLPClassifier(
            hidden_layer_sizes=config.hidden,
            max_iter=config.max_iter,
            alpha=config.alpha,
            random_state=seed,
        ),
    )
