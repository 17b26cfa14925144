"""Discrete Soft Actor-Critic (Christodoulou 2019; CleanRL ``sac_atari.py`` names) in pure JAX.

With a finite action set every expectation over the policy is an exact sum over actions, so the
learner needs no reparameterisation and no sampling inside the update:

.. math::

    y &= r + \\gamma (1 - d) \\sum_a \\pi(a|s') \\big[\\min_k \\bar Q_k(s', a)
          - \\alpha \\log \\pi(a|s')\\big] \\\\
    L_Q &= \\frac1B \\sum_i w_i \\big(Q_1(s_i, a_i) - y_i\\big)^2
          + \\frac1B \\sum_i w_i \\big(Q_2(s_i, a_i) - y_i\\big)^2 \\\\
    L_\\pi &= \\frac1B \\sum_i w_i \\sum_a \\pi(a|s_i)\\big[\\alpha \\log \\pi(a|s_i)
          - \\min_k Q_k(s_i, a)\\big] \\\\
    L_\\alpha &= \\frac1B \\sum_i w_i \\sum_a \\pi(a|s_i)\\big[-\\alpha
          (\\log \\pi(a|s_i) + \\bar H)\\big], \\qquad \\alpha = e^{\\log\\alpha}

(``SACConfig.actor_q="mean"`` puts ``(Q_1 + Q_2) / 2`` in the actor's loss in place of
``min_k Q_k``; ``entropy_backup=False`` drops ``- alpha log pi`` from ``y``), with ``d`` the
*terminated* flag (a time-limit truncation still bootstraps), ``\\bar Q_k`` the
Polyak-averaged targets (``target <- (1 - tau) target + tau online``; the thesis's "Polyak 0.95" is
``tau = 0.05``) and ``\\bar H`` the target entropy. ``w`` is the per-sample weight of the batch
(thesis Algorithm 6: 1 for the agent's own batch, the sharing rule's weight for a shared one).

Weights and normalisation
-------------------------
Each loss is ``mean_i(w_i * l_i)``: the batch mean of the weighted per-sample losses, divided by the
batch size ``B`` and **not** by ``sum(w)``; so a weight of 0.5 on every sample halves the losses and
their gradients, and a sample with weight 0 contributes nothing. Two consequences worth knowing:

* Adam divides by a running RMS of the gradients, so a *constant* factor on *every* update is almost
  invisible to it. What the weight changes is the size of a shared step relative to the agent's
  own steps, which share the same Adam moments (Algorithm 6 alternates them).
* An update whose weights are all zero is a true no-op: the state comes back unchanged (Adam's
  moments are not decayed, the target is not moved, ``step`` is not advanced). Without that guard a
  zero-gradient Adam step would still move the parameters along the old momentum.

Target entropy
--------------
Table 4.5 gives "target entropy 0.4" without a unit. We read it as a *fraction of the maximum
entropy* ``log |A|`` (``target_entropy = 0.4 * log|A|``, CleanRL's ``target_entropy_scale``), the
convention of the discrete-SAC implementations the thesis builds on (Christodoulou 2019 uses 0.98,
CleanRL 0.89): a fraction is meaningful for any action count, whereas 0.4 nats would ask a 7-action
agent for a much more deterministic policy than a 3-action one. For 3 actions the two readings
differ little (0.44 against 0.40 nats); set ``target_entropy_nats`` to use an absolute value.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import optax
from flax import struct

from otshare.agents.batch import Batch, check_batch
from otshare.agents.config import ActorQ, SACConfig
from otshare.agents.networks import (
    EnvSpec,
    ObsNetwork,
    init_network,
    make_network,
    split_batch,
)

__all__ = [
    "SACConfig",
    "SACState",
    "Batch",
    "init",
    "act",
    "update",
    "update_body",
    "critic_grad",
    "td_errors",
    "soft_target",
    "critic_loss",
    "actor_loss",
    "alpha_loss",
    "target_entropy",
    "policy",
    "q_values",
    "polyak_update",
    "METRIC_NAMES",
]

METRIC_NAMES: tuple[str, ...] = ("qf1_loss", "qf2_loss", "qf_loss", "actor_loss", "alpha_loss",
                                 "alpha", "entropy", "target_entropy", "qf1_values")
"""The metrics :func:`update` returns, in this order."""


@struct.dataclass
class SACState:
    """Everything one discrete-SAC agent learns (a pytree; ``config`` and ``spec`` are static)."""

    actor_params: dict
    qf1_params: dict
    qf2_params: dict
    qf1_target_params: dict
    qf2_target_params: dict
    log_alpha: jax.Array
    actor_opt_state: optax.OptState
    q_opt_state: optax.OptState
    alpha_opt_state: optax.OptState
    step: jax.Array
    """Number of (non-empty) updates applied."""
    config: SACConfig = struct.field(pytree_node=False)
    spec: EnvSpec = struct.field(pytree_node=False)


# --------------------------------------------------------------------------- networks, optimisers
def _actor(spec: EnvSpec, config: SACConfig) -> ObsNetwork:
    # small output gain: the initial policy is close to uniform
    return make_network(spec, spec.n_actions, config.hidden_sizes, config.encoder, "relu", 0.01)


def _qf(spec: EnvSpec, config: SACConfig) -> ObsNetwork:
    return make_network(spec, spec.n_actions, config.hidden_sizes, config.encoder, "relu", 1.0)


def _optimisers(config: SACConfig):
    return (
        optax.adam(config.policy_lr, eps=config.adam_eps),
        optax.adam(config.q_lr, eps=config.adam_eps),
        optax.adam(config.alpha_lr, eps=config.adam_eps),
    )


def target_entropy(config: SACConfig, n_actions: int) -> float:
    """Target entropy in nats: ``target_entropy_nats`` if set, else ``scale * log(n_actions)``."""
    if config.target_entropy_nats is not None:
        return float(config.target_entropy_nats)
    return float(config.target_entropy_scale * math.log(n_actions))


def init(key: jax.Array, spec: EnvSpec, config: SACConfig = SACConfig()) -> SACState:
    """Initialise actor, twin critics (targets = copies), optimiser states and ``log_alpha``.

    Parameters
    ----------
    key : jax PRNG key
    spec : EnvSpec
    config : SACConfig

    Returns
    -------
    SACState
    """
    k_actor, k_qf1, k_qf2 = jax.random.split(key, 3)
    actor_params = init_network(_actor(spec, config), k_actor)
    qf1_params = init_network(_qf(spec, config), k_qf1)
    qf2_params = init_network(_qf(spec, config), k_qf2)
    log_alpha = jnp.asarray(math.log(config.alpha), jnp.float32)
    actor_tx, q_tx, alpha_tx = _optimisers(config)
    return SACState(
        actor_params=actor_params,
        qf1_params=qf1_params,
        qf2_params=qf2_params,
        qf1_target_params=jax.tree.map(jnp.copy, qf1_params),
        qf2_target_params=jax.tree.map(jnp.copy, qf2_params),
        log_alpha=log_alpha,
        actor_opt_state=actor_tx.init(actor_params),
        q_opt_state=q_tx.init({"qf1": qf1_params, "qf2": qf2_params}),
        alpha_opt_state=alpha_tx.init(log_alpha),
        step=jnp.zeros((), jnp.int32),
        config=config,
        spec=spec,
    )


# --------------------------------------------------------------------------- pure loss functions
def soft_target(
    next_probs: jax.Array,
    next_log_probs: jax.Array,
    next_q1_target: jax.Array,
    next_q2_target: jax.Array,
    reward: jax.Array,
    terminated: jax.Array,
    alpha: jax.Array | float,
    gamma: float,
) -> jax.Array:
    """Soft Bellman target with an exact expectation over actions.

    .. math:: y = r + \\gamma (1 - d) \\sum_a \\pi(a|s')[\\min(\\bar Q_1, \\bar Q_2)(s', a)
              - \\alpha \\log \\pi(a|s')]

    Parameters
    ----------
    next_probs, next_log_probs : array, shape (B, A)
        Policy at ``s'``.
    next_q1_target, next_q2_target : array, shape (B, A)
        Target critics at ``s'``.
    reward, terminated : array, shape (B,)
    alpha : scalar
    gamma : float or array of shape (B,)
        The discount of the bootstrapped value (``gamma ** m`` per sample for m-step returns).

    Returns
    -------
    array, shape (B,)
    """
    min_q = jnp.minimum(next_q1_target, next_q2_target)
    next_v = jnp.sum(next_probs * (min_q - alpha * next_log_probs), axis=-1)
    return reward + gamma * (1.0 - terminated.astype(next_v.dtype)) * next_v


def critic_loss(
    q1: jax.Array, q2: jax.Array, action: jax.Array, target: jax.Array, weight: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Weighted squared TD errors of the twin critics (CleanRL's ``qf1_loss``, ``qf2_loss``).

    .. math:: L_k = \\frac1B \\sum_i w_i (Q_k(s_i, a_i) - y_i)^2, \\quad L_Q = L_1 + L_2

    Parameters
    ----------
    q1, q2 : array, shape (B, A)
    action : int array, shape (B,)
    target : array, shape (B,)
        Soft target ``y`` (treated as a constant).
    weight : array, shape (B,)

    Returns
    -------
    qf1_loss, qf2_loss : scalars
    """
    target = jax.lax.stop_gradient(target)
    q1_a = jnp.take_along_axis(q1, action[:, None], axis=-1)[:, 0]
    q2_a = jnp.take_along_axis(q2, action[:, None], axis=-1)[:, 0]
    return jnp.mean(weight * (q1_a - target) ** 2), jnp.mean(weight * (q2_a - target) ** 2)


def actor_loss(
    probs: jax.Array,
    log_probs: jax.Array,
    q1: jax.Array,
    q2: jax.Array,
    alpha: jax.Array | float,
    weight: jax.Array,
    combine: ActorQ = "min",
) -> jax.Array:
    """Weighted discrete-SAC policy loss; critics and alpha are constants here.

    .. math:: L_\\pi = \\frac1B \\sum_i w_i \\sum_a \\pi(a|s_i)[\\alpha \\log \\pi(a|s_i)
              - \\min(Q_1, Q_2)(s_i, a)]

    with ``(Q_1 + Q_2) / 2`` in place of the minimum when ``combine="mean"``
    (``SACConfig.actor_q``).

    Parameters
    ----------
    probs, log_probs : array, shape (B, A)
    q1, q2 : array, shape (B, A)
    alpha : scalar
    weight : array, shape (B,)
    combine : {"min", "mean"}
        How the twin critics are combined.

    Returns
    -------
    scalar
    """
    q = jnp.minimum(q1, q2) if combine == "min" else 0.5 * (q1 + q2)
    q = jax.lax.stop_gradient(q)
    alpha = jax.lax.stop_gradient(alpha)
    per_sample = jnp.sum(probs * (alpha * log_probs - q), axis=-1)
    return jnp.mean(weight * per_sample)


def alpha_loss(
    log_alpha: jax.Array,
    probs: jax.Array,
    log_probs: jax.Array,
    target_entropy: float,
    weight: jax.Array,
) -> jax.Array:
    """Weighted temperature loss (CleanRL form, with ``alpha = exp(log_alpha)``).

    .. math:: L_\\alpha = \\frac1B \\sum_i w_i \\sum_a \\pi(a|s_i)[-\\alpha(\\log \\pi(a|s_i)
              + \\bar H)] = \\frac1B \\sum_i w_i \\, \\alpha \\, (H(\\pi(\\cdot|s_i)) - \\bar H)

    Its gradient lowers alpha while the entropy is above ``target_entropy`` and raises it below.

    Parameters
    ----------
    log_alpha : scalar
    probs, log_probs : array, shape (B, A)
        Policy at ``s`` (constants here).
    target_entropy : float
        In nats.
    weight : array, shape (B,)

    Returns
    -------
    scalar
    """
    probs = jax.lax.stop_gradient(probs)
    log_probs = jax.lax.stop_gradient(log_probs)
    per_sample = jnp.sum(probs * (-jnp.exp(log_alpha) * (log_probs + target_entropy)), axis=-1)
    return jnp.mean(weight * per_sample)


def polyak_update(online, target, tau: float):
    """``target <- (1 - tau) * target + tau * online``, leaf-wise."""
    return optax.incremental_update(online, target, tau)


# --------------------------------------------------------------------------- act / forward helpers
def policy(state: SACState, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(probs, log_probs)`` of the actor on a batch ``(B, *obs_shape)``; shapes (B, A)."""
    logits = _actor(state.spec, state.config).apply(state.actor_params, obs)
    return jax.nn.softmax(logits), jax.nn.log_softmax(logits)


def q_values(state: SACState, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Online ``(Q1, Q2)`` on a batch ``(B, *obs_shape)``; shapes (B, A)."""
    qf = _qf(state.spec, state.config)
    return qf.apply(state.qf1_params, obs), qf.apply(state.qf2_params, obs)


@jax.jit
def act(state: SACState, obs: jax.Array, key: jax.Array, greedy: bool | jax.Array = False):
    """Sample ``a ~ pi(.|s)`` (or ``argmax pi`` when ``greedy``).

    Parameters
    ----------
    state : SACState
    obs : array, shape obs_shape or (N, *obs_shape)
    key : jax PRNG key
    greedy : bool
        Traced, so switching it does not recompile.

    Returns
    -------
    int32 array, shape () or (N,)
    """
    batch_obs, single = split_batch(obs, state.spec)
    logits = _actor(state.spec, state.config).apply(state.actor_params, batch_obs)
    sampled = jax.random.categorical(key, logits, axis=-1)
    action = jnp.where(greedy, jnp.argmax(logits, axis=-1), sampled).astype(jnp.int32)
    return action[0] if single else action


# --------------------------------------------------------------------------- the update
def _batch_target(state: SACState, batch: Batch) -> jax.Array:
    """The soft target ``y`` (B,) of ``batch`` (:func:`soft_target`) from the target critics
    and the current policy at ``s'``."""
    config, spec = state.config, state.spec
    actor_net, qf_net = _actor(spec, config), _qf(spec, config)
    next_logits = actor_net.apply(state.actor_params, batch.next_obs)
    return soft_target(
        jax.nn.softmax(next_logits),
        jax.nn.log_softmax(next_logits),
        qf_net.apply(state.qf1_target_params, batch.next_obs),
        qf_net.apply(state.qf2_target_params, batch.next_obs),
        batch.reward.astype(jnp.float32),
        batch.terminated.astype(jnp.float32),
        jnp.exp(state.log_alpha) if config.entropy_backup else 0.0,
        config.gamma if batch.discount is None else batch.discount.astype(jnp.float32),
    )


def _critic_loss_fn(state: SACState, batch: Batch, weight: jax.Array):
    """``q_loss_fn({"qf1": ..., "qf2": ...}) -> (L_Q, (L_1, L_2))``: the twin critics' weighted
    loss (:func:`critic_loss`) on ``batch`` against the soft target (:func:`_batch_target`)."""
    qf_net = _qf(state.spec, state.config)
    next_target = _batch_target(state, batch)

    def q_loss_fn(q_params):
        qf1_loss, qf2_loss = critic_loss(
            qf_net.apply(q_params["qf1"], batch.obs),
            qf_net.apply(q_params["qf2"], batch.obs),
            batch.action,
            next_target,
            weight,
        )
        return qf1_loss + qf2_loss, (qf1_loss, qf2_loss)

    return q_loss_fn


def critic_grad(state: SACState, batch: Batch) -> dict:
    """The gradient of the twin critics' loss on ``batch`` (every weight 1) with respect to
    ``{"qf1": ..., "qf2": ...}`` at ``state`` (for rules that need ``alignment``,
    :mod:`otshare.train.round`)."""
    weight = check_batch(batch, jnp.ones(batch.action.shape[:1]), state.spec)
    q_params = {"qf1": state.qf1_params, "qf2": state.qf2_params}
    return jax.grad(lambda p: _critic_loss_fn(state, batch, weight)(p)[0])(q_params)


def td_errors(state: SACState, batch: Batch) -> jax.Array:
    """The first critic's TD error on every row of ``batch``, ``Q1(s, a) - y`` (B,), with
    ``y`` the soft target its loss is trained towards (:func:`critic_loss`; for rules that
    need ``td_errors``, :mod:`otshare.train.round`)."""
    check_batch(batch, jnp.ones(batch.action.shape[:1]), state.spec)
    q1, _ = q_values(state, batch.obs)
    q1_a = jnp.take_along_axis(q1, batch.action[:, None], axis=-1)[:, 0]
    return q1_a - _batch_target(state, batch)


def update_body(state: SACState, batch: Batch, weight: jax.Array, key: jax.Array):
    """One discrete-SAC update on ``batch`` with per-sample ``weight`` (unjitted: :func:`update` is its
    jitted form; the trainer ``vmap``-s this body over tasks and fuses it into larger jitted steps,
    :mod:`otshare.train.round`).

    Order (as CleanRL ``sac_atari.py``): critics on the soft target; actor against the updated
    critics; temperature on the pre-step policy; Polyak target. Every loss is ``mean_i(w_i l_i)``
    (see the module docstring); an all-zero ``weight`` returns ``state`` unchanged.

    Parameters
    ----------
    state : SACState
    batch : Batch
        Leading axis ``B`` on every field.
    weight : array, shape (B,) or scalar
        Multiplies the critic, actor and temperature loss of each sample.
    key : jax PRNG key
        Unused by the discrete update (kept for the learner contract).

    Returns
    -------
    state : SACState
    metrics : dict of str to scalar array
        ``qf1_loss``, ``qf2_loss``, ``qf_loss``, ``actor_loss``, ``alpha_loss``, ``alpha`` (before the
        step), ``entropy`` (mean policy entropy on ``batch.obs``, nats), ``target_entropy``,
        ``qf1_values`` (mean Q1(s, a)); :data:`METRIC_NAMES`.
    """
    del key  # exact expectations: the discrete update draws nothing (kept for the contract)
    config, spec = state.config, state.spec
    weight = check_batch(batch, weight, spec)
    actor_net, qf_net = _actor(spec, config), _qf(spec, config)
    actor_tx, q_tx, alpha_tx = _optimisers(config)
    alpha = jnp.exp(state.log_alpha)

    # 1.-2. the twin critics on the soft target
    q_loss_fn = _critic_loss_fn(state, batch, weight)
    q_params = {"qf1": state.qf1_params, "qf2": state.qf2_params}
    (qf_loss, (qf1_loss, qf2_loss)), q_grads = jax.value_and_grad(q_loss_fn, has_aux=True)(q_params)
    q_updates, q_opt_state = q_tx.update(q_grads, state.q_opt_state, q_params)
    q_params = optax.apply_updates(q_params, q_updates)

    # 3. actor against the freshly updated critics (as CleanRL)
    q1_s = qf_net.apply(q_params["qf1"], batch.obs)
    q2_s = qf_net.apply(q_params["qf2"], batch.obs)

    def pi_loss_fn(actor_params):
        logits = actor_net.apply(actor_params, batch.obs)
        probs, log_probs = jax.nn.softmax(logits), jax.nn.log_softmax(logits)
        return (actor_loss(probs, log_probs, q1_s, q2_s, alpha, weight, config.actor_q),
                (probs, log_probs))

    (pi_loss, (probs, log_probs)), actor_grads = jax.value_and_grad(pi_loss_fn, has_aux=True)(
        state.actor_params
    )
    actor_updates, actor_opt_state = actor_tx.update(
        actor_grads, state.actor_opt_state, state.actor_params
    )
    actor_params = optax.apply_updates(state.actor_params, actor_updates)

    # 4. temperature, on the policy before its step (as CleanRL)
    h_target = target_entropy(config, spec.n_actions)
    a_loss, alpha_grad = jax.value_and_grad(alpha_loss)(
        state.log_alpha, probs, log_probs, h_target, weight
    )
    if config.autotune:
        alpha_updates, alpha_opt_state = alpha_tx.update(alpha_grad, state.alpha_opt_state)
        log_alpha = optax.apply_updates(state.log_alpha, alpha_updates)
    else:
        alpha_opt_state, log_alpha = state.alpha_opt_state, state.log_alpha

    # 5. Polyak target
    step = state.step + 1
    move = (step % config.target_network_frequency) == 0
    qf1_target = jax.tree.map(
        lambda new, old: jnp.where(move, new, old),
        polyak_update(q_params["qf1"], state.qf1_target_params, config.tau),
        state.qf1_target_params,
    )
    qf2_target = jax.tree.map(
        lambda new, old: jnp.where(move, new, old),
        polyak_update(q_params["qf2"], state.qf2_target_params, config.tau),
        state.qf2_target_params,
    )

    new_state = state.replace(
        actor_params=actor_params,
        qf1_params=q_params["qf1"],
        qf2_params=q_params["qf2"],
        qf1_target_params=qf1_target,
        qf2_target_params=qf2_target,
        log_alpha=log_alpha,
        actor_opt_state=actor_opt_state,
        q_opt_state=q_opt_state,
        alpha_opt_state=alpha_opt_state,
        step=step,
    )
    # an all-zero weight is a no-op (see the module docstring)
    active = jnp.any(weight != 0)
    new_state = jax.tree.map(lambda new, old: jnp.where(active, new, old), new_state, state)

    entropy = -jnp.sum(probs * log_probs, axis=-1)
    q1_a = jnp.take_along_axis(q1_s, batch.action[:, None], axis=-1)[:, 0]
    metrics = {
        "qf1_loss": qf1_loss,
        "qf2_loss": qf2_loss,
        "qf_loss": qf_loss,
        "actor_loss": pi_loss,
        "alpha_loss": a_loss,
        "alpha": alpha,
        "entropy": jnp.mean(entropy),
        "target_entropy": jnp.asarray(h_target, jnp.float32),
        "qf1_values": jnp.mean(q1_a),
    }
    return new_state, metrics


update = jax.jit(update_body)
