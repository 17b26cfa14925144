"""PPO with the clipped surrogate and GAE (Schulman et al. 2017; CleanRL ``ppo.py`` names).

PPO is on-policy, so each task is trained alone (:func:`otshare.train.onpolicy.train_task`): the
environment runs on the host (gymnasium), the per-step policy call and the whole update (``update_epochs`` passes of
shuffled minibatches) are jitted.

.. math::

    r_t(\\theta) &= \\exp(\\log\\pi_\\theta(a_t|s_t) - \\log\\pi_{old}(a_t|s_t)) \\\\
    L^{CLIP} &= -\\mathbb{E}_t \\min\\big(r_t \\hat A_t,\\;
                \\mathrm{clip}(r_t, 1 - \\epsilon, 1 + \\epsilon) \\hat A_t\\big) \\\\
    L &= L^{CLIP} + c_1 \\tfrac12 \\mathbb{E}_t (V_\\theta(s_t) - \\hat R_t)^2
         - c_2 \\mathbb{E}_t H(\\pi_\\theta(\\cdot|s_t))

Choices not fixed by the thesis's Table 4.2
------------------------------------------
* ``gae_lambda = 0.95`` (the PPO paper's and CleanRL's value).
* Horizon 600 is not a multiple of the minibatch 128: each epoch shuffles the 600 samples and cuts
  them into ``ceil(600 / 128) = 5`` minibatches, the last one padded with repeated indices that are
  masked out of every mean, so each sample is used exactly once per epoch.
* No value clipping (SB3's default; the table lists one clipping parameter, the policy's), advantage
  normalisation per minibatch, global gradient clipping at 0.5, Adam eps 1e-5 (CleanRL defaults).
* Time-limit truncation bootstraps: ``next_value = V(s_{t+1})`` of the true final observation, and
  only ``terminated`` zeroes it; the advantage recursion is cut at every episode end.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from otshare.agents.config import PPOConfig
from otshare.agents.networks import (
    EnvSpec,
    ObsNetwork,
    init_network,
    make_network,
    split_batch,
)
from otshare.errors import UserError

__all__ = [
    "PPOConfig",
    "PPOState",
    "Rollout",
    "init",
    "act",
    "act_with_value",
    "act_step",
    "update",
    "compute_gae",
    "rollout_gae",
    "clipped_surrogate_loss",
    "value_loss",
    "masked_mean",
    "ppo_loss",
]


class Rollout(NamedTuple):
    """``T`` consecutive transitions collected with the current policy (leading axis ``T``).

    Attributes
    ----------
    obs, next_obs : array, shape (T, *obs_shape)
        ``next_obs[t]`` is the observation returned by step ``t`` (the true final observation when
        the episode ended there, before the reset).
    action : int array, shape (T,)
    log_prob : float array, shape (T,)
        ``log pi_old(a_t | s_t)`` at collection time.
    value : float array, shape (T,)
        ``V_old(s_t)`` at collection time.
    reward : float array, shape (T,)
    terminated, truncated : float or bool array, shape (T,)
    """

    obs: jax.Array
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    terminated: jax.Array
    truncated: jax.Array


@struct.dataclass
class PPOState:
    """PPO learner state (a pytree; ``config`` and ``spec`` are static)."""

    params: dict
    """``{"actor": ..., "critic": ...}``."""
    opt_state: optax.OptState
    step: jax.Array
    """Number of updates (rollouts) applied."""
    config: PPOConfig = struct.field(pytree_node=False)
    spec: EnvSpec = struct.field(pytree_node=False)


def _actor(spec: EnvSpec, config: PPOConfig) -> ObsNetwork:
    return make_network(spec, spec.n_actions, config.hidden_sizes, config.encoder,
                        config.activation, 0.01)


def _critic(spec: EnvSpec, config: PPOConfig) -> ObsNetwork:
    return make_network(spec, 1, config.hidden_sizes, config.encoder, config.activation, 1.0)


def _optimiser(config: PPOConfig) -> optax.GradientTransformation:
    return optax.chain(
        optax.clip_by_global_norm(config.max_grad_norm),
        optax.adam(config.learning_rate, eps=config.adam_eps),
    )


def init(key: jax.Array, spec: EnvSpec, config: PPOConfig = PPOConfig()) -> PPOState:
    """Initialise actor and critic (orthogonal init, CleanRL gains) and the Adam state."""
    k_actor, k_critic = jax.random.split(key)
    params = {
        "actor": init_network(_actor(spec, config), k_actor),
        "critic": init_network(_critic(spec, config), k_critic),
    }
    return PPOState(
        params=params,
        opt_state=_optimiser(config).init(params),
        step=jnp.zeros((), jnp.int32),
        config=config,
        spec=spec,
    )


def _act(state: PPOState, obs: jax.Array, key: jax.Array, greedy):
    batch_obs, single = split_batch(obs, state.spec)
    logits = _actor(state.spec, state.config).apply(state.params["actor"], batch_obs)
    value = _critic(state.spec, state.config).apply(state.params["critic"], batch_obs)[:, 0]
    sampled = jax.random.categorical(key, logits, axis=-1)
    action = jnp.where(greedy, jnp.argmax(logits, axis=-1), sampled).astype(jnp.int32)
    log_prob = jnp.take_along_axis(jax.nn.log_softmax(logits), action[:, None], axis=-1)[:, 0]
    if single:
        return action[0], log_prob[0], value[0]
    return action, log_prob, value


@jax.jit
def act_with_value(state: PPOState, obs: jax.Array, key: jax.Array,
                   greedy: bool | jax.Array = False):
    """Sample an action and return it with its log-probability and the state value.

    Parameters
    ----------
    state : PPOState
    obs : array, shape obs_shape or (N, *obs_shape)
    key : jax PRNG key
    greedy : bool
        ``argmax`` instead of a sample (traced: switching it does not recompile).

    Returns
    -------
    action : int32 array, shape () or (N,)
    log_prob : float32 array, same shape
    value : float32 array, same shape
    """
    return _act(state, obs, key, greedy)


@jax.jit
def act(state: PPOState, obs: jax.Array, key: jax.Array, greedy: bool | jax.Array = False):
    """Sample ``a ~ pi(.|s)`` (or ``argmax pi`` when ``greedy``): the learner contract's act
    (:func:`act_with_value` also returns the log-probability and the value)."""
    return _act(state, obs, key, greedy)[0]


@jax.jit
def act_step(state: PPOState, obs: jax.Array, key: jax.Array, t: jax.Array):
    """``(action, log_prob, value)`` of rollout step ``t``: one dispatch per env step of the
    on-policy trainer (:mod:`otshare.train.onpolicy`), the step index folded into the rollout
    key in-jit."""
    return _act(state, obs, jax.random.fold_in(key, t), False)


# --------------------------------------------------------------------------- pure functions
def compute_gae(
    reward: jax.Array,
    value: jax.Array,
    next_value: jax.Array,
    terminated: jax.Array,
    done: jax.Array,
    gamma: float,
    gae_lambda: float,
) -> tuple[jax.Array, jax.Array]:
    """Generalised advantage estimation over one rollout.

    .. math::

        \\delta_t &= r_t + \\gamma (1 - \\mathrm{term}_t) V(s_{t+1}) - V(s_t) \\\\
        \\hat A_t &= \\delta_t + \\gamma \\lambda (1 - \\mathrm{done}_t) \\hat A_{t+1},
        \\qquad \\hat A_T = 0, \\qquad \\hat R_t = \\hat A_t + V(s_t)

    Parameters
    ----------
    reward, value, next_value : array, shape (T,)
        ``next_value[t] = V(s_{t+1})`` of the observation step ``t`` returned.
    terminated : array, shape (T,)
        1 where ``s_{t+1}`` is terminal (its value is not bootstrapped).
    done : array, shape (T,)
        1 where the episode ended at step ``t`` (terminated or truncated): the recursion is cut.
    gamma, gae_lambda : float

    Returns
    -------
    advantages, returns : arrays, shape (T,)

    Examples
    --------
    >>> import numpy as np
    >>> adv, ret = compute_gae(np.array([0., 1.]), np.zeros(2), np.zeros(2), np.array([0., 1.]),
    ...                        np.array([0., 1.]), gamma=0.5, gae_lambda=1.0)
    >>> np.asarray(adv).tolist()
    [0.5, 1.0]
    """
    reward = jnp.asarray(reward, jnp.float32)
    value = jnp.asarray(value, jnp.float32)
    next_value = jnp.asarray(next_value, jnp.float32)
    if not (reward.ndim == 1 and reward.shape == value.shape == next_value.shape
            and jnp.shape(terminated) == reward.shape == jnp.shape(done)):
        raise UserError(
            "compute_gae needs 1-D arrays of one length T; got reward "
            f"{reward.shape}, value {value.shape}, next_value {next_value.shape}, "
            f"terminated {jnp.shape(terminated)}, done {jnp.shape(done)}"
        )
    not_terminal = 1.0 - jnp.asarray(terminated, jnp.float32)
    not_done = 1.0 - jnp.asarray(done, jnp.float32)
    delta = reward + gamma * not_terminal * next_value - value

    def backward(next_adv, x):
        delta_t, not_done_t = x
        adv = delta_t + gamma * gae_lambda * not_done_t * next_adv
        return adv, adv

    _, advantages = jax.lax.scan(backward, jnp.zeros((), jnp.float32), (delta, not_done),
                                 reverse=True)
    return advantages, advantages + value


def rollout_gae(
    rollout: Rollout, next_value: jax.Array, gamma: float, gae_lambda: float
) -> tuple[jax.Array, jax.Array]:
    """:func:`compute_gae` of a rollout: ``terminated`` stops the bootstrap, and an episode end of
    either kind (``done = terminated or truncated``) cuts the recursion.

    Parameters
    ----------
    rollout : Rollout
    next_value : array, shape (T,)
        ``V(next_obs[t])``, the value of the observation step ``t`` returned.
    gamma, gae_lambda : float

    Returns
    -------
    advantages, returns : arrays, shape (T,)
    """
    terminated = jnp.asarray(rollout.terminated, jnp.float32)
    done = jnp.maximum(terminated, jnp.asarray(rollout.truncated, jnp.float32))
    return compute_gae(rollout.reward, rollout.value, next_value, terminated, done, gamma,
                       gae_lambda)


def masked_mean(x: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """Mean of ``x`` over the entries where ``mask`` is 1 (all entries when ``mask`` is None)."""
    if mask is None:
        return jnp.mean(x)
    return jnp.sum(x * mask) / jnp.maximum(jnp.sum(mask), 1.0)


def clipped_surrogate_loss(
    new_log_prob: jax.Array,
    old_log_prob: jax.Array,
    advantages: jax.Array,
    clip_coef: float,
    mask: jax.Array | None = None,
) -> jax.Array:
    """PPO's clipped policy loss (to minimise).

    .. math:: L = \\mathrm{mean}_t \\max(-\\hat A_t r_t,\\;
              -\\hat A_t \\mathrm{clip}(r_t, 1-\\epsilon, 1+\\epsilon)),
              \\quad r_t = e^{\\log\\pi_{new} - \\log\\pi_{old}}

    Parameters
    ----------
    new_log_prob, old_log_prob, advantages : array, shape (N,)
    clip_coef : float
        epsilon.
    mask : array, shape (N,), optional
        1 for samples that count.

    Returns
    -------
    scalar
    """
    ratio = jnp.exp(new_log_prob - old_log_prob)
    pg_loss1 = -advantages * ratio
    pg_loss2 = -advantages * jnp.clip(ratio, 1.0 - clip_coef, 1.0 + clip_coef)
    return masked_mean(jnp.maximum(pg_loss1, pg_loss2), mask)


def value_loss(
    new_value: jax.Array, returns: jax.Array, mask: jax.Array | None = None
) -> jax.Array:
    """``0.5 * mean((V - R)^2)`` (CleanRL's unclipped value loss)."""
    return 0.5 * masked_mean((new_value - returns) ** 2, mask)


class _Minibatch(NamedTuple):
    obs: jax.Array
    action: jax.Array
    old_log_prob: jax.Array
    advantages: jax.Array
    returns: jax.Array
    mask: jax.Array


def ppo_loss(params: dict, spec: EnvSpec, config: PPOConfig, mb: _Minibatch):
    """Total PPO loss on one (masked) minibatch and its parts.

    Returns
    -------
    loss : scalar
    aux : dict with ``pg_loss``, ``v_loss``, ``entropy``, ``approx_kl``, ``clipfrac``
    """
    logits = _actor(spec, config).apply(params["actor"], mb.obs)
    log_probs = jax.nn.log_softmax(logits)
    new_log_prob = jnp.take_along_axis(log_probs, mb.action[:, None], axis=-1)[:, 0]
    new_value = _critic(spec, config).apply(params["critic"], mb.obs)[:, 0]
    adv = mb.advantages
    if config.norm_adv:
        mean = masked_mean(adv, mb.mask)
        std = jnp.sqrt(masked_mean((adv - mean) ** 2, mb.mask))
        adv = (adv - mean) / (std + 1e-8)
    pg_loss = clipped_surrogate_loss(new_log_prob, mb.old_log_prob, adv, config.clip_coef, mb.mask)
    v_loss = value_loss(new_value, mb.returns, mb.mask)
    entropy = masked_mean(-jnp.sum(jnp.exp(log_probs) * log_probs, axis=-1), mb.mask)
    loss = pg_loss - config.ent_coef * entropy + config.vf_coef * v_loss
    log_ratio = new_log_prob - mb.old_log_prob
    ratio = jnp.exp(log_ratio)
    aux = {
        "pg_loss": pg_loss,
        "v_loss": v_loss,
        "entropy": entropy,
        "approx_kl": jax.lax.stop_gradient(masked_mean((ratio - 1.0) - log_ratio, mb.mask)),
        "clipfrac": jax.lax.stop_gradient(
            masked_mean((jnp.abs(ratio - 1.0) > config.clip_coef).astype(jnp.float32), mb.mask)
        ),
    }
    return loss, aux


def _check_rollout(rollout: Rollout, spec: EnvSpec) -> int:
    t = rollout.reward.shape[0] if rollout.reward.ndim == 1 else -1
    for name in Rollout._fields:
        shape = (t,) + spec.obs_shape if name in ("obs", "next_obs") else (t,)
        got = tuple(getattr(rollout, name).shape)
        if t < 0 or got != shape:
            raise UserError(f"rollout.{name} must have shape {shape} (T={t}), got {got}")
    return t


def update_body(state: PPOState, rollout: Rollout, key: jax.Array):
    """Unjitted body of :func:`update`."""
    config, spec = state.config, state.spec
    t = _check_rollout(rollout, spec)
    tx = _optimiser(config)
    next_value = _critic(spec, config).apply(state.params["critic"], rollout.next_obs)[:, 0]
    advantages, returns = rollout_gae(rollout, next_value, config.gamma, config.gae_lambda)
    n_mb, mb_size = config.num_minibatches, config.minibatch_size
    slots = jnp.arange(n_mb * mb_size)

    def minibatch_step(carry, idx_mask):
        params, opt_state = carry
        idx, mask = idx_mask
        mb = _Minibatch(rollout.obs[idx], rollout.action[idx], rollout.log_prob[idx],
                        advantages[idx], returns[idx], mask)
        (loss, aux), grads = jax.value_and_grad(ppo_loss, has_aux=True)(params, spec, config, mb)
        updates, opt_state = tx.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), dict(aux, loss=loss)

    def epoch_step(carry, epoch_key):
        perm = jax.random.permutation(epoch_key, t)
        idx = perm[slots % t].reshape(n_mb, mb_size)  # pad by wrapping round, masked below
        mask = (slots < t).astype(jnp.float32).reshape(n_mb, mb_size)
        return jax.lax.scan(minibatch_step, carry, (idx, mask))

    (params, opt_state), aux = jax.lax.scan(
        epoch_step, (state.params, state.opt_state), jax.random.split(key, config.update_epochs)
    )
    metrics = {name: jnp.mean(v) for name, v in aux.items()}
    var_ret = jnp.var(returns)
    metrics["explained_variance"] = jnp.where(
        var_ret > 0, 1.0 - jnp.var(returns - rollout.value) / var_ret, jnp.nan
    )
    metrics["value_mean"] = jnp.mean(rollout.value)
    metrics["advantage_mean"] = jnp.mean(advantages)
    return state.replace(params=params, opt_state=opt_state, step=state.step + 1), metrics


update = jax.jit(update_body)
update.__doc__ = """One PPO update on a rollout (jitted): GAE, then ``update_epochs`` passes of
shuffled minibatches of the clipped surrogate + value loss - entropy bonus.

Parameters
----------
state : PPOState
rollout : Rollout
    Leading axis ``T`` on every field, collected with ``state``'s policy.
key : jax PRNG key
    Shuffles the minibatches.

Returns
-------
state : PPOState
metrics : dict of str to scalar array
    ``loss``, ``pg_loss``, ``v_loss``, ``entropy``, ``approx_kl``, ``clipfrac`` (means over all
    minibatches of all epochs), ``explained_variance``, ``value_mean``, ``advantage_mean``.
"""
