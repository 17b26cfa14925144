"""The sharing rules and the batch distances they can use (see the package docstring)."""

from __future__ import annotations

import dataclasses
from typing import Callable, Literal, NamedTuple

import numpy as np

from otshare import checks
from otshare.errors import UserError

# POT and otshare.ot are imported by the distances that use them, when a rule is made: the
# command line builds OTConfig without them (``otshare --help`` stays fast).

__all__ = [
    "AlignConfig",
    "CDSConfig",
    "NEEDS",
    "RuleInputs",
    "ShareDecision",
    "OTConfig",
    "SharingConfig",
    "SharingRule",
    "BatchDistance",
    "DISTANCES",
    "RULES",
    "make_rule",
    "rule_inputs",
]

DistanceName = Literal["sliced", "max_sliced", "sinkhorn", "exact"]
Features = Literal["obs", "position"]
Normalise = Literal["none", "partners"]


class ShareDecision(NamedTuple):
    """A rule's output for k (receiver, other task) pairs.

    ``weight`` is (k,), one weight for every sample of a pair's shared batch, or (k, B), one per
    sample; ``d_self`` and ``d_share`` are (k,), the distances used (NaN where none). ``measured``
    is (k,) or None: what a rule that needs ``history`` measured for each pair this round, which
    the trainer folds into the pair's running mean (:data:`NEEDS`).
    """

    weight: np.ndarray
    d_self: np.ndarray
    d_share: np.ndarray
    measured: np.ndarray | None = None


NEEDS = frozenset({"features", "q_values", "alignment", "history"})
"""What a rule may declare in its ``needs`` (the trainer computes nothing a rule does not need):
``features``, the state features of the receiver's two own batches and of the shared batch;
``q_values``, the receiver's Q on its own batch and on the shared batch; ``alignment``, the
cosine between the receiver's critic-loss gradient on its own batch and on a second own batch,
and on the shared batch (with the rewards the share update will use); ``history``, the running
mean, per (receiver, partner) pair over the run so far, of what the rule returned as
``ShareDecision.measured`` (:func:`otshare.train.round.fold_history`)."""


class RuleInputs(NamedTuple):
    """What a rule is given for the k (receiver, other task) pairs of a round.

    Attributes
    ----------
    receiver, other : int arrays, shape (k,)
        The receiving task and the task whose batch is shared, per pair.
    own, own_second, shared : float32 arrays, shape (k, B, F)
        State features of two batches of the receiver's buffer and one of the other task's (the
        shared batch). Shape (k, 0, 0) unless the rule needs ``features``.
    q_own, q_shared : float arrays, shape (k, B), or None
        The receiver's online ``Q1(s, a)`` on its own batch (the transitions of ``own``) and on the
        shared batch, after the round's self update. None unless the rule needs ``q_values``.
    groups : int array, shape (n_tasks,)
        The declared group of every task of the run (each task its own group if none declared).
    align_self, align_share : float arrays, shape (k,), or None
        ``cos(g_own, g_second)`` and ``cos(g_own, g_shared)``: ``g_x`` is the gradient of the
        receiver's critic loss (every weight 1) on batch ``x`` with respect to its critic's
        parameters, after the round's self update; ``own`` is the batch of that self update,
        ``second`` another batch of the receiver's buffer, ``shared`` the shared batch with the
        reward label of the run. None unless the rule needs ``alignment``.
    history : float array, shape (n_tasks, n_tasks), or None
        ``history[i, j]``: the running mean of the rule's ``measured`` value for receiver ``i``
        and partner ``j`` over the rounds before this one (NaN where the pair was never drawn).
        None unless the rule needs ``history``.
    """

    receiver: np.ndarray
    other: np.ndarray
    own: np.ndarray
    own_second: np.ndarray
    shared: np.ndarray
    q_own: np.ndarray | None = None
    q_shared: np.ndarray | None = None
    groups: np.ndarray | None = None
    align_self: np.ndarray | None = None
    align_share: np.ndarray | None = None
    history: np.ndarray | None = None


def rule_inputs(own, own_second, shared, receiver=None, other=None, q_own=None, q_shared=None,
                groups=None, align_self=None, align_share=None, history=None) -> RuleInputs:
    """:class:`RuleInputs` with defaults for what is not given: pairs ``(0, 1), (1, 2), ...``,
    no Q-values or alignments, every task its own group."""
    k = len(own)
    receiver = np.arange(k) if receiver is None else np.asarray(receiver)
    other = (receiver + 1) if other is None else np.asarray(other)
    if groups is None:
        groups = np.arange(max(int(receiver.max(initial=0)), int(other.max(initial=0))) + 1)
    return RuleInputs(receiver, other, own, own_second, shared, q_own, q_shared,
                      np.asarray(groups), align_self, align_share, history)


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
        if self.distance not in DISTANCES:
            raise UserError(
                f"sharing distance must be one of {', '.join(DISTANCES)}; got {self.distance!r}"
            )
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


SharingConfig = OTConfig
"""The name of :class:`OTConfig` before 0.2 (kept for code written against it)."""


SharingRule = Callable[[RuleInputs, np.random.Generator], ShareDecision]
"""``rule(inputs, rng) -> ShareDecision`` for the k pairs of a round.

A rule has an attribute ``needs``, a subset of :data:`NEEDS`: what the caller must compute for it
(a rule that needs nothing may be given features of shape (k, 0, 0) and no Q-values).
"""
BatchDistance = Callable[
    [np.ndarray, np.ndarray, np.ndarray, np.random.Generator], tuple[np.ndarray, np.ndarray]
]
"""``distance(own, own_second, shared, rng) -> (D_self, D_share)``, (k, B, F) in, (k,) out."""


def _per_pair(pair_distance) -> BatchDistance:
    """A batch distance from one that takes a single pair of (B, F) arrays."""

    def distance(own, own_second, shared, rng):
        pairs = [pair_distance(a, p, n, rng) for a, p, n in zip(own, own_second, shared)]
        d = np.asarray(pairs, np.float64).reshape(len(pairs), 2)
        return d[:, 0], d[:, 1]

    return distance


# --------------------------------------------------------------------------- batch distances
POOL_FLOATS = 1 << 24  # cap of a direction pool: 64 MiB of float32, whatever the feature size


def _direction_source(
    config: OTConfig,
) -> Callable[[int, np.random.Generator], tuple[np.ndarray, np.ndarray]]:
    """``draw(d, rng) -> (g, norms)``: ``L`` directions as columns of ``g`` (d, L), not yet
    normalised, and their lengths (L,); ``g / norms`` is uniform on the unit sphere.

    By default (``direction_pool=0``, the thesis's Algorithm 5) every update draws fresh
    Gaussian columns, and the caller divides by their norms *after* it has reduced each
    direction's projected problem to one number: SW_1 along ``g_l`` is ``|g_l|`` times SW_1
    along ``g_l / |g_l|``, so L divisions replace a pass over the (d, L) matrix.
    With ``direction_pool=N`` the directions of an update are ``L`` distinct columns picked at
    random from ``N`` unit vectors drawn once (lazily, from the run's generator, at most 64 MiB),
    with norms 1: still uniform over a uniform sample of the sphere, whose own discrepancy
    (~1/sqrt(65536) = 0.4% at N = 65536) is far below the ~1/sqrt(50) noise of a 50-direction
    estimate. It is an option because it changes the estimator slightly: drawing 50 x 147
    normals took ~0.07 ms of a 2-task round's ~0.6 ms rule time, picking ~0.01 ms
    (benchmarks/NOTES.md).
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
    """SW_1 by sort and match (thesis Alg. 5) for all k pairs of a round in one projection.

    One set of ``n_projections`` directions is used per call (per round), shared by every pair
    and by D_self and D_share; a pair's own batch is projected and sorted once for both of them. The 3k batches are
    projected straight into one (3kB, L) array (no concatenated copy of the inputs), sorted
    along contiguous rows, and each direction's mean |difference| is divided by its length
    (see :func:`_direction_source`). The value is :func:`otshare.ot.sliced_wasserstein_sorted`
    of each pair with the normalised directions, up to float32 rounding.
    """
    draw = _direction_source(config)

    def distance(own, own_second, shared, rng):
        k, b, f = own.shape
        g, norms = draw(f, rng)
        proj = np.empty((3, k * b, g.shape[1]), np.float32)
        for i, x in enumerate((own, own_second, shared)):
            np.matmul(x.reshape(k * b, f), g, out=proj[i])
        # (L, 3, k, B) with contiguous rows: sorting a strided view was 2.5x slower
        s = np.ascontiguousarray(proj.reshape(3 * k * b, -1).T).reshape(-1, 3, k, b)
        s.sort(axis=-1)
        diff = s[:, 1:] - s[:, :1]  # (L, 2, k, B): own_second and shared minus own
        np.abs(diff, out=diff)
        per_direction = diff.sum(axis=-1).astype(np.float64)  # (L, 2, k); pairwise float32 sum
        d = (per_direction / norms[:, None, None]).mean(axis=0) / b  # (2, k)
        return d[0], d[1]

    return distance


def _max_sliced(config: OTConfig) -> BatchDistance:
    from otshare.ot import max_sliced_wasserstein

    def pair(own, own_second, shared, rng):
        seed = int(rng.integers(2**31))
        kw = dict(n_candidates=config.n_projections, n_iter=20, seed=seed)
        return (
            max_sliced_wasserstein(own, own_second, **kw),
            max_sliced_wasserstein(own, shared, **kw),
        )

    return _per_pair(pair)


def _sinkhorn(config: OTConfig) -> BatchDistance:
    import ot

    from otshare.ot.kernels import sinkhorn_distance_jax

    def pair(own, own_second, shared, rng):
        del rng
        scale = float(np.median(ot.dist(own, own, metric="euclidean")))
        reg = config.sinkhorn_reg * max(scale, 1e-6)
        return (
            float(sinkhorn_distance_jax(own, own_second, reg)),
            float(sinkhorn_distance_jax(own, shared, reg)),
        )

    return _per_pair(pair)


def _exact(config: OTConfig) -> BatchDistance:
    import ot

    del config

    def pair(own, own_second, shared, rng):
        del rng
        a = np.full(own.shape[0], 1.0 / own.shape[0])

        def w1(y):
            b = np.full(y.shape[0], 1.0 / y.shape[0])
            m = ot.dist(own.astype(np.float64), y.astype(np.float64), metric="euclidean")
            return float(ot.emd2(a, b, m))

        return w1(own_second), w1(shared)

    return _per_pair(pair)


DISTANCES: dict[str, Callable[[OTConfig], BatchDistance]] = {
    "sliced": _sliced,
    "max_sliced": _max_sliced,
    "sinkhorn": _sinkhorn,
    "exact": _exact,
}


# --------------------------------------------------------------------------- rules
@dataclasses.dataclass(frozen=True)
class CDSConfig:
    """Options of the cds rule (Conservative Data Sharing, Yu et al. 2021, online form)."""

    quantile: float = 0.5
    """q: a shared (s, a) counts for task i iff Q_i(s, a) >= the q-quantile of Q_i on i's own batch (docs/train.md)."""

    def __post_init__(self) -> None:
        if not checks.active():  # parsing the command line: checked once parsed
            return
        if not 0.0 <= self.quantile <= 1.0:
            raise UserError(f"cds quantile must be in [0, 1], got {self.quantile}")


@dataclasses.dataclass(frozen=True)
class AlignConfig:
    """Options of the align rule (gradient alignment; docs/train.md)."""

    floor: float = 0.1
    """Least cos(g_own, g_second) the weight divides by: w = clip(cos_share / max(cos_self, floor), 0, max_weight)."""
    max_weight: float = 1.0
    """Upper clip of the align weight."""
    every: int = 1
    """Measure the gradients every this many update rounds; between, each (receiver, partner) pair keeps its last measured cosines (a pair not measured yet is measured when drawn). 1 measures every round."""

    def __post_init__(self) -> None:
        if not checks.active():  # parsing the command line: checked once parsed
            return
        if not 0.0 < self.floor <= 1.0:
            raise UserError(f"align floor must be in (0, 1], got {self.floor}")
        if not self.max_weight > 0:
            raise UserError(f"align max_weight must be > 0, got {self.max_weight}")
        if not self.every >= 1:
            raise UserError(f"align every must be a whole number >= 1, got {self.every}")


class RuleOptions(NamedTuple):
    """The options of every configurable rule, handed to each rule's factory."""

    ot: OTConfig = OTConfig()
    cds: CDSConfig = CDSConfig()
    align: AlignConfig = AlignConfig()


NAN = float("nan")


def _no_distances(k: int) -> tuple[np.ndarray, np.ndarray]:
    return np.full(k, NAN), np.full(k, NAN)


def _constant(weight: float) -> Callable[[RuleOptions], SharingRule]:
    def make(options: RuleOptions) -> SharingRule:
        def rule(inputs: RuleInputs, rng):
            k = len(inputs.receiver)
            return ShareDecision(np.full(k, weight), *_no_distances(k))

        rule.needs = frozenset()
        return rule

    return make


def ot_weight(d_self: np.ndarray, d_share: np.ndarray, max_weight: float) -> np.ndarray:
    """``clip(d_self / d_share, 0, max_weight)`` elementwise; ``max_weight`` where ``d_share`` is 0."""
    d_self, d_share = np.asarray(d_self, np.float64), np.asarray(d_share, np.float64)
    safe = np.where(d_share > 0, d_share, 1.0)
    return np.where(d_share > 0, np.clip(d_self / safe, 0.0, max_weight), max_weight)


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


def _ot(options: RuleOptions) -> SharingRule:
    config = options.ot
    distance = DISTANCES[config.distance](config)
    by_partners = config.normalise == "partners"

    def rule(inputs: RuleInputs, rng):
        d_self, d_share = distance(inputs.own, inputs.own_second, inputs.shared, rng)
        weight = ot_weight(d_self, d_share, config.max_weight)
        if not by_partners:
            return ShareDecision(weight, d_self, d_share)
        return ShareDecision(partner_normalised(weight, inputs.receiver, inputs.history,
                                                config.max_weight), d_self, d_share, weight)

    rule.needs = frozenset({"features", "history"} if by_partners else {"features"})
    return rule


def cds_weight(q_own: np.ndarray, q_shared: np.ndarray, quantile: float) -> np.ndarray:
    """Per-sample CDS mask: ``1[q_shared[p, b] >= quantile_q(q_own[p])]`` (NumPy's linear
    interpolation between order statistics), shapes (k, B) in and out.

    >>> cds_weight(np.array([[0.0, 1.0, 2.0, 3.0]]), np.array([[1.4, 1.5, 1.6, -9.0]]), 0.5)
    array([[0., 1., 1., 0.]], dtype=float32)
    """
    q_own, q_shared = np.asarray(q_own, np.float64), np.asarray(q_shared, np.float64)
    threshold = np.quantile(q_own, quantile, axis=-1, keepdims=True)
    return (q_shared >= threshold).astype(np.float32)


def _cds(options: RuleOptions) -> SharingRule:
    quantile = options.cds.quantile

    def rule(inputs: RuleInputs, rng):
        weight = cds_weight(inputs.q_own, inputs.q_shared, quantile)
        return ShareDecision(weight, *_no_distances(len(weight)))

    rule.needs = frozenset({"q_values"})
    return rule


def _oracle(options: RuleOptions) -> SharingRule:
    def rule(inputs: RuleInputs, rng):
        groups = np.asarray(inputs.groups)
        same = groups[inputs.receiver] == groups[inputs.other]
        return ShareDecision(same.astype(np.float64), *_no_distances(len(same)))

    rule.needs = frozenset()
    return rule


def align_weight(cos_self: np.ndarray, cos_share: np.ndarray, floor: float,
                 max_weight: float) -> np.ndarray:
    """``clip(cos_share / max(cos_self, floor), 0, max_weight)`` elementwise: a shared batch
    counts as much as its gradient agrees with the receiver's own, measured against how well two
    of the receiver's own batches agree; a gradient at right angles or opposed counts 0.

    >>> align_weight(np.array([0.5, 0.5, 0.5, 0.01]), np.array([0.5, 0.25, -0.3, 0.05]), 0.1, 1.0)
    array([1. , 0.5, 0. , 0.5])
    """
    cos_self = np.maximum(np.asarray(cos_self, np.float64), floor)
    return np.clip(np.asarray(cos_share, np.float64) / cos_self, 0.0, max_weight)


def _align(options: RuleOptions) -> SharingRule:
    config = options.align

    def rule(inputs: RuleInputs, rng):
        weight = align_weight(inputs.align_self, inputs.align_share, config.floor,
                              config.max_weight)
        # logged as cosine distances, 1 - cos, in the d_self / d_share columns
        return ShareDecision(weight, 1.0 - np.asarray(inputs.align_self, np.float64),
                             1.0 - np.asarray(inputs.align_share, np.float64))

    rule.needs = frozenset({"alignment"})
    return rule


RULES: dict[str, Callable[[RuleOptions], SharingRule]] = {
    "none": _constant(0.0),
    "full": _constant(1.0),
    "ot": _ot,
    "cds": _cds,
    "oracle": _oracle,
    "align": _align,
}

RECOMMENDED = "full"
"""The rule ``otshare train`` uses when none is given: the one the project's comparisons
recommend (docs/compare.md, "Which rule to use"). The thesis presets and ``otshare reproduce``
keep the thesis's ``ot``."""


def make_rule(name: str, ot: OTConfig = OTConfig(), cds: CDSConfig = CDSConfig(),
              align: AlignConfig = AlignConfig()) -> SharingRule:
    """The rule function called ``name`` (a key of ``RULES``), with the options of its kind."""
    if name not in RULES:
        raise UserError(f"sharing rule must be one of {', '.join(RULES)}; got {name!r}")
    rule = RULES[name](RuleOptions(ot, cds, align))
    unknown = set(getattr(rule, "needs", ())) - NEEDS
    if not hasattr(rule, "needs") or unknown:
        raise UserError(f"rule {name!r} must declare needs, a subset of {sorted(NEEDS)}")
    return rule
