"""A window of rounds as one compiled program: acting, the rooms' steps, the buffer writes, the
batches, the rule and the updates of every round between two evaluations, in one ``lax.scan``.

The rounds are those of :mod:`otshare.train.round` (thesis Algorithm 6, one environment per
task): every agent acts, its room steps (a new episode starts where one ended), the transition
goes into its buffer (n-step rows extended in place, :mod:`otshare.train.fused.buffer`); once
updates are due (``learning_starts``, ``update_frequency``, ``gradient_steps``), every agent
makes its self update, the rule weighs the shared batches (its JAX form,
:class:`otshare.sharing.FusedRule`, on the receivers after their self update, as the host path
gives a rule that reads Q-values), and every receiver makes its share updates. What changes is
a :class:`Carry`; what a round reports is a :class:`RoundLog`, which the host folds into the
logging window (:mod:`otshare.train.fused.run`).

Every random draw comes from the carry's JAX key: the partners, the batches' rows, the warm-up
actions, the rooms' layouts, the rule's directions. So the fused path repeats itself seed for
seed, but it does not repeat the host path's draws (NumPy's generator, MiniGrid's seeded
resets); the two agree in distribution, which ``benchmarks/fused_compare.py`` measures.

A :class:`Program` is built once per run's settings; its ``window`` and ``evaluate`` are jitted
and ``vmap``-ed over a leading seed axis of the carry, so several seeds run as one program.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from otshare.envs import jax_rooms
from otshare.sharing.protocol import FusedRule, RuleInputs
from otshare.train.buffer import Transitions
from otshare.train.fused.buffer import (
    DeviceBuffers,
    add_device,
    init_device_buffers,
    sample_device,
    sample_device_field,
)
from otshare.train.steps import q_values_step, stack

__all__ = ["Carry", "Program", "RoundLog", "Settings", "build_program", "init_carries",
           "init_carry", "seed_slice", "stack_seeds"]


@dataclasses.dataclass(frozen=True)
class Settings:
    """What a fused run's program is built from (every field static)."""

    learner: Any  # the learner's module
    hp: Any  # its hyper-parameters (a ReplaySettings subclass)
    spec: Any  # its EnvSpec
    rooms: tuple  # one JaxRoom per task
    rule: FusedRule
    skip_share: bool  # the rule's weight is always 0: no share update is made
    groups: tuple[int, ...]
    share_with: str  # "random" or "all"
    eval_episodes: int
    eval_greedy: bool

    @property
    def n_tasks(self) -> int:
        return len(self.rooms)

    @property
    def partners(self) -> int:
        """Partners per receiver in an update (``k``)."""
        if self.n_tasks == 1:
            return 0
        return self.n_tasks - 1 if self.share_with == "all" else 1


class Carry(NamedTuple):
    """What a round changes, for one seed: the stacked learners (leading task axis), the
    buffers, each task's room state, the views acted on, the agents' cells (float32, as the
    host path stores them), the open episodes' returns, and the key."""

    learners: Any
    buffers: DeviceBuffers
    rooms: tuple  # one RoomState per task
    obs: jax.Array  # (n, 7, 7, 3) uint8
    pos: jax.Array  # (n, 2) float32
    ep_return: jax.Array  # (n,) float32
    key: jax.Array


class RoundLog(NamedTuple):
    """What one round reports: the self updates' metrics summed over its ``updates`` (dict of
    (n,) arrays), the episodes that ended (flag, return and success per task), and each
    update's share decisions, (G, P) arrays for ``G = gradient_steps`` (P pairs)."""

    updates: jax.Array  # () int32
    metrics: dict
    ended: jax.Array  # (n,) bool
    episode_return: jax.Array  # (n,) float32
    episode_success: jax.Array  # (n,) float32
    receiver: jax.Array  # (G, P) int32
    other: jax.Array  # (G, P) int32
    weight: jax.Array  # (G, P) float32: the pair's mean weight
    d_self: jax.Array  # (G, P) float32
    d_share: jax.Array  # (G, P) float32


class Program(NamedTuple):
    """The compiled calls of a fused run (:func:`build_program`), over a leading seed axis:
    ``window(carry, steps) -> (carry, logs)`` runs one round per entry of ``steps`` (the agent
    step before it, the same for every seed); ``evaluate(learners, keys) -> (returns,
    successes)``, (seeds, n) each."""

    window: Callable
    evaluate: Callable
    settings: Settings


# --------------------------------------------------------------------------- start
def init_carry(settings: Settings, seed: int) -> Carry:
    """A seed's carry at step 0: the learners initialised as the host path initialises them
    (``PRNGKey(seed)`` split into the run key and one key per task), empty buffers, every room
    reset with a key split from the run key."""
    n, hp = settings.n_tasks, settings.hp
    key = jax.random.PRNGKey(seed)
    key, *init_keys = jax.random.split(key, n + 1)
    learners = stack([settings.learner.init(k, settings.spec, hp) for k in init_keys])
    key, reset_key = jax.random.split(key)
    states, views = zip(*(jax_rooms.reset(room, k) for room, k in
                          zip(settings.rooms, jax.random.split(reset_key, n))))
    buffers = init_device_buffers(n, hp.buffer_size, tuple(settings.spec.obs_shape), jnp.uint8)
    return Carry(learners, buffers, tuple(states), jnp.stack(views),
                 jnp.stack([s.pos for s in states]).astype(jnp.float32),
                 jnp.zeros(n, jnp.float32), key)


def init_carries(settings: Settings, seeds: list[int]) -> Carry:
    """The carries of ``seeds`` at step 0 (:func:`init_carry`), stacked on the seed axis."""
    return stack_seeds([init_carry(settings, s) for s in seeds])


# --------------------------------------------------------------------------- one round
def _act(settings: Settings, carry: Carry, key: jax.Array, warm_up: jax.Array) -> jax.Array:
    """Every agent's action: uniform before ``learning_starts``, else sampled from its policy."""
    n = settings.n_tasks

    def uniform():
        return jax.random.randint(key, (n,), 0, settings.spec.n_actions, jnp.int32)

    def sampled():
        keys = jax.random.split(key, n)
        act = jax.vmap(settings.learner.act, in_axes=(0, 0, 0, None))
        return act(carry.learners, carry.obs, keys, False).astype(jnp.int32)

    return jax.lax.cond(warm_up, uniform, sampled)


def _step_rooms(settings: Settings, carry: Carry, actions: jax.Array, key: jax.Array):
    """Every room steps once; a room whose episode ended is reset (its new view is acted on
    next, the stored successor is the last view). Returns the new room states, the views to
    act on, the stored successors, rewards, terminations, episode ends and the new cells."""
    keys = jax.random.split(key, settings.n_tasks)
    states, current, successor, reward, terminated, ended = [], [], [], [], [], []
    for i, room in enumerate(settings.rooms):
        state, view, r, term, trunc = jax_rooms.step(room, carry.rooms[i], actions[i])
        fresh, fresh_view = jax_rooms.reset(room, keys[i])
        done = term | trunc
        states.append(jax.tree.map(lambda a, b, d=done: jnp.where(d, a, b), fresh, state))
        current.append(jnp.where(done, fresh_view, view))
        successor.append(view)
        reward.append(r)
        terminated.append(term)
        ended.append(done)
    pos = jnp.stack([s.pos for s in states]).astype(jnp.float32)
    return (tuple(states), jnp.stack(current), jnp.stack(successor), jnp.stack(reward),
            jnp.stack(terminated), jnp.stack(ended), pos)


def _to_batch(settings: Settings, t: Transitions):
    """The learner's batch of sampled rows (``gamma ** steps`` discounts with n-step rows)."""
    discount = None
    if settings.hp.n_step > 1:
        discount = jnp.power(jnp.float32(settings.hp.gamma), t.steps.astype(jnp.float32))
    return settings.learner.Batch(t.obs, t.action, t.reward, t.next_obs, t.terminated, discount)


def _partners(settings: Settings, key: jax.Array) -> jax.Array:
    """(k, n): entry [s, i] is the task whose batch agent i learns from (as ``other_tasks``)."""
    n = settings.n_tasks
    if settings.share_with == "all":
        return jnp.stack([(jnp.arange(n) + s) % n for s in range(1, n)])
    offset = jax.random.randint(key, (n,), 1, n)
    return ((jnp.arange(n) + offset) % n)[None]


def _features(settings: Settings, rows: jax.Array) -> jax.Array:
    """(P, B, F) float32 features from the sampled field of the rule's feature kind."""
    if settings.rule.features == "position":
        return rows.astype(jnp.float32)
    return rows.reshape(rows.shape[0], rows.shape[1], -1).astype(jnp.float32)


def _rule_inputs(settings: Settings, learners, buffers, own: Transitions,
                 shared: Transitions, receivers, others, key) -> RuleInputs:
    """What the rule's JAX form reads (its ``needs``), for the round's ``k * n`` pairs."""
    n, k, b = settings.n_tasks, settings.partners, settings.hp.batch_size
    empty = jnp.zeros((k * n, 0, 0), jnp.float32)
    fields = {"own": empty, "own_second": empty, "shared": empty}
    if "features" in settings.rule.needs:
        name = "position" if settings.rule.features == "position" else "obs"
        second = sample_device_field(buffers, name, jnp.tile(jnp.arange(n), k), b, key)
        own_f = _features(settings, getattr(own, name))
        fields.update(own=jnp.concatenate([own_f] * k), own_second=_features(settings, second),
                      shared=_features(settings, getattr(shared, name)))
    if "q_values" in settings.rule.needs:
        q = q_values_step(settings.learner)(
            learners, own.obs, own.action, shared.obs.reshape((k, n) + shared.obs.shape[1:]),
            shared.action.reshape(k, n, -1))
        fields.update(q_own=jnp.tile(q[:, 0], (k, 1)),
                      q_shared=q[:, 1:].transpose(1, 0, 2).reshape(k * n, -1))
    return RuleInputs(receivers, others, groups=jnp.asarray(settings.groups), **fields)


def _update(settings: Settings, learners, buffers, key):
    """One update of every agent: its self update, the rule, its share updates. Returns the
    learners, the self updates' metrics, and the decision's (P,) log."""
    n, k, b = settings.n_tasks, settings.partners, settings.hp.batch_size
    vupdate = jax.vmap(settings.learner.update_body)
    k_partner, k_draw, k_self, k_second, k_rule, k_share = jax.random.split(key, 6)
    partners = _partners(settings, k_partner) if k else jnp.zeros((0, n), jnp.int32)
    drawn = sample_device(buffers, jnp.concatenate([jnp.arange(n), partners.reshape(-1)]), b,
                          k_draw)
    own = Transitions(*(None if f is None else f[:n] for f in drawn))
    learners, metrics = vupdate(learners, _to_batch(settings, own), jnp.ones((n, b)),
                                jax.random.split(k_self, n))
    nan = jnp.full((k * n,), jnp.nan, jnp.float32)
    receivers = jnp.tile(jnp.arange(n), k).astype(jnp.int32)
    others = partners.reshape(-1).astype(jnp.int32)
    if k == 0 or settings.skip_share:
        return learners, metrics, (receivers, others, jnp.zeros((k * n,), jnp.float32), nan, nan)
    shared = Transitions(*(None if f is None else f[n:] for f in drawn))
    inputs = _rule_inputs(settings, learners, buffers, own, shared, receivers, others, k_second)
    decision = settings.rule.decide(inputs, k_rule)
    weight = jnp.asarray(decision.weight, jnp.float32)
    per_sample = jnp.broadcast_to(weight[:, None] if weight.ndim == 1 else weight, (k * n, b))
    share_batch = _to_batch(settings, Transitions(
        *(None if f is None else f.reshape((k, n) + f.shape[1:]) for f in shared)))
    weights = per_sample.reshape(k, n, b)
    for s, sub in enumerate(jax.random.split(k_share, k)):
        one = jax.tree.map(lambda x, s=s: x[s], share_batch)
        learners, _ = vupdate(learners, one, weights[s], jax.random.split(sub, n))
    log = (receivers, others, per_sample.mean(axis=1),
           jnp.asarray(decision.d_self, jnp.float32), jnp.asarray(decision.d_share, jnp.float32))
    return learners, metrics, log


def _updates(settings: Settings, learners, buffers, key, due: jax.Array):
    """The round's ``gradient_steps`` updates if ``due``, else none (zero metrics, no log)."""
    g = settings.hp.gradient_steps

    def run(learners):
        metrics_sum, logs = None, []
        for sub in jax.random.split(key, g):
            learners, metrics, log = _update(settings, learners, buffers, sub)
            metrics_sum = metrics if metrics_sum is None else jax.tree.map(
                jnp.add, metrics_sum, metrics)
            logs.append(log)
        stacked = tuple(jnp.stack(x) for x in zip(*logs))
        return learners, jax.tree.map(lambda m: m.astype(jnp.float32), metrics_sum), stacked

    shapes = jax.eval_shape(run, learners)

    def skip(learners):
        return (learners,) + jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes[1:])

    return jax.lax.cond(due, run, skip, learners)


def _round(settings: Settings, carry: Carry, t: jax.Array) -> tuple[Carry, RoundLog]:
    """One round from agent step ``t`` (module docstring)."""
    hp = settings.hp
    key, k_act, k_env, k_upd = jax.random.split(carry.key, 4)
    actions = _act(settings, carry, k_act, t < hp.learning_starts)
    rooms, current, successor, reward, terminated, ended, pos = _step_rooms(
        settings, carry, actions, k_env)
    n = settings.n_tasks
    step = Transitions(carry.obs, actions, reward, successor, terminated.astype(jnp.float32),
                       carry.pos, jnp.zeros((n, 0), jnp.float32))
    buffers = add_device(carry.buffers, step, ended, hp.n_step, hp.gamma)
    after = t + 1
    due = (after >= hp.learning_starts) & (after % hp.update_frequency == 0)
    learners, metrics, (receiver, other, weight, d_self, d_share) = _updates(
        settings, carry.learners, buffers, k_upd, due)
    ep_return = carry.ep_return + reward
    success = (terminated & (reward > 0)).astype(jnp.float32)
    log = RoundLog(jnp.where(due, hp.gradient_steps, 0).astype(jnp.int32), metrics, ended,
                   ep_return, success, receiver, other, weight, d_self, d_share)
    carry = Carry(learners, buffers, rooms, current, pos, jnp.where(ended, 0.0, ep_return), key)
    return carry, log


# --------------------------------------------------------------------------- evaluation
def _evaluate_task(settings: Settings, learner_state, room, key: jax.Array):
    """Mean return and success of ``eval_episodes`` episodes of one task's learner, each from
    its own key (``fold_in(key, episode)``), run to their end (``max_steps`` steps at most)."""

    def episode(k):
        k_reset, k_act = jax.random.split(k)
        state, view = jax_rooms.reset(room, k_reset)

        def body(c, _):
            state, view, done, ret, succ, k = c
            k, sub = jax.random.split(k)
            action = settings.learner.act(learner_state, view, sub, settings.eval_greedy)
            state2, view2, r, term, trunc = jax_rooms.step(room, state, action)
            live = ~done
            ret = ret + jnp.where(live, r, 0.0)
            succ = jnp.where(live & term, (r > 0).astype(jnp.float32), succ)
            return (state2, view2, done | term | trunc, ret, succ, k), None

        start = (state, view, jnp.asarray(False), jnp.float32(0.0), jnp.float32(0.0), k_act)
        (_, _, _, ret, succ, _), _ = jax.lax.scan(body, start, None, length=room.max_steps)
        return ret, succ

    keys = jax.vmap(lambda e: jax.random.fold_in(key, e))(jnp.arange(settings.eval_episodes))
    returns, successes = jax.vmap(episode)(keys)
    return returns.mean(), successes.mean()


def _evaluate(settings: Settings, learners, key: jax.Array):
    """(n,) mean returns and successes of every task (task ``i`` from ``fold_in(key, i)``)."""
    out = [_evaluate_task(settings, jax.tree.map(lambda x, i=i: x[i], learners), room,
                          jax.random.fold_in(key, i))
           for i, room in enumerate(settings.rooms)]
    returns, successes = zip(*out)
    return jnp.stack(returns), jnp.stack(successes)


# --------------------------------------------------------------------------- the program
def build_program(settings: Settings) -> Program:
    """The jitted, seed-``vmap``-ed window and evaluation of ``settings`` (:class:`Program`)."""

    def window(carry: Carry, steps: jax.Array):
        return jax.lax.scan(lambda c, t: _round(settings, c, t), carry, steps)

    evaluate = jax.vmap(lambda learners, key: _evaluate(settings, learners, key))
    return Program(jax.jit(jax.vmap(window, in_axes=(0, None)), donate_argnums=0),
                   jax.jit(evaluate), settings)


def stack_seeds(carries: list[Carry]) -> Carry:
    """Carries of several seeds stacked along a new leading axis (the program's seed axis)."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *carries)


def seed_slice(carry: Carry, s: int) -> Carry:
    """Seed ``s``'s carry of a stacked one, on the host (NumPy arrays)."""
    return jax.tree.map(lambda x: np.asarray(x[s]), carry)
