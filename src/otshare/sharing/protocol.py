"""What a sharing rule is: its inputs, its decision, the protocol it follows, its registry entry.

A rule decides, once per update round and for all ``P`` (receiver, other task) pairs of that
round at once, how much each sample of the other task's batch (the *shared* batch) counts in
the receiver's share update. It is an object with

* ``needs``: what the trainer must compute for it, a subset of :data:`NEEDS` (the trainer
  computes nothing a rule does not need);
* ``init_state(n_tasks)``: its state at the start of a run (None for a rule without one; else
  a NamedTuple of NumPy arrays, saved in the run's checkpoint);
* ``needs_now(state, receivers, others)``: the needs of this round (a rule that measures only
  some rounds returns fewer);
* ``rule(inputs, state, rng) -> (decision, state)``: pure in ``inputs`` and ``state`` (it
  returns a new state rather than changing the one given); ``rng`` is the run's NumPy
  generator, for rules that draw (the sliced distance's directions).

A rule's :class:`RuleEntry` (one line in :mod:`otshare.sharing.registry`) names it, says where
its options live in :class:`~otshare.config.TrainConfig`, what the reports may assume (a
constant weight), what it requires of a config (``check``), how to make it, and optionally
its decision as a pure JAX function (``fused``, a :class:`FusedRule`) for a training path that
compiles many rounds into one program.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol

import numpy as np

__all__ = ["NEEDS", "FusedRule", "Rule", "RuleEntry", "RuleInputs", "ShareDecision", "Stateless",
           "decide", "no_distances", "no_distances_jax", "rule_inputs"]


class ShareDecision(NamedTuple):
    """A rule's output for the P (receiver, other task) pairs of a round.

    ``weight`` is (P,), one weight for every sample of a pair's shared batch, or (P, B), one per
    sample; ``d_self`` and ``d_share`` are (P,), the distances used (NaN where none), logged in
    ``sharing.csv``. ``measured`` is (P,) or None: anything else a rule reports per pair.
    """

    weight: np.ndarray
    d_self: np.ndarray
    d_share: np.ndarray
    measured: np.ndarray | None = None


NEEDS = frozenset({"features", "q_values", "alignment", "td_errors"})
"""What a rule may declare in its ``needs``: ``features``, the state features of the receiver's
two own batches and of the shared batch; ``q_values``, the receiver's Q on its own batch and on
the shared batch; ``alignment``, the cosine between the receiver's critic-loss gradient on its
own batch and on a second own batch, and on the shared batch (with the rewards the share update
will use); ``td_errors``, the receiver's TD error on every row of its own batch and of the
shared batch (with the rewards the share update will use). The trainer's providers
(:mod:`otshare.train.needs`) compute each."""


class RuleInputs(NamedTuple):
    """What a rule is given for the P (receiver, other task) pairs of a round.

    Attributes
    ----------
    receiver, other : int arrays, shape (P,)
        The receiving task and the task whose batch is shared, per pair.
    own, own_second, shared : float32 arrays, shape (P, B, F)
        State features of two batches of the receiver's buffer and one of the other task's (the
        shared batch). Shape (P, 0, 0) unless the rule needs ``features`` this round.
    q_own, q_shared : float arrays, shape (P, B), or None
        The receiver's online ``Q1(s, a)`` on its own batch (the transitions of ``own``) and on the
        shared batch, after the round's self update. None unless the rule needs ``q_values``.
    groups : int array, shape (n_tasks,)
        The declared group of every task of the run (each task its own group if none declared).
    align_self, align_share : float arrays, shape (P,), or None
        ``cos(g_own, g_second)`` and ``cos(g_own, g_shared)``: ``g_x`` is the gradient of the
        receiver's critic loss (every weight 1) on batch ``x`` with respect to its critic's
        parameters, after the round's self update; ``own`` is the batch of that self update,
        ``second`` another batch of the receiver's buffer, ``shared`` the shared batch with the
        reward label of the run. None unless the rule needs ``alignment`` this round.
    td_own, td_shared : float arrays, shape (P, B), or None
        The receiver's TD error ``Q(s, a) - y`` (the learner's ``td_errors``: its critic
        against the target it is trained towards) on every row of its own batch (the self
        update's batch) and of the shared batch with the reward label of the run, after the
        round's self update. None unless the rule needs ``td_errors`` this round.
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
    td_own: np.ndarray | None = None
    td_shared: np.ndarray | None = None


def rule_inputs(own, own_second, shared, receiver=None, other=None, q_own=None, q_shared=None,
                groups=None, align_self=None, align_share=None, td_own=None,
                td_shared=None) -> RuleInputs:
    """:class:`RuleInputs` with defaults for what is not given: pairs ``(0, 1), (1, 2), ...``,
    no Q-values, alignments or TD errors, every task its own group."""
    pairs = len(own)
    receiver = np.arange(pairs) if receiver is None else np.asarray(receiver)
    other = (receiver + 1) if other is None else np.asarray(other)
    if groups is None:
        groups = np.arange(max(int(receiver.max(initial=0)), int(other.max(initial=0))) + 1)
    return RuleInputs(receiver, other, own, own_second, shared, q_own, q_shared,
                      np.asarray(groups), align_self, align_share, td_own, td_shared)


class Rule(Protocol):
    """A sharing rule (module docstring)."""

    needs: frozenset[str]
    features: str
    """For a rule that needs ``features``: which, ``obs`` (the flattened observation) or
    ``position`` (the agent's cell)."""

    def init_state(self, n_tasks: int) -> Any: ...

    def needs_now(self, state: Any, receivers: np.ndarray, others: np.ndarray) -> frozenset: ...

    def __call__(self, inputs: RuleInputs, state: Any,
                 rng: np.random.Generator) -> tuple[ShareDecision, Any]: ...


@dataclasses.dataclass(frozen=True)
class Stateless:
    """A :class:`Rule` without state from ``decide(inputs, rng) -> ShareDecision``."""

    decide: Callable[[RuleInputs, np.random.Generator], ShareDecision]
    needs: frozenset = frozenset()
    features: str = "obs"

    def init_state(self, n_tasks: int) -> None:
        return None

    def needs_now(self, state: Any, receivers: np.ndarray, others: np.ndarray) -> frozenset:
        return self.needs

    def __call__(self, inputs: RuleInputs, state: Any,
                 rng: np.random.Generator) -> tuple[ShareDecision, Any]:
        return self.decide(inputs, rng), state


class FusedRule(NamedTuple):
    """A rule's decision as a pure JAX function, for the fused training path (one compiled
    program for a window of update rounds, vmapped over seeds).

    ``decide(inputs, key) -> ShareDecision``: ``inputs`` a :class:`RuleInputs` of JAX arrays
    (``receiver``, ``other``, ``groups`` int; ``own``, ``own_second``, ``shared`` float32
    (P, B, F); ``q_own``, ``q_shared`` float32 (P, B); the alignments None), ``key`` a JAX PRNG
    key for a rule that draws. It returns JAX arrays: ``weight`` float32 (P,) or (P, B),
    ``d_self`` and ``d_share`` float32 (P,) (NaN where none measured), ``measured`` None. It
    keeps no state and must be jittable and vmap-able (no host calls, no Python branches on
    values).

    ``needs`` is the subset of :data:`NEEDS` it reads; only ``features`` and ``q_values`` are
    allowed here (the fused path computes no ``alignment``). ``features`` is, for a rule that
    needs ``features``, which (``obs`` or ``position``), as :attr:`Rule.features`.
    """

    decide: Callable
    needs: frozenset = frozenset()
    features: str = "obs"


@dataclasses.dataclass(frozen=True)
class RuleEntry:
    """A rule as the registry knows it: what every part of otshare reads about a rule."""

    name: str
    """The name given to ``--sharing`` and written in the reports."""
    summary: str
    """One line for the command line's help and the docs."""
    make: Callable[[Any], Rule]
    """``make(options) -> Rule``; ``options`` is the config's :attr:`options_field` (None for a
    rule without options)."""
    options_field: str | None = None
    """The :class:`~otshare.config.TrainConfig` field that holds the rule's options dataclass."""
    constant_weight: float | None = None
    """The weight of every shared sample if the rule's weight never changes (the reports then
    draw no weight figure for it), else None."""
    check: Callable[[Any], None] | None = None
    """``check(config)`` raises :class:`~otshare.errors.UserError` if the config lacks what the
    rule requires (e.g. declared task groups)."""
    colour: str = "tab:brown"
    """The rule's colour in every figure of the reports."""
    fused: Callable[[Any], FusedRule | None] | None = None
    """``fused(options)``: the rule's JAX form (:class:`FusedRule`) for these options, or None
    where these options need the host (the fused path then is not taken). None for a rule
    without a JAX form."""

    def options(self, config: Any) -> Any:
        """The rule's options in ``config`` (None if it has none)."""
        return None if self.options_field is None else getattr(config, self.options_field)


def no_distances(pairs: int) -> tuple[np.ndarray, np.ndarray]:
    """``d_self`` and ``d_share`` of a rule that measures none: NaN for each of ``pairs`` pairs."""
    return np.full(pairs, np.nan), np.full(pairs, np.nan)


def no_distances_jax(pairs: int):
    """:func:`no_distances` as float32 JAX arrays, for a :class:`FusedRule`."""
    import jax.numpy as jnp

    return jnp.full(pairs, jnp.nan, jnp.float32), jnp.full(pairs, jnp.nan, jnp.float32)


def decide(rule: Rule, inputs: RuleInputs, rng: np.random.Generator,
           state: Any = None) -> ShareDecision:
    """``rule``'s decision on ``inputs`` from ``state`` (None: its initial state for the tasks
    ``inputs.groups`` names), for trying a rule outside training.

    >>> from otshare.sharing import make_rule, rule_inputs
    >>> x = np.zeros((1, 4, 2), np.float32)
    >>> decide(make_rule("full"), rule_inputs(x, x, x), np.random.default_rng(0)).weight
    array([1.])
    """
    if state is None:
        state = rule.init_state(len(inputs.groups))
    return rule(inputs, state, rng)[0]
