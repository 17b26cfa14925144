"""``cds``: Conservative Data Sharing (Yu et al. 2021) in its online form: a shared ``(s, a)``
counts (weight 1) iff the receiver's ``Q_1(s, a)`` is at least the ``q``-quantile of its
``Q_1`` on its own batch, else 0; per sample."""

from __future__ import annotations

import dataclasses

import numpy as np

from otshare import checks
from otshare.errors import UserError
from otshare.sharing.protocol import (
    FusedRule,
    RuleEntry,
    RuleInputs,
    ShareDecision,
    Stateless,
    no_distances,
    no_distances_jax,
)

__all__ = ["CDS", "CDSConfig", "cds_fused", "cds_weight", "cds_weight_jax"]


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


def cds_weight(q_own: np.ndarray, q_shared: np.ndarray, quantile: float) -> np.ndarray:
    """Per-sample CDS mask: ``1[q_shared[p, b] >= quantile_q(q_own[p])]`` (NumPy's linear
    interpolation between order statistics), shapes (P, B) in and out (P pairs).

    >>> cds_weight(np.array([[0.0, 1.0, 2.0, 3.0]]), np.array([[1.4, 1.5, 1.6, -9.0]]), 0.5)
    array([[0., 1., 1., 0.]], dtype=float32)
    """
    q_own, q_shared = np.asarray(q_own, np.float64), np.asarray(q_shared, np.float64)
    threshold = np.quantile(q_own, quantile, axis=-1, keepdims=True)
    return (q_shared >= threshold).astype(np.float32)


def cds_weight_jax(q_own, q_shared, quantile: float):
    """:func:`cds_weight` in JAX (``jnp.quantile``'s linear method, as NumPy's), float32
    (P, B)."""
    import jax.numpy as jnp

    threshold = jnp.quantile(q_own, quantile, axis=-1, keepdims=True)
    return (q_shared >= threshold).astype(jnp.float32)


def cds_rule(options: CDSConfig | None) -> Stateless:
    quantile = (options or CDSConfig()).quantile

    def decide(inputs: RuleInputs, rng: np.random.Generator) -> ShareDecision:
        weight = cds_weight(inputs.q_own, inputs.q_shared, quantile)
        return ShareDecision(weight, *no_distances(len(weight)))

    return Stateless(decide, frozenset({"q_values"}))


def cds_fused(options: CDSConfig | None) -> FusedRule:
    """:func:`cds_rule` as a JAX function (:class:`FusedRule`)."""
    quantile = (options or CDSConfig()).quantile

    def decide(inputs: RuleInputs, key) -> ShareDecision:
        weight = cds_weight_jax(inputs.q_own, inputs.q_shared, quantile)
        return ShareDecision(weight, *no_distances_jax(weight.shape[0]))

    return FusedRule(decide, frozenset({"q_values"}))


CDS = RuleEntry("cds", "per sample: 1 where the receiver's Q is above its own batch's quantile "
                "(Conservative Data Sharing)", make=cds_rule, options_field="cds",
                colour="tab:green", fused=cds_fused)
