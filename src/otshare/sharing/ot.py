"""``ot``: thesis Algorithm 6. ``w = clip(D_self / D_share, 0, max_weight)`` with ``D_self =
D(own, own_second)`` and ``D_share = D(own, shared)``; ``D`` is selectable (:data:`DISTANCES`,
the batched distances of :mod:`otshare.ot.batched`). The clip at ``max_weight = 1`` by default
keeps a shared batch from counting more than an own batch when, by sampling noise, the other
task's batch is closer than the agent's second own batch; ``D_share = 0`` gives ``max_weight``.

With ``normalise="partners"`` the rule keeps a state, the running mean of each (receiver,
partner) pair's thesis weight (:class:`PairHistory`), and divides each weight by the receiver's
best partner so far (:func:`partner_normalised`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Literal, NamedTuple

import numpy as np

from otshare import checks
from otshare.errors import UserError
from otshare.sharing.protocol import FusedRule, RuleEntry, RuleInputs, ShareDecision

# POT, otshare.ot and JAX are imported when a rule is made or run: the command line builds
# OTConfig without them (``otshare --help`` stays fast).

__all__ = ["DISTANCES", "OT", "OTConfig", "OTRule", "PairHistory", "fold_history", "ot_fused",
           "ot_weight", "ot_weight_jax", "partner_normalised"]

DistanceName = Literal["sliced", "max_sliced", "sinkhorn", "exact"]
Features = Literal["obs", "position"]
Normalise = Literal["none", "partners"]
DISTANCE_NAMES = ("sliced", "max_sliced", "sinkhorn", "exact")


@dataclasses.dataclass(frozen=True)
class OTConfig:
    """Options of the ``ot`` rule (thesis Algorithm 6); the rule itself is chosen by name."""

    distance: DistanceName = "sliced"
    """Batch distance of the ot rule: sliced (SW_1, default, as the thesis), max_sliced, sinkhorn, exact (W_1)."""
    features: Features = "obs"
    """State features the distance is taken on: obs (flattened observation) or position (agent cell x, y)."""
    n_projections: int = 50
    """Random directions of the sliced distance (fresh each update, shared by D_self and D_share)."""
    sinkhorn_reg: float = 0.05
    """Sinkhorn regularisation, relative to the median pairwise cost of the own batch."""
    max_weight: float = 1.0
    """Upper clip of the ot weight."""
    direction_pool: int = 0
    """0: fresh sliced directions every update (thesis); N > 0: pick them from N unit vectors drawn once per run (faster)."""
    normalise: Normalise = "none"
    """none: the thesis weight; partners: the weight divided by the receiver's largest running-mean weight over its partners, so its nearest partner counts max_weight (docs/train.md)."""

    def __post_init__(self) -> None:
        if not checks.active():  # parsing the command line: checked once parsed
            return
        if self.distance not in DISTANCE_NAMES:
            raise UserError(
                f"sharing distance must be one of {', '.join(DISTANCE_NAMES)}; "
                f"got {self.distance!r}")
        if self.features not in ("obs", "position"):
            raise UserError(f"sharing features must be obs or position; got {self.features!r}")
        if self.n_projections < 1:
            raise UserError(f"n_projections must be >= 1, got {self.n_projections}")
        if not self.sinkhorn_reg > 0:
            raise UserError(f"sinkhorn_reg must be > 0, got {self.sinkhorn_reg}")
        if not self.max_weight > 0:
            raise UserError(f"max_weight must be > 0, got {self.max_weight}")
        if self.direction_pool < 0:
            raise UserError(f"direction_pool must be >= 0, got {self.direction_pool}")
        if self.normalise not in ("none", "partners"):
            raise UserError(f"ot normalise must be none or partners; got {self.normalise!r}")


# --------------------------------------------------------------------------- distances
BatchDistance = Callable[
    [np.ndarray, np.ndarray, np.ndarray, np.random.Generator], tuple[np.ndarray, np.ndarray]
]
"""``distance(own, own_second, shared, rng) -> (D_self, D_share)``, (P, B, F) in, (P,) out for P pairs."""

POOL_FLOATS = 1 << 24  # cap of a direction pool: 64 MiB of float32, whatever the feature size


def direction_source(
    config: OTConfig,
) -> Callable[[int, np.random.Generator], tuple[np.ndarray, np.ndarray]]:
    """``draw(d, rng) -> (g, norms)``: ``L`` directions as columns of ``g`` (d, L), not yet
    normalised, and their lengths (L,); ``g / norms`` is uniform on the unit sphere.

    By default (``direction_pool=0``, the thesis's Algorithm 5) every update draws fresh
    Gaussian columns; :func:`otshare.ot.batched.batch_sliced` divides by their norms after it
    has reduced each direction's problem to one number. With ``direction_pool=N`` the
    directions of an update are ``L`` distinct columns picked at random from ``N`` unit vectors
    drawn once (lazily, from the run's generator, at most 64 MiB), with norms 1: still uniform
    over a uniform sample of the sphere, whose own discrepancy (~1/sqrt(65536) = 0.4% at N =
    65536) is far below the ~1/sqrt(50) noise of a 50-direction estimate. It is an option
    because it changes the estimator slightly: drawing 50 x 147 normals took ~0.07 ms of a
    2-task round's ~0.6 ms rule time, picking ~0.01 ms (benchmarks/NOTES.md).
    """
    from otshare.ot import random_directions
    from otshare.ot.sliced import gaussian_columns

    pool: dict[int, np.ndarray] = {}
    L = config.n_projections
    ones = np.ones(L, np.float32)

    def draw(d: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        size = min(config.direction_pool, max(POOL_FLOATS // d, L))
        if config.direction_pool == 0 or size <= L:
            g = gaussian_columns(L, d, rng, np.float32)  # random_directions without the norm
            return g, np.linalg.norm(g, axis=0)
        if d not in pool:
            pool[d] = np.ascontiguousarray(random_directions(size, d, rng, dtype=np.float32).T)
        return pool[d][rng.choice(size, L, replace=False)].T, ones

    return draw


def _sliced(config: OTConfig) -> BatchDistance:
    from otshare.ot.batched import batch_sliced

    draw = direction_source(config)

    def distance(own, own_second, shared, rng):
        directions, norms = draw(own.shape[-1], rng)  # one set per round, shared by all pairs
        return batch_sliced(own, own_second, shared, directions, norms)

    return distance


def _max_sliced(config: OTConfig) -> BatchDistance:
    from otshare.ot.batched import batch_max_sliced

    def distance(own, own_second, shared, rng):
        seeds = [int(rng.integers(2**31)) for _ in range(len(own))]
        return batch_max_sliced(own, own_second, shared, seeds, config.n_projections)

    return distance


def _sinkhorn(config: OTConfig) -> BatchDistance:
    from otshare.ot.batched import batch_sinkhorn

    return lambda own, own_second, shared, rng: batch_sinkhorn(own, own_second, shared,
                                                               config.sinkhorn_reg)


def _exact(config: OTConfig) -> BatchDistance:
    from otshare.ot.batched import batch_exact

    return lambda own, own_second, shared, rng: batch_exact(own, own_second, shared)


DISTANCES: dict[str, Callable[[OTConfig], BatchDistance]] = {
    "sliced": _sliced,
    "max_sliced": _max_sliced,
    "sinkhorn": _sinkhorn,
    "exact": _exact,
}
assert tuple(DISTANCES) == DISTANCE_NAMES


# --------------------------------------------------------------------------- weights
def ot_weight(d_self: np.ndarray, d_share: np.ndarray, max_weight: float) -> np.ndarray:
    """``clip(d_self / d_share, 0, max_weight)`` elementwise; ``max_weight`` where ``d_share`` is 0."""
    d_self, d_share = np.asarray(d_self, np.float64), np.asarray(d_share, np.float64)
    safe = np.where(d_share > 0, d_share, 1.0)
    return np.where(d_share > 0, np.clip(d_self / safe, 0.0, max_weight), max_weight)


def ot_weight_jax(d_self, d_share, max_weight: float):
    """:func:`ot_weight` in JAX, float32."""
    import jax.numpy as jnp

    safe = jnp.where(d_share > 0, d_share, 1.0)
    ratio = jnp.clip(d_self / safe, 0.0, max_weight)
    return jnp.where(d_share > 0, ratio, max_weight).astype(jnp.float32)


def partner_normalised(weight: np.ndarray, receiver: np.ndarray, history: np.ndarray,
                       max_weight: float) -> np.ndarray:
    """``max_weight * w / max(w, max_j history[i, j])`` per pair (receiver ``i``, weight ``w``):
    each receiver's weights measured against its best partner so far (the running means of
    earlier rounds, NaN where never drawn, ignored), so that the partner it is nearest to counts
    ``max_weight`` and the others in proportion; a weight of 0 stays 0.

    >>> h = np.array([[np.nan, 0.4, 0.2], [0.1, np.nan, np.nan], [np.nan] * 3])
    >>> partner_normalised(np.array([0.2, 0.5, 0.05, 0.3]), np.array([0, 0, 1, 2]), h, 1.0)
    array([0.5, 1. , 0.5, 1. ])
    """
    weight = np.asarray(weight, np.float64)
    rows = np.asarray(history, np.float64)[np.asarray(receiver)]
    best = np.where(np.isnan(rows), 0.0, rows).max(axis=1)  # weights are >= 0
    scale = np.maximum(best, weight)
    return np.where(scale > 0, max_weight * weight / np.where(scale > 0, scale, 1.0), 0.0)


# --------------------------------------------------------------------------- state
class PairHistory(NamedTuple):
    """Running means, per (receiver, partner) pair, of the thesis weight: ``mean[i, j]`` (NaN:
    never drawn) over ``count[i, j]`` rounds (:func:`fold_history`)."""

    mean: np.ndarray
    count: np.ndarray


HISTORY_STEP = 0.02
"""The least step of :func:`fold_history`'s running mean: a plain mean over a pair's first 50
rounds, then an exponential one over about its last 50, so that it follows a policy that
changes (fixed, not tuned: docs/train.md)."""


def new_pair_history(n: int) -> PairHistory:
    """Nothing measured yet, for ``n`` tasks."""
    return PairHistory(np.full((n, n), np.nan), np.zeros((n, n), np.int64))


def fold_history(history: PairHistory, receivers: np.ndarray, others: np.ndarray,
                 measured: np.ndarray) -> PairHistory:
    """``history`` with one round's ``measured`` values (one per pair) folded in: the running
    mean moves by ``max(1 / count, HISTORY_STEP)`` of the difference. A pair drawn twice in a
    round is folded once per draw, in order. ``history`` itself is not changed.

    >>> h = fold_history(new_pair_history(2), np.array([0]), np.array([1]), np.array([0.5]))
    >>> h = fold_history(h, np.array([0]), np.array([1]), np.array([0.1]))
    >>> float(h.mean[0, 1]), int(h.count[0, 1]), bool(np.isnan(h.mean[1, 0]))
    (0.3, 2, True)
    """
    mean, count = history.mean.copy(), history.count.copy()
    for i, j, value in zip(receivers, others, np.asarray(measured, np.float64)):
        count[i, j] += 1
        old = 0.0 if np.isnan(mean[i, j]) else mean[i, j]
        step = max(1.0 / count[i, j], HISTORY_STEP)
        mean[i, j] = old + step * (value - old)
    return PairHistory(mean, count)


# --------------------------------------------------------------------------- the rule
class OTRule:
    """The ``ot`` rule with its options (module docstring)."""

    needs = frozenset({"features"})

    def __init__(self, options: OTConfig | None = None):
        self.config = options or OTConfig()
        self.distance = DISTANCES[self.config.distance](self.config)
        self.by_partners = self.config.normalise == "partners"
        self.features = self.config.features  # what the features need measures

    def init_state(self, n_tasks: int) -> PairHistory | None:
        return new_pair_history(n_tasks) if self.by_partners else None

    def needs_now(self, state, receivers: np.ndarray, others: np.ndarray) -> frozenset:
        return self.needs

    def __call__(self, inputs: RuleInputs, state: PairHistory | None,
                 rng: np.random.Generator) -> tuple[ShareDecision, PairHistory | None]:
        d_self, d_share = self.distance(inputs.own, inputs.own_second, inputs.shared, rng)
        weight = ot_weight(d_self, d_share, self.config.max_weight)
        if not self.by_partners:
            return ShareDecision(weight, d_self, d_share), state
        normalised = partner_normalised(weight, inputs.receiver, state.mean,
                                        self.config.max_weight)
        # the round's weights use the rounds before it; this round's thesis weights go in after
        state = fold_history(state, inputs.receiver, inputs.other, weight)
        return ShareDecision(normalised, d_self, d_share, weight), state


def ot_fused(options: OTConfig | None) -> FusedRule | None:
    """The ``ot`` rule as a JAX function for the options where it is one: the sliced distance
    with fresh directions (``direction_pool=0``) and the thesis weight (``normalise="none"``);
    None for the others (a pool or the partner history lives on the host, the other distances
    have no JAX batch form here).

    Each call draws ``n_projections`` Gaussian columns (F, L) from its key, shared by every
    pair and both distances, and divides by their norms (:func:`direction_source`'s default).
    """
    config = options or OTConfig()
    if config.distance != "sliced" or config.direction_pool != 0 or config.normalise != "none":
        return None
    n_projections, max_weight = config.n_projections, config.max_weight

    def decide(inputs: RuleInputs, key) -> ShareDecision:
        import jax
        import jax.numpy as jnp

        from otshare.ot.batched import batch_sliced_jax

        g = jax.random.normal(key, (inputs.own.shape[-1], n_projections), jnp.float32)
        norms = jnp.linalg.norm(g, axis=0)
        d_self, d_share = batch_sliced_jax(inputs.own, inputs.own_second, inputs.shared, g, norms)
        return ShareDecision(ot_weight_jax(d_self, d_share, max_weight), d_self, d_share)

    return FusedRule(decide, frozenset({"features"}), config.features)


OT = RuleEntry("ot", "w = clip(D_self / D_share, 0, max_weight), OT distances of state batches "
               "(thesis Algorithm 6)", make=OTRule, options_field="ot", colour="tab:blue",
               fused=ot_fused)
