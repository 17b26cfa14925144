"""One round of thesis Algorithm 6 for replay learners, and the jitted steps it calls.

A round (``n_step_interact = n_step_update_self = n_step_update_share = 1``, as the thesis's
"update every env step") reads top to bottom in :func:`play_round`:

1. **act and store**: every agent acts in its own environment (in each of its ``num_envs``
   environments, in one batch); the transitions go into its own replay buffer
   (:func:`act_and_store`);
2. **self update**: every agent updates on a batch of its own buffer, weight 1 (with
   ``share_update="mixed"`` this update waits for step 3 and takes the shared rows in:
   :func:`mixed_batch`; step 5 is then part of it);
3. **rule**: for every agent (the *receiver*) and its partner task(s), the sharing rule weighs a
   batch of the partner's buffer (the *shared* batch) from the receiver's *own* batch of step 2,
   a second own batch (so that D_self can be measured), the partner's batch, and what else the
   rule declares it needs (the receiver's Q-values, the task groups, the alignment of its
   critic gradients on those batches);
4. **reward label**: the shared batch's rewards are kept, zeroed or relabelled (its own stage,
   :mod:`otshare.sharing.labels`);
5. **share update**: every receiver updates on the shared batch with the rule's weights;
6. **window**: the self updates' metrics and the rule's decisions are added to the logging window.

Steps 2-5 are :func:`update_round`; a round makes as many of them as are due
(:func:`otshare.agents.config.updates_due`: the replay ratio ``gradient_steps /
update_frequency`` per env step). All agents' states are stacked along a leading task axis and
updated by one jitted, ``vmap``-ed call; the batches are sampled on host from NumPy buffers and
the rule runs there too (on CPU that is where the sliced distance is fastest, see
``otshare.ot.kernels``). Where a second CPU or an accelerator is free, a measuring rule's round
makes two calls instead, so that the distances are computed while XLA runs the self update
(:func:`overlap_rule`); the updates, their order and their keys are the same.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from types import ModuleType
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from otshare.agents.config import updates_due
from otshare.errors import UserError
from otshare.sharing.labels import Relabel, label_shared, record_info
from otshare.sharing.rules import RuleInputs, SharingRule
from otshare.train.buffer import Transitions, add, sample, sample_field
from otshare.train.novelty import count_bonus, new_counts
from otshare.train.tasks import agent_position, episode_success

__all__ = ["AlignMemory", "PairHistory", "ReplaySteps", "RoundContext", "act_and_store",
           "align_memory", "alignment_due", "fold_history", "mixed_batch", "new_align_memory",
           "new_pair_history", "overlap_rule", "pair_history", "play_round", "replay_steps",
           "stack", "update_round"]


def stack(trees: list) -> Any:
    """Stack pytrees along a new leading (task) axis."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


# --------------------------------------------------------------------------- jitted steps
class ReplaySteps(NamedTuple):
    """The jitted calls a round makes, built once per learner module (:func:`replay_steps`)."""

    act_all: Any  # (states, obs, key, greedy) -> (actions, key)
    self_step: Any  # (states, batch, key) -> (states, metrics, key)
    share_step: Any  # (states, batch, share_batches, share_weights, key) -> (states, metrics, key)
    share_only: Any  # (states, share_batches, share_weights, key) -> (states, key)
    weighted_step: Any  # (states, batch, weights, key) -> (states, metrics, key)
    q_values: Any  # (states, own_obs, own_action, shared_obs, shared_action) -> (n, 1 + k, B)
    alignment: Any  # (states, own, second, shared) -> (cos_self (n,), cos_share (n, k))


@functools.lru_cache(maxsize=None)
def replay_steps(learner: ModuleType) -> ReplaySteps:
    """The jitted steps of a replay learner's module (``act``, ``update_body``, ``q_values``)."""
    vupdate = jax.vmap(learner.update_body)  # over tasks: states, batch, per-sample weight, key

    @jax.jit
    def act_all(states, obs: jax.Array, key: jax.Array, greedy: jax.Array):
        key, sub = jax.random.split(key)
        keys = jax.random.split(sub, obs.shape[0])
        actions = jax.vmap(learner.act, in_axes=(0, 0, 0, None))(states, obs, keys, greedy)
        return actions, key

    def weighted_updates(states, batch, weights, key):
        """One update of every task on its batch (n, B, ...) with per-sample ``weights``."""
        key, sub = jax.random.split(key)
        states, metrics = vupdate(states, batch, weights,
                                  jax.random.split(sub, batch.action.shape[0]))
        return states, metrics, key

    def self_updates(states, batch, key):
        return weighted_updates(states, batch, jnp.ones(batch.action.shape), key)

    def share_updates(states, share_batches, share_weights, key):
        """One share update per leading entry of ``share_batches`` (k, n, B, ...), with the
        per-sample weights ``share_weights`` (k, n, B)."""

        def one_share(carry, xs):
            st, k = carry
            sb, w = xs
            k, sub = jax.random.split(k)
            st, _ = vupdate(st, sb, w, jax.random.split(sub, sb.action.shape[0]))
            return (st, k), None

        (states, key), _ = jax.lax.scan(one_share, (states, key), (share_batches, share_weights))
        return states, key

    @jax.jit
    def share_step(states, batch, share_batches, share_weights, key):
        """Self update, then the share updates, in one call."""
        states, metrics, key = self_updates(states, batch, key)
        states, key = share_updates(states, share_batches, share_weights, key)
        return states, metrics, key

    @jax.jit
    def q_values(states, own_obs, own_action, shared_obs, shared_action):
        """Each task's online ``Q1(s, a)`` on its own batch and on the batches shared with it.

        ``own_*`` have leading axes (n, B), ``shared_*`` (k, n, B); returns (n, 1 + k, B): entry
        ``[i, 0]`` on task i's own batch, ``[i, 1 + s]`` on its s-th shared batch."""

        def per_task(state, obs, action, s_obs, s_action):
            all_obs = jnp.concatenate([obs[None], s_obs]).reshape((-1,) + obs.shape[1:])
            all_action = jnp.concatenate([action[None], s_action]).reshape(-1)
            q1, _ = learner.q_values(state, all_obs)
            q = jnp.take_along_axis(q1, all_action[:, None], axis=-1)[:, 0]
            return q.reshape(1 + s_obs.shape[0], -1)

        return jax.vmap(per_task, in_axes=(0, 0, 0, 1, 1))(states, own_obs, own_action,
                                                            shared_obs, shared_action)

    @jax.jit
    def alignment(states, own, second, shared):
        """Each task's ``cos(g_own, g_second)`` (n,) and ``cos(g_own, g_shared)`` (n, k), with
        ``g_x = learner.critic_grad(state, x)`` flattened; ``own``, ``second`` have leading
        axes (n, B), ``shared`` (k, n, B). A zero gradient has cosine 0 with everything."""

        def flat_grad(state, batch):
            leaves = jax.tree.leaves(learner.critic_grad(state, batch))
            return jnp.concatenate([x.ravel() for x in leaves])

        def cos(a, b):
            norms = jnp.linalg.norm(a) * jnp.linalg.norm(b)
            return jnp.where(norms > 0, jnp.dot(a, b) / jnp.where(norms > 0, norms, 1.0), 0.0)

        def per_task(state, own_b, second_b, shared_b):
            g = flat_grad(state, own_b)
            g_shared = jax.vmap(lambda b: flat_grad(state, b))(shared_b)
            return cos(g, flat_grad(state, second_b)), jax.vmap(lambda x: cos(g, x))(g_shared)

        return jax.vmap(per_task, in_axes=(0, 0, 0, 1))(states, own, second, shared)

    return ReplaySteps(act_all, jax.jit(self_updates), share_step, jax.jit(share_updates),
                       jax.jit(weighted_updates), q_values, alignment)


def overlap_rule() -> bool:
    """Whether a round dispatches its self update before the sharing rule runs on the host.

    JAX dispatches asynchronously, so the rule's NumPy work then overlaps XLA's self update,
    and the share updates follow in a second call (same updates, same order, same keys as the
    fused ``share_step``). That pays where the two can run at once: on an accelerator, or
    when this process may use a second CPU. A process pinned to one CPU (a sweep worker) keeps
    the one fused call: there the extra call cost 0.8 ms per 2-task round (benchmarks/NOTES.md).
    """
    if jax.default_backend() != "cpu":
        return True
    try:
        return len(os.sched_getaffinity(0)) >= 2
    except AttributeError:  # no affinity API (macOS)
        return (os.cpu_count() or 1) >= 2


# --------------------------------------------------------------------------- the round
@dataclasses.dataclass
class AlignMemory:
    """The align rule's last measured cosines per (receiver, partner) pair, kept between
    measurements when ``AlignConfig.every > 1`` (part of the run's checkpoint).

    ``self_cos[i, j]`` and ``share_cos[i, j]`` are receiver i's ``cos(g_own, g_second)`` and
    ``cos(g_own, g_shared)`` the last time j's batch was measured for it (NaN: never);
    ``rounds`` counts the update rounds that ran the rule."""

    self_cos: np.ndarray
    share_cos: np.ndarray
    rounds: int = 0


@dataclasses.dataclass
class PairHistory:
    """Running means, per (receiver, partner) pair, of what a rule that needs ``history``
    returned as ``ShareDecision.measured`` (part of the run's checkpoint): ``mean[i, j]`` (NaN:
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
                 measured: np.ndarray) -> None:
    """Fold one round's ``measured`` values (one per pair, in place) into ``history``: the
    running mean moves by ``max(1 / count, HISTORY_STEP)`` of the difference. A pair drawn twice
    in a round is folded once per draw, in order.

    >>> h = new_pair_history(2)
    >>> fold_history(h, np.array([0]), np.array([1]), np.array([0.5]))
    >>> fold_history(h, np.array([0]), np.array([1]), np.array([0.1]))
    >>> float(h.mean[0, 1]), int(h.count[0, 1]), bool(np.isnan(h.mean[1, 0]))
    (0.3, 2, True)
    """
    for i, j, value in zip(receivers, others, np.asarray(measured, np.float64)):
        history.count[i, j] += 1
        old = 0.0 if np.isnan(history.mean[i, j]) else history.mean[i, j]
        step = max(1.0 / history.count[i, j], HISTORY_STEP)
        history.mean[i, j] = old + step * (value - old)


def pair_history(state) -> PairHistory:
    """The run's :class:`PairHistory`, made empty on first use (a checkpoint written before it
    existed holds None)."""
    if state.pair_history is None:
        state.pair_history = new_pair_history(state.n_tasks)
    return state.pair_history


def new_align_memory(n: int) -> AlignMemory:
    """Nothing measured yet, for ``n`` tasks."""
    return AlignMemory(np.full((n, n), np.nan), np.full((n, n), np.nan))


def align_memory(state) -> AlignMemory:
    """The run's :class:`AlignMemory`, made empty on first use (a checkpoint written before it
    existed holds None)."""
    if state.align_memory is None:
        state.align_memory = new_align_memory(state.n_tasks)
    return state.align_memory


def alignment_due(memory: AlignMemory, receivers: np.ndarray, others: np.ndarray,
                  every: int) -> bool:
    """Whether this round measures the alignments: every ``every``-th round, and whenever a
    drawn pair has never been measured.

    >>> m = new_align_memory(2)
    >>> alignment_due(m, np.array([0, 1]), np.array([1, 0]), every=4)
    True
    >>> m.share_cos[:] = 0.5; m.rounds = 1
    >>> alignment_due(m, np.array([0, 1]), np.array([1, 0]), every=4)
    False
    >>> m.rounds = 4
    >>> alignment_due(m, np.array([0, 1]), np.array([1, 0]), every=4)
    True
    """
    return memory.rounds % every == 0 or bool(np.isnan(memory.share_cos[receivers, others]).any())


@dataclasses.dataclass(frozen=True)
class RoundContext:
    """What every round of a run uses and never changes: the learner, its replay settings, the
    rule and what it is handed, the reward label."""

    learner: ModuleType  # the replay learner's module
    steps: ReplaySteps
    hp: Any  # the learner's hyper-parameters (replay settings among them)
    rule: SharingRule
    groups: np.ndarray  # (n,) group id per task
    share_reward: str
    share_with: str
    features: str  # the ot rule's features (OTConfig.features)
    relabel: Relabel | None
    overlap: bool  # overlap_rule() of this process
    n_actions: int
    align_every: int = 1  # AlignConfig.every: the align rule measures every this many rounds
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


def to_batch(learner: ModuleType, t: Transitions, gamma: float | None = None):
    """The learner's batch; with ``gamma`` (n-step returns) each sample's discount is
    ``gamma ** steps`` of the m-step return its row holds."""
    discount = None if gamma is None else np.power(np.float32(gamma), t.steps, dtype=np.float32)
    return learner.Batch(t.obs, t.action, t.reward, t.next_obs, t.terminated, discount)


def act_and_store(state, ctx: RoundContext) -> None:
    """Step 1 of a round: every env of every agent steps once (``state.streams`` per task; the
    agent acts on them in one batch); the transitions are stored in the task's buffer, their
    rewards with the learner's count bonus (``count_bonus``, :mod:`otshare.train.novelty`) if
    it has one; the episode returns are the env's rewards alone."""
    m, streams, relabel = len(state.envs), state.streams, ctx.relabel
    if state.agent_step < ctx.hp.learning_starts:
        actions = state.rng.integers(0, ctx.n_actions, size=m)
    else:
        obs = state.obs if streams == 1 else state.obs.reshape(
            (m // streams, streams) + state.obs.shape[1:])
        acts, state.key = ctx.steps.act_all(state.learners, obs, state.key, ctx.sampled)
        actions = np.asarray(acts).reshape(m)
    next_obs = np.empty_like(state.obs)  # stored: the true successor (terminal obs too)
    current = np.empty_like(state.obs)  # acted on next: the reset obs after an episode end
    reward = np.zeros(m, np.float32)
    terminated = np.zeros(m, np.float32)
    new_pos = np.empty_like(state.pos)
    info_rec = np.zeros((m, state.buffers.data.info.shape[-1]), np.float32)
    ended = np.zeros(m, bool)
    for k, env in enumerate(state.envs):
        o, r, term, trunc, info = env.step(int(actions[k]))
        next_obs[k], current[k], reward[k], terminated[k] = o, o, r, float(term)
        ended[k] = term or trunc
        if relabel is not None:  # the step's own info, before a reset replaces it
            info_rec[k] = record_info(info, relabel)
        state.ep_return[k] += r
        if term or trunc:
            task = k // streams
            state.window.episode_returns[task].append(float(state.ep_return[k]))
            state.window.episode_successes[task].append(episode_success(env, term, float(r),
                                                                        info))
            state.ep_return[k] = 0.0
            current[k], info = env.reset()
        new_pos[k] = agent_position(info)
    stored = reward  # the env's reward, plus the exploration bonus if the learner has one
    if ctx.hp.count_bonus > 0:
        if state.visit_counts is None:
            state.visit_counts = new_counts(state.n_tasks)
        stored = reward + count_bonus(state.visit_counts, next_obs, streams, ctx.hp.count_bonus)
    state.buffers = add(
        state.buffers,
        Transitions(state.obs, actions.astype(np.int32), stored, next_obs, terminated,
                    state.pos, info_rec),
        ended, ctx.hp.n_step, ctx.hp.gamma, streams,
    )
    state.obs, state.pos = current, new_pos
    state.agent_step += streams


def update_round(state, ctx: RoundContext) -> dict:
    """Steps 2-5 of a round: self updates, the rule's weights, the reward label, share updates;
    returns the self updates' metrics (arrays over tasks).

    The round draws the own batches and one batch of each partner's buffer, then makes either
    one fused call (self then share updates) or, when the rule needs the learners after their
    self update (``q_values``) or its features can be computed while XLA works
    (:func:`overlap_rule`), the self update first and the share updates in a second call.
    """
    n, hp, steps = state.n_tasks, ctx.hp, ctx.steps
    tasks = np.arange(n)
    partners = other_tasks(n, ctx.share_with, state.rng)
    k = partners.shape[0]
    drawn = sample(state.buffers, np.concatenate([tasks] + list(partners)), hp.batch_size,
                   state.rng)
    own = Transitions(*(f[:n] for f in drawn))
    shared = Transitions(*(f[n:] for f in drawn))  # (k * n, B, ...): pair p = s * n + i
    batch = to_batch(ctx.learner, own, ctx.gamma)
    needs = ctx.rule.needs
    receivers, others = np.tile(tasks, k), partners.reshape(-1)
    # the align rule measures gradients after the self update on this round, or reuses each
    # pair's last cosines (AlignConfig.every): then its round needs no measurement at all
    aligns = bool(k) and "alignment" in needs and alignment_due(
        align_memory(state), receivers, others, ctx.align_every)
    mixed = ctx.share_update == "mixed"  # one update, on own and shared rows: after the rule
    split = bool(k) and not mixed and ("q_values" in needs or aligns
                                       or ("features" in needs and ctx.overlap))
    if split:  # dispatched: XLA runs the self update while the host goes on
        state.learners, metrics, state.key = steps.self_step(state.learners, batch, state.key)
    weights = np.zeros((k, n, hp.batch_size), np.float32)
    # the shared batches as the share updates see them (reward label applied), made before the
    # rule only for a rule that measures them (alignment), else only if some weight is not 0
    share_batches = None
    if aligns:
        share_batches = labelled_batches(ctx, shared, receivers, k, n)
    if k:
        inputs = rule_inputs(state, ctx, own, shared, receivers, others, k, batch, share_batches)
        dec = ctx.rule(inputs, state.rng)  # all k * n pairs at once
        w = np.asarray(dec.weight, np.float64)
        per_pair = w if w.ndim == 1 else w.mean(axis=1)
        weights[:] = np.broadcast_to(w[:, None] if w.ndim == 1 else w,
                                     (k * n, hp.batch_size)).reshape(weights.shape)
        for p in range(k * n):
            state.window.add_share(int(receivers[p]), int(others[p]), float(per_pair[p]),
                                   float(dec.d_self[p]), float(dec.d_share[p]))
        if "history" in needs:  # after the rule: a round's weights use the rounds before it
            fold_history(pair_history(state), receivers, others, dec.measured)
    if weights.any():
        if share_batches is None:
            share_batches = labelled_batches(ctx, shared, receivers, k, n)
        if mixed:
            rows, row_weights = mixed_batch(batch, share_batches, weights)
            state.learners, metrics, state.key = steps.weighted_step(state.learners, rows,
                                                                     row_weights, state.key)
        elif split:
            state.learners, state.key = steps.share_only(state.learners, share_batches, weights,
                                                         state.key)
        else:
            state.learners, metrics, state.key = steps.share_step(
                state.learners, batch, share_batches, weights, state.key)
    elif not split:
        state.learners, metrics, state.key = steps.self_step(state.learners, batch, state.key)
    return metrics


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
                                      shared.info, receivers, ctx.relabel)
    labelled = shared._replace(reward=reward, terminated=terminated)
    return to_batch(ctx.learner,
                    Transitions(*(f.reshape((k, n) + f.shape[1:]) for f in labelled)), ctx.gamma)


def rule_inputs(state, ctx: RoundContext, own: Transitions, shared: Transitions,
                receivers: np.ndarray, others: np.ndarray, k: int, own_batch=None,
                share_batches=None) -> RuleInputs:
    """What the rule declared it needs, for all ``k * n`` (receiver, other) pairs: features of
    the receiver's own batch, of a second own batch and of the shared batch; the receiver's
    Q-values (after its self update) on its own and on the shared batch; the task groups; the
    alignments of its critic gradients (after its self update) on its own batch (``own_batch``,
    the self update's) with a second own batch and with the shared, labelled, batch
    (``share_batches``), measured when ``share_batches`` is given and else each pair's last
    measured ones (:class:`AlignMemory`)."""
    n, hp, needs = state.n_tasks, ctx.hp, ctx.rule.needs
    tasks = np.arange(n)
    f_own = f_own_second = f_shared = np.zeros((k * n, 0, 0), np.float32)
    if "features" in needs:
        field = feature_field(ctx.features)
        # the second own batch of D_self: only the measured field is gathered
        f_own_second = features(sample_field(state.buffers, field, np.concatenate([tasks] * k),
                                       hp.batch_size, state.rng), ctx.features)
        f_own = features(getattr(own, field), ctx.features)
        f_own = np.concatenate([f_own] * k) if k > 1 else f_own
        f_shared = features(getattr(shared, field), ctx.features)
    q_own = q_shared = None
    if "q_values" in needs:  # the receivers' critics after this round's self update
        shape = (k, n) + shared.obs.shape[1:]
        q = np.asarray(ctx.steps.q_values(state.learners, own.obs, own.action,
                                          shared.obs.reshape(shape),
                                          shared.action.reshape(k, n, -1)))
        q_own = np.tile(q[:, 0], (k, 1))
        q_shared = q[:, 1:].transpose(1, 0, 2).reshape(k * n, -1)
    align_self = align_share = None
    if "alignment" in needs:
        memory = align_memory(state)
        if share_batches is not None:  # update_round found the measurement due (alignment_due)
            # a second own batch, whole: its gradient needs every field
            second = to_batch(ctx.learner, sample(state.buffers, tasks, hp.batch_size,
                                                  state.rng), ctx.gamma)
            cos_self, cos_share = (np.asarray(x, np.float64) for x in ctx.steps.alignment(
                state.learners, own_batch, second, share_batches))
            memory.self_cos[receivers, others] = np.tile(cos_self, k)  # pair p = s * n + i
            memory.share_cos[receivers, others] = cos_share.T.reshape(k * n)
        align_self = memory.self_cos[receivers, others]
        align_share = memory.share_cos[receivers, others]
        memory.rounds += 1
    history = pair_history(state).mean.copy() if "history" in needs else None
    return RuleInputs(receivers, others, f_own, f_own_second, f_shared, q_own, q_shared,
                      ctx.groups, align_self, align_share, history)


def other_tasks(n: int, mode: str, rng: np.random.Generator) -> np.ndarray:
    """Share partners, shape (k, n): entry [s, i] is the task whose batch agent i learns from."""
    if n == 1:
        return np.zeros((0, 1), int)
    if mode == "all":
        return np.stack([(np.arange(n) + s) % n for s in range(1, n)])
    offset = rng.integers(1, n, size=n)  # uniform over the other n - 1 tasks
    return ((np.arange(n) + offset) % n)[None]


def feature_field(kind: str) -> str:
    """The stored field the sharing distance is taken on (``features`` of ``OTConfig``)."""
    return "position" if kind == "position" else "obs"


def features(values: np.ndarray, kind: str) -> np.ndarray:
    """(tasks, B, F) float32 features from a sampled ``feature_field(kind)`` array."""
    if kind == "position":
        if np.isnan(values).any():
            raise UserError(
                "features=position needs tasks that report info['agent_pos']; use features=obs"
            )
        return values
    return values.reshape(values.shape[0], values.shape[1], -1).astype(np.float32)
