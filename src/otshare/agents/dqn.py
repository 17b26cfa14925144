"""Double DQN with a dueling head and n-step returns (van Hasselt et al. 2016; Wang et al. 2016;
Hessel et al. 2018 "Rainbow" for the n-step targets) in pure JAX, as a replay learner.

.. math::

    Q(s, \\cdot) &= V(s) + A(s, \\cdot) - \\tfrac{1}{|A|}\\sum_a A(s, a)
        \\qquad \\text{(dueling head; plain } Q \\text{ without it)} \\\\
    a^* &= \\arg\\max_a Q_\\theta(s', a) \\quad \\text{(double; } \\bar Q \\text{ picks without it)} \\\\
    y &= r + \\gamma_m (1 - d)\\, \\bar Q(s', a^*)
        - \\alpha \\big(\\max_b \\bar Q(s, b) - \\bar Q(s, a)\\big) \\\\
    L &= \\frac1B \\sum_i w_i\\, \\ell\\big(Q_\\theta(s_i, a_i) - y_i\\big)

with ``r`` the discounted sum of the ``m`` rewards a buffer row holds (``m <= n_step``, cut at the
episode's end), ``gamma_m = gamma ** m`` its discount (the batch's ``discount``; ``gamma`` for
one-step rows), ``d`` the *terminated* flag (a time-limit truncation bootstraps), ``\\bar Q`` the
Polyak-averaged target network, ``alpha`` the advantage-learning coefficient (Bellemare et al.
2016, ``advantage_learning``; 0 by default: the plain target; the term widens every action gap
by ``1 / (1 - alpha)`` at its fixed point, so that a greedy policy whose values differ by a
step's discount does not turn on the spot, docs/agents.md) and ``l`` the Huber loss (delta 1)
or the squared error. ``w`` is
the per-sample weight (1 for the agent's own batch, the sharing rule's for a shared one);
as in :mod:`otshare.agents.sac` the loss is divided by ``B``, not by ``sum(w)``, and an update
whose weights are all zero leaves the state unchanged.

Exploration is epsilon-greedy, epsilon falling linearly from ``epsilon_start`` to
``epsilon_end`` over ``exploration_updates`` updates (the trainer's random warm-up of
``learning_starts`` steps comes first). ``act(..., greedy=True)`` is the argmax.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import optax
from flax import struct
from jax.flatten_util import ravel_pytree

from otshare.agents.batch import Batch, check_batch
from otshare.agents.config import DQNConfig
from otshare.agents.networks import (
    EnvSpec,
    ObsNetwork,
    init_network,
    make_network,
    split_batch,
)
from otshare.errors import UserError

__all__ = ["Batch", "DQNConfig", "DQNState", "METRIC_NAMES", "act", "advantage_learning",
           "critic_grad", "epsilon", "init", "params_tree", "q_values", "restore", "td_errors",
           "td_target", "update", "update_body"]

METRIC_NAMES: tuple[str, ...] = ("q_loss", "q_values", "target_q", "epsilon")
"""The metrics :func:`update` returns, in this order."""


@struct.dataclass
class DQNState:
    """Everything one DQN agent learns (a pytree; ``config`` and ``spec`` are static)."""

    q_params: jax.Array
    """The Q network's parameters raveled into one vector (:func:`params_tree` gives the tree)."""
    q_target_params: jax.Array
    """The target network's, raveled the same way."""
    opt_state: optax.OptState
    """The optimiser's state on the raveled parameters (its moments are vectors too)."""
    step: jax.Array
    """Number of (non-empty) updates applied."""
    config: DQNConfig = struct.field(pytree_node=False)
    spec: EnvSpec = struct.field(pytree_node=False)


def _q_net(spec: EnvSpec, config: DQNConfig) -> ObsNetwork:
    out = spec.n_actions + 1 if config.dueling else spec.n_actions
    return make_network(spec, out, config.hidden_sizes, config.encoder)


def _optimiser(config: DQNConfig) -> optax.GradientTransformation:
    return optax.chain(optax.clip_by_global_norm(config.max_grad_norm),
                       optax.adam(config.learning_rate, eps=config.adam_eps))


@functools.lru_cache(maxsize=None)
def _unravel(spec: EnvSpec, config: DQNConfig):
    """The map from the Q network's raveled parameter vector back to its tree (shapes only)."""
    shapes = jax.eval_shape(lambda: init_network(_q_net(spec, config), jax.random.key(0)))
    with jax.ensure_compile_time_eval():
        return ravel_pytree(jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), shapes))[1]


def params_tree(state: DQNState, target: bool = False) -> dict:
    """The online (``target``: the target) Q network's parameters as flax's tree."""
    return _unravel(state.spec, state.config)(state.q_target_params if target else state.q_params)


def restore(states: DQNState) -> DQNState:
    """Stacked states (leading axis: tasks) in the raveled layout. Checkpoints of the earlier
    layout kept the parameters, the target's and the Adam moments as flax trees; each such
    tree is raveled per task, in ``ravel_pytree``'s leaf order, which :func:`params_tree`
    undoes (exact: the values are only moved). States already raveled are returned as they are.
    """
    def is_tree(x):
        return isinstance(x, Mapping)

    def vravel(x):
        return jax.vmap(lambda t: ravel_pytree(t)[0])(x) if is_tree(x) else x

    return states.replace(q_params=vravel(states.q_params),
                          q_target_params=vravel(states.q_target_params),
                          opt_state=jax.tree.map(vravel, states.opt_state, is_leaf=is_tree))


def _q(params: jax.Array, obs: jax.Array, spec: EnvSpec, config: DQNConfig) -> jax.Array:
    """The Q values at ``obs`` of the network whose raveled parameters are ``params``."""
    if isinstance(params, Mapping):
        raise UserError("this DQN state keeps its parameters as a tree, as earlier otshare "
                        "versions did; load it through dqn.restore (the trainer and "
                        "otshare.train.policy do), which ravels them")
    out = _q_net(spec, config).apply(_unravel(spec, config)(params), obs)
    if not config.dueling:
        return out
    value, adv = out[..., :1], out[..., 1:]
    return value + adv - adv.mean(axis=-1, keepdims=True)


def init(key: jax.Array, spec: EnvSpec, config: DQNConfig = DQNConfig()) -> DQNState:
    """The Q network (target = a copy) and its optimiser state."""
    params = ravel_pytree(init_network(_q_net(spec, config), key))[0]
    return DQNState(params, jnp.copy(params), _optimiser(config).init(params),
                    jnp.zeros((), jnp.int32), config, spec)


def epsilon(config: DQNConfig, step: jax.Array) -> jax.Array:
    """The exploration rate after ``step`` updates (linear, then constant).

    >>> round(float(epsilon(DQNConfig(epsilon_start=1.0, epsilon_end=0.1,
    ...                                   exploration_updates=10), 5)), 6)
    0.55
    """
    frac = jnp.clip(jnp.asarray(step, jnp.float32) / config.exploration_updates, 0.0, 1.0)
    return config.epsilon_start + frac * (config.epsilon_end - config.epsilon_start)


def q_values(state: DQNState, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Online ``(Q, Q)`` on a batch ``(B, *obs_shape)``, shapes (B, A): one critic, given twice
    for the replay-learner contract (rules that need Q-values read the first)."""
    q = _q(state.q_params, obs, state.spec, state.config)
    return q, q


@jax.jit
def act(state: DQNState, obs: jax.Array, key: jax.Array, greedy: bool | jax.Array = False):
    """Epsilon-greedy action (``greedy``: the argmax); obs of shape obs_shape or (N, *obs_shape)."""
    batch_obs, single = split_batch(obs, state.spec)
    q = _q(state.q_params, batch_obs, state.spec, state.config)
    k_explore, k_action = jax.random.split(key)
    explore = jax.random.uniform(k_explore, q.shape[:1]) < epsilon(state.config, state.step)
    random_action = jax.random.randint(k_action, q.shape[:1], 0, state.spec.n_actions)
    action = jnp.where(jnp.logical_and(explore, jnp.logical_not(greedy)), random_action,
                       jnp.argmax(q, axis=-1)).astype(jnp.int32)
    return action[0] if single else action


def td_target(next_q_online: jax.Array, next_q_target: jax.Array, reward: jax.Array,
              terminated: jax.Array, discount: jax.Array | float, double: bool) -> jax.Array:
    """``r + discount (1 - d) Qbar(s', a*)``; ``a*`` from the online Q if ``double``, else from
    the target Q (then the max of ``Qbar``). Shapes (B, A), (B, A), (B,), (B,) -> (B,).

    >>> import jax.numpy as jnp
    >>> online, target = jnp.array([[1.0, 3.0]]), jnp.array([[2.0, 0.5]])
    >>> float(td_target(online, target, jnp.array([1.0]), jnp.array([0.0]), 0.5, True)[0])
    1.25
    >>> float(td_target(online, target, jnp.array([1.0]), jnp.array([0.0]), 0.5, False)[0])
    2.0
    """
    pick = jnp.argmax(next_q_online if double else next_q_target, axis=-1)
    value = jnp.take_along_axis(next_q_target, pick[:, None], axis=-1)[:, 0]
    return reward + discount * (1.0 - terminated) * value


def advantage_learning(target: jax.Array, q_target_at_s: jax.Array, action: jax.Array,
                       alpha: float) -> jax.Array:
    """``target - alpha (max_b Qbar(s, b) - Qbar(s, a))``, the advantage-learning target
    (Bellemare et al. 2016). Shapes (B,), (B, A), (B,) -> (B,).

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> q = jnp.array([[1.0, 3.0], [2.0, 0.0]])
    >>> [float(x) for x in advantage_learning(jnp.array([1.0, 1.0]), q, jnp.array([0, 0]), 0.5)]
    [0.0, 1.0]
    """
    q_a = jnp.take_along_axis(q_target_at_s, action[:, None], axis=-1)[:, 0]
    return target - alpha * (jnp.max(q_target_at_s, axis=-1) - q_a)


def _td_loss(state: DQNState, batch: Batch, weight: jax.Array):
    """``(loss_fn, target)``: ``loss_fn(q_params) -> (L, Q(s, a))``, the weighted TD loss of the
    module docstring on ``batch`` against its (constant) targets ``target`` (B,)."""
    config, spec = state.config, state.spec
    reward = batch.reward.astype(jnp.float32)
    terminated = batch.terminated.astype(jnp.float32)
    discount = config.gamma if batch.discount is None else batch.discount.astype(jnp.float32)
    next_online = _q(state.q_params, batch.next_obs, spec, config)
    if config.advantage_learning:  # the target network at s and s' in one pass
        both = _q(state.q_target_params, jnp.concatenate([batch.obs, batch.next_obs]), spec,
                  config)
        target_at_s, next_target = jnp.split(both, 2)
    else:
        next_target = _q(state.q_target_params, batch.next_obs, spec, config)
    target = td_target(next_online, next_target, reward, terminated, discount, config.double)
    if config.advantage_learning:
        target = advantage_learning(target, target_at_s, batch.action, config.advantage_learning)
    target = jax.lax.stop_gradient(target)

    def loss_fn(params):
        q = _q(params, batch.obs, spec, config)
        q_a = jnp.take_along_axis(q, batch.action[:, None], axis=-1)[:, 0]
        err = q_a - target
        per_sample = optax.huber_loss(err, delta=1.0) if config.huber else 0.5 * err ** 2
        return jnp.mean(weight * per_sample), q_a

    return loss_fn, target


def critic_grad(state: DQNState, batch: Batch) -> jax.Array:
    """The gradient of the TD loss on ``batch`` (every weight 1) with respect to the online Q
    parameters, at ``state`` (a vector like ``state.q_params``; for rules that need
    ``alignment``, :mod:`otshare.train.round`)."""
    weight = check_batch(batch, jnp.ones(batch.action.shape[:1]), state.spec)
    loss_fn, _ = _td_loss(state, batch, weight)
    return jax.grad(lambda p: loss_fn(p)[0])(state.q_params)


def td_errors(state: DQNState, batch: Batch) -> jax.Array:
    """The TD error on every row of ``batch``, ``Q(s, a) - y`` (B,), with ``y`` the target of
    the TD loss (module docstring; for rules that need ``td_errors``,
    :mod:`otshare.train.round`)."""
    weight = check_batch(batch, jnp.ones(batch.action.shape[:1]), state.spec)
    loss_fn, target = _td_loss(state, batch, weight)
    return loss_fn(state.q_params)[1] - target


def update_body(state: DQNState, batch: Batch, weight: jax.Array, key: jax.Array):
    """One update on ``batch`` with per-sample ``weight`` (unjitted; :func:`update` is its jitted
    form; the trainer ``vmap``-s this body over tasks). Returns the new state and the metrics
    :data:`METRIC_NAMES`: ``q_loss`` (the weighted loss), ``q_values`` (mean Q(s, a)),
    ``target_q`` (mean target), ``epsilon`` (before the update). An all-zero ``weight`` returns
    ``state`` unchanged.

    The parameters, the target's and the optimiser's moments are each one vector (the network
    unravels its parameters where it applies them), so the clipped Adam step, the Polyak target
    and the all-zero guard are one kernel each, not one per layer: the same arithmetic element
    by element. At these network sizes XLA's CPU update is bound by the number of kernels it
    launches, not by its FLOPs (benchmarks/dqn_update.py; docs/performance.md)."""
    del key  # the update draws nothing
    config = state.config
    weight = check_batch(batch, weight, state.spec)
    loss_fn, target = _td_loss(state, batch, weight)
    (loss, q_a), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.q_params)
    updates, opt_state = _optimiser(config).update(grads, state.opt_state, state.q_params)
    params = state.q_params + updates
    step = state.step + 1
    move = (step % config.target_network_frequency) == 0
    target_params = jnp.where(
        move, optax.incremental_update(params, state.q_target_params, config.tau),
        state.q_target_params)
    new_state = state.replace(q_params=params, q_target_params=target_params,
                              opt_state=opt_state, step=step)
    active = jnp.any(weight != 0)
    new_state = jax.tree.map(lambda new, old: jnp.where(active, new, old), new_state, state)
    metrics = {"q_loss": loss, "q_values": jnp.mean(q_a), "target_q": jnp.mean(target),
               "epsilon": epsilon(config, state.step)}
    return new_state, metrics


update = jax.jit(update_body)
