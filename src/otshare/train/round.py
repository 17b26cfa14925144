"""One round of thesis Algorithm 6 for replay learners, and the jitted steps it calls.

A round (``n_step_interact = n_step_update_self = n_step_update_share = 1``, as the thesis's
"update every env step") reads top to bottom in :func:`play_round`:

1. **act and store**: every agent acts in its own environment (in each of its ``num_envs``
   environments, in one batch); the transitions go into its own replay buffer
   (:func:`otshare.train.acting.act_and_store`);
2. **self update**: every agent updates on a batch of its own buffer, weight 1 (with
   ``share_update="mixed"`` this update waits for step 3 and takes the shared rows in:
   :func:`mixed_batch`; step 5 is then part of it);
3. **rule**: for every agent (the *receiver*) and its partner task(s), the sharing rule weighs a
   batch of the partner's buffer (the *shared* batch) from the receiver's *own* batch of step 2,
   a second own batch (so that D_self can be measured), the partner's batch, and what else the
   rule declares it needs (the receiver's Q-values, the task groups, the alignment of its
   critic gradients on those batches: :mod:`otshare.train.needs`);
4. **reward label**: the shared batch's rewards are kept, zeroed or relabelled (its own stage,
   :mod:`otshare.sharing.labels`);
5. **share update**: every receiver updates on the shared batch with the rule's weights;
6. **window**: the self updates' metrics and the rule's decisions are added to the logging window.

Steps 2-5 are :func:`update_round`, composed of :func:`draw_batches`, :func:`decide` and the
update calls; a round makes as many of them as are due
(:func:`otshare.agents.config.updates_due`: the replay ratio ``gradient_steps /
update_frequency`` per env step). All agents' states are stacked along a leading task axis and
updated by one jitted, ``vmap``-ed call (:mod:`otshare.train.steps`); the batches are sampled on host from NumPy buffers and
the rule runs there too (on CPU that is where the sliced distance is fastest, see
``otshare.ot.kernels``). Where a second CPU or an accelerator is free, a measuring rule's round
makes two calls instead, so that the distances are computed while XLA runs the self update
(:func:`otshare.train.steps.overlap_rule`); the updates, their order and their keys are the same.
"""

from __future__ import annotations

import dataclasses
from types import ModuleType
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from otshare.agents.config import ReplaySettings, updates_due
from otshare.sharing.labels import Relabel, label_shared
from otshare.sharing.protocol import Rule, ShareDecision
from otshare.train.acting import act_and_store
from otshare.train.buffer import Transitions, sample
from otshare.train.needs import LABELLED_NEEDS, Draw, rule_inputs_for
from otshare.train.steps import ReplaySteps, to_batch

__all__ = ["RoundContext", "decide", "draw_batches", "labelled_batches", "mixed_batch",
           "other_tasks", "play_round", "update_round"]


@dataclasses.dataclass(frozen=True)
class RoundContext:
    """What every round of a run uses and never changes: the learner, its replay settings, the
    rule, the reward label."""

    learner: ModuleType  # the replay learner's module
    steps: ReplaySteps
    hp: ReplaySettings  # the learner's hyper-parameters, replay settings first
    rule: Rule
    groups: np.ndarray  # (n,) group id per task
    share_reward: str
    share_with: str
    relabel: Relabel | None
    overlap: bool  # overlap_rule() of this process
    n_actions: int
    share_update: str = "separate"  # TrainConfig.share_update: "mixed" folds shared rows in
    sampled: jax.Array = dataclasses.field(default_factory=lambda: jnp.asarray(False))
    """``greedy=False`` for ``act_all``, on the device once (not transferred every step)."""

    @property
    def gamma(self) -> float | None:
        """The discount a batch's rows carry (n-step returns), None for one-step targets."""
        return self.hp.gamma if self.hp.n_step > 1 else None


def play_round(state, ctx: RoundContext) -> None:
    """One round (module docstring): act and store; then, once learning has started, the self,
    rule, label and share stages of every update due (``updates_due``); the window's sums."""
    before = state.agent_step
    act_and_store(state, ctx)
    for _ in range(updates_due(ctx.hp, before, state.agent_step)):
        state.window.add_metrics(update_round(state, ctx))
    state.window.steps += state.agent_step - before


def update_round(state, ctx: RoundContext) -> dict:
    """Steps 2-5 of a round: self updates, the rule's weights, the reward label, share updates;
    returns the self updates' metrics (arrays over tasks).

    The self and share updates are one fused call, unless the rule needs the learners after
    their self update (``q_values``, ``alignment``, ``td_errors``) or its features can be
    computed while XLA works (:func:`~otshare.train.steps.overlap_rule`): then the self update
    is dispatched first and the share updates follow in a second call. With ``share_update="mixed"`` the shared
    rows join the self update's batch (:func:`mixed_batch`)."""
    draw = draw_batches(state, ctx)
    if draw.partners == 0:  # one task: nothing to share
        return _self_update(state, ctx, draw.batch)
    needs = ctx.rule.needs_now(state.rule_state, draw.receivers, draw.others)
    if _splits(ctx, needs):  # dispatched: XLA runs the self update while the host goes on
        metrics = _self_update(state, ctx, draw.batch)
        weights, share_batches = decide(state, ctx, draw, needs)
        if weights.any():
            state.learners, state.key = ctx.steps.share_only(state.learners, share_batches,
                                                             weights, state.key)
        return metrics
    weights, share_batches = decide(state, ctx, draw, needs)
    if not weights.any():
        return _self_update(state, ctx, draw.batch)
    if ctx.share_update == "mixed":
        rows, row_weights = mixed_batch(draw.batch, share_batches, weights)
        state.learners, metrics, state.key = ctx.steps.weighted_step(state.learners, rows,
                                                                     row_weights, state.key)
        return metrics
    state.learners, metrics, state.key = ctx.steps.share_step(
        state.learners, draw.batch, share_batches, weights, state.key)
    return metrics


def _splits(ctx: RoundContext, needs: frozenset) -> bool:
    """Whether the round updates in two calls (:func:`update_round`)."""
    if ctx.share_update == "mixed":  # one update, on own and shared rows: after the rule
        return False
    return (bool(needs & {"q_values", "alignment", "td_errors"})
            or ("features" in needs and ctx.overlap))


def _self_update(state, ctx: RoundContext, batch) -> dict:
    state.learners, metrics, state.key = ctx.steps.self_step(state.learners, batch, state.key)
    return metrics


def draw_batches(state, ctx: RoundContext) -> Draw:
    """The round's partners (:func:`other_tasks`) and batches: every task's own batch and one
    batch of each pair's other task, drawn together."""
    n = state.n_tasks
    tasks = np.arange(n)
    partners = other_tasks(n, ctx.share_with, state.rng)
    drawn = sample(state.buffers, np.concatenate([tasks] + list(partners)), ctx.hp.batch_size,
                   state.rng)
    own = Transitions(*(f[:n] for f in drawn))
    shared = Transitions(*(f[n:] for f in drawn))  # (k * n, B, ...): pair p = s * n + i
    k = partners.shape[0]
    return Draw(own, to_batch(ctx.learner, own, ctx.gamma), shared, np.tile(tasks, k),
                partners.reshape(-1), k)


def decide(state, ctx: RoundContext, draw: Draw, needs: frozenset) -> tuple[np.ndarray, Any]:
    """Steps 3-4: the rule's decision on the round's pairs (its state moves on in
    ``state.rule_state``), logged in the window; returns the per-sample weights (k, n, B) and
    the labelled shared batches (made before the rule for a rule that measures them, after it
    only if some weight is not 0; else None)."""
    k, n = draw.partners, state.n_tasks
    share_batches = None
    if needs & LABELLED_NEEDS:  # measured on the batches the update will see
        share_batches = labelled_batches(ctx, draw.shared, draw.receivers, k, n)
    inputs = rule_inputs_for(state, ctx, draw, needs, share_batches)
    decision, state.rule_state = ctx.rule(inputs, state.rule_state, state.rng)
    _log_decision(state.window, draw, decision)
    weights = _sample_weights(decision.weight, k, n, ctx.hp.batch_size)
    if weights.any() and share_batches is None:
        share_batches = labelled_batches(ctx, draw.shared, draw.receivers, k, n)
    return weights, share_batches


def _sample_weights(weight: np.ndarray, k: int, n: int, b: int) -> np.ndarray:
    """A decision's weights, (k * n,) per pair or (k * n, B) per sample, as (k, n, B) float32."""
    w = np.asarray(weight, np.float64)
    per_sample = w[:, None] if w.ndim == 1 else w
    weights = np.zeros((k, n, b), np.float32)
    weights[:] = np.broadcast_to(per_sample, (k * n, b)).reshape(weights.shape)
    return weights


def _log_decision(window, draw: Draw, decision: ShareDecision) -> None:
    """Each pair's mean weight and distances into the logging window."""
    w = np.asarray(decision.weight, np.float64)
    per_pair = w if w.ndim == 1 else w.mean(axis=1)
    for p in range(len(draw.receivers)):
        window.add_share(int(draw.receivers[p]), int(draw.others[p]), float(per_pair[p]),
                         float(decision.d_self[p]), float(decision.d_share[p]))


def mixed_batch(own, shared, weights: np.ndarray):
    """The one batch of ``share_update="mixed"``: for every receiver (n), the first ``B - k m``
    rows of its own batch (weight 1) and the first ``m = B // (1 + k)`` rows of each of its
    ``k`` shared batches (the rule's weights), ``B`` rows in all: as many as an update of
    ``none``. ``own`` has leading axes (n, B), ``shared`` (k, n, B), ``weights`` is (k, n, B).

    >>> from collections import namedtuple
    >>> B = namedtuple("B", "obs discount")
    >>> own = B(np.zeros((1, 4)), None)
    >>> shared = B(np.ones((1, 1, 4)), None)
    >>> rows, w = mixed_batch(own, shared, np.full((1, 1, 4), 0.5, np.float32))
    >>> rows.obs.tolist(), rows.discount, w.tolist()
    ([[0.0, 0.0, 1.0, 1.0]], None, [[1.0, 1.0, 0.5, 0.5]])
    """
    k, n, b = weights.shape
    m = b // (1 + k)
    mine = b - k * m

    def join(o, sh):
        if o is None:  # a field the batch does not carry (one-step targets: no discount)
            return None
        return np.concatenate([o[:, :mine]] + [sh[s, :, :m] for s in range(k)], axis=1)

    rows = type(own)(*(join(o, sh) for o, sh in zip(own, shared)))
    row_weights = np.concatenate([np.ones((n, mine), np.float32)]
                                 + [weights[s, :, :m] for s in range(k)], axis=1)
    return rows, row_weights


def labelled_batches(ctx: RoundContext, shared: Transitions, receivers: np.ndarray, k: int,
                     n: int):
    """The ``k * n`` shared batches with the run's reward label (:func:`label_shared`), as the
    learner's batch with leading axes (k, n)."""
    reward, terminated = label_shared(ctx.share_reward, shared.reward, shared.terminated,
                                      shared.info, receivers, ctx.relabel, shared.steps,
                                      ctx.gamma)
    labelled = shared._replace(reward=reward, terminated=terminated)
    return to_batch(ctx.learner,
                    Transitions(*(f.reshape((k, n) + f.shape[1:]) for f in labelled)), ctx.gamma)


def other_tasks(n: int, mode: str, rng: np.random.Generator) -> np.ndarray:
    """Share partners, shape (k, n): entry [s, i] is the task whose batch agent i learns from."""
    if n == 1:
        return np.zeros((0, 1), int)
    if mode == "all":
        return np.stack([(np.arange(n) + s) % n for s in range(1, n)])
    offset = rng.integers(1, n, size=n)  # uniform over the other n - 1 tasks
    return ((np.arange(n) + offset) % n)[None]
