"""The jitted calls a replay learner's round makes, built once per learner module, and the
learner's batch from stored transitions.

All agents' states are stacked along a leading task axis and updated by one jitted, ``vmap``-ed
call (:func:`replay_steps`); :func:`overlap_rule` says whether a round dispatches its self update
before the rule runs on the host.
"""

from __future__ import annotations

import functools
import os
from types import ModuleType
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from otshare.train.buffer import Transitions

__all__ = ["ReplaySteps", "alignment_step", "overlap_rule", "q_values_step", "replay_steps",
           "stack", "td_errors_step", "to_batch"]


def stack(trees: list) -> Any:
    """Stack pytrees along a new leading (task) axis."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


class ReplaySteps(NamedTuple):
    """The jitted calls a round makes, built once per learner module (:func:`replay_steps`)."""

    act_all: Any  # (states, obs, key, greedy) -> (actions, key)
    self_step: Any  # (states, batch, key) -> (states, metrics, key)
    share_step: Any  # (states, batch, share_batches, share_weights, key) -> (states, metrics, key)
    share_only: Any  # (states, share_batches, share_weights, key) -> (states, key)
    weighted_step: Any  # (states, batch, weights, key) -> (states, metrics, key)
    q_values: Any  # (states, own_obs, own_action, shared_obs, shared_action) -> (n, 1 + k, B)
    alignment: Any  # (states, own, second, shared) -> (cos_self (n,), cos_share (n, k))
    td_errors: Any  # (states, own, shared) -> (n, 1 + k, B)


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

    return ReplaySteps(act_all, jax.jit(self_updates), share_step, jax.jit(share_updates),
                       jax.jit(weighted_updates), q_values_step(learner),
                       alignment_step(learner), td_errors_step(learner))


def q_values_step(learner: ModuleType):
    """The jitted ``q_values`` call of :class:`ReplaySteps` for a replay learner's module."""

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

    return q_values


def td_errors_step(learner: ModuleType):
    """The jitted ``td_errors`` call of :class:`ReplaySteps` for a replay learner's module."""

    @jax.jit
    def td_errors(states, own, shared):
        """Each task's TD errors (``learner.td_errors``) on its own batch and on the batches
        shared with it. ``own`` has leading axes (n, B), ``shared`` (k, n, B); returns (n, 1 +
        k, B): entry ``[i, 0]`` on task i's own batch, ``[i, 1 + s]`` on its s-th shared
        batch."""

        def per_task(state, own_b, shared_b):
            mine = learner.td_errors(state, own_b)
            theirs = jax.vmap(lambda b: learner.td_errors(state, b))(shared_b)
            return jnp.concatenate([mine[None], theirs])

        return jax.vmap(per_task, in_axes=(0, 0, 1))(states, own, shared)

    return td_errors


def alignment_step(learner: ModuleType):
    """The jitted ``alignment`` call of :class:`ReplaySteps` for a replay learner's module."""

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

    return alignment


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


def to_batch(learner: ModuleType, t: Transitions, gamma: float | None = None):
    """The learner's batch; with ``gamma`` (n-step returns) each sample's discount is
    ``gamma ** steps`` of the m-step return its row holds."""
    discount = None if gamma is None else np.power(np.float32(gamma), t.steps, dtype=np.float32)
    return learner.Batch(t.obs, t.action, t.reward, t.next_obs, t.terminated, discount)
