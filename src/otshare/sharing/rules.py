"""The sharing rules and the batch distances they can use (see the package docstring)."""

from __future__ import annotations

import dataclasses
from typing import Callable, Literal, NamedTuple

import numpy as np
import ot

from otshare.ot import max_sliced_wasserstein, random_directions
from otshare.ot.sliced import sliced_from_sorted, sorted_projections

__all__ = [
    "ShareDecision",
    "SharingConfig",
    "SharingRule",
    "BatchDistance",
    "DISTANCES",
    "RULES",
    "make_rule",
]

RuleName = Literal["none", "full", "ot"]
DistanceName = Literal["sliced", "max_sliced", "sinkhorn", "exact"]
Features = Literal["obs", "position"]


class ShareDecision(NamedTuple):
    """A rule's output for one (receiver, other task) pair."""

    weight: float
    d_self: float
    d_share: float


@dataclasses.dataclass(frozen=True)
class SharingConfig:
    """Options of the ``ot`` rule (thesis Algorithm 6); the rule itself is chosen by name."""

    distance: DistanceName = "sliced"
    """Batch distance of the ot rule: sliced (SW_1, default, as the thesis), max_sliced, sinkhorn, exact (W_1)."""
    features: Features = "obs"
    """State features the distance is taken on: obs (flattened observation) or position (agent cell x, y)."""
    n_projections: int = 50
    """Random directions of the sliced distance (fresh each update, shared by D_self and D_share)."""
    sinkhorn_reg: float = 0.05
    """Sinkhorn regularisation, relative to the median pairwise cost of the anchor batch."""
    max_weight: float = 1.0
    """Upper clip of the ot weight."""

    def __post_init__(self) -> None:
        if self.distance not in DISTANCES:
            raise ValueError(
                f"sharing distance must be one of {', '.join(DISTANCES)}; got {self.distance!r}"
            )
        if self.features not in ("obs", "position"):
            raise ValueError(f"sharing features must be obs or position; got {self.features!r}")
        if self.n_projections < 1:
            raise ValueError(f"n_projections must be >= 1, got {self.n_projections}")
        if not self.sinkhorn_reg > 0:
            raise ValueError(f"sinkhorn_reg must be > 0, got {self.sinkhorn_reg}")
        if not self.max_weight > 0:
            raise ValueError(f"max_weight must be > 0, got {self.max_weight}")


SharingRule = Callable[[np.ndarray, np.ndarray, np.ndarray, np.random.Generator], ShareDecision]
BatchDistance = Callable[
    [np.ndarray, np.ndarray, np.ndarray, np.random.Generator], tuple[float, float]
]
"""``distance(anchor, positive, negative, rng) -> (D_self, D_share)`` on (B, F) float32 features."""


# --------------------------------------------------------------------------- batch distances
def _sliced(config: SharingConfig) -> BatchDistance:
    def distance(anchor, positive, negative, rng):
        theta = random_directions(config.n_projections, anchor.shape[1], rng, dtype=np.float32)
        pa = sorted_projections(anchor, theta)  # projected and sorted once for both distances
        return (
            sliced_from_sorted(pa, sorted_projections(positive, theta)),
            sliced_from_sorted(pa, sorted_projections(negative, theta)),
        )

    return distance


def _max_sliced(config: SharingConfig) -> BatchDistance:
    def distance(anchor, positive, negative, rng):
        seed = int(rng.integers(2**31))
        kw = dict(n_candidates=config.n_projections, n_iter=20, seed=seed)
        return (
            max_sliced_wasserstein(anchor, positive, **kw),
            max_sliced_wasserstein(anchor, negative, **kw),
        )

    return distance


def _sinkhorn(config: SharingConfig) -> BatchDistance:
    from otshare.ot.kernels import sinkhorn_distance_jax

    def distance(anchor, positive, negative, rng):
        del rng
        scale = float(np.median(ot.dist(anchor, anchor, metric="euclidean")))
        reg = config.sinkhorn_reg * max(scale, 1e-6)
        return (
            float(sinkhorn_distance_jax(anchor, positive, reg)),
            float(sinkhorn_distance_jax(anchor, negative, reg)),
        )

    return distance


def _exact(config: SharingConfig) -> BatchDistance:
    del config

    def distance(anchor, positive, negative, rng):
        del rng
        a = np.full(anchor.shape[0], 1.0 / anchor.shape[0])

        def w1(y):
            b = np.full(y.shape[0], 1.0 / y.shape[0])
            m = ot.dist(anchor.astype(np.float64), y.astype(np.float64), metric="euclidean")
            return float(ot.emd2(a, b, m))

        return w1(positive), w1(negative)

    return distance


DISTANCES: dict[str, Callable[[SharingConfig], BatchDistance]] = {
    "sliced": _sliced,
    "max_sliced": _max_sliced,
    "sinkhorn": _sinkhorn,
    "exact": _exact,
}


# --------------------------------------------------------------------------- rules
NAN = float("nan")


def _none(config: SharingConfig) -> SharingRule:
    def rule(anchor, positive, negative, rng):
        return ShareDecision(0.0, NAN, NAN)

    return rule


def _full(config: SharingConfig) -> SharingRule:
    def rule(anchor, positive, negative, rng):
        return ShareDecision(1.0, NAN, NAN)

    return rule


def ot_weight(d_self: float, d_share: float, max_weight: float) -> float:
    """``clip(d_self / d_share, 0, max_weight)``; ``max_weight`` when ``d_share`` is 0."""
    if d_share <= 0.0:
        return float(max_weight)
    return float(min(max(d_self / d_share, 0.0), max_weight))


def _ot(config: SharingConfig) -> SharingRule:
    distance = DISTANCES[config.distance](config)

    def rule(anchor, positive, negative, rng):
        d_self, d_share = distance(anchor, positive, negative, rng)
        return ShareDecision(ot_weight(d_self, d_share, config.max_weight), d_self, d_share)

    return rule


RULES: dict[str, Callable[[SharingConfig], SharingRule]] = {
    "none": _none,
    "full": _full,
    "ot": _ot,
}


def make_rule(name: str, config: SharingConfig = SharingConfig()) -> SharingRule:
    """The rule function called ``name`` (a key of ``RULES``), configured by ``config``."""
    if name not in RULES:
        raise ValueError(f"sharing rule must be one of {', '.join(RULES)}; got {name!r}")
    return RULES[name](config)
