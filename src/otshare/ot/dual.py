"""Kantorovich-Rubinstein dual estimate of W_1 with a gradient-penalty critic (thesis Algorithm 2)."""

from __future__ import annotations

from functools import partial
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._checks import check_count, check_pair, check_positive

__all__ = ["Critic", "dual_wasserstein"]


class Critic(nn.Module):
    """The test function ``f``: an MLP R^d -> R (no normalisation layers, as WGAN-GP advises)."""

    hidden: Sequence[int] = (64, 64)

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in self.hidden:
            x = nn.relu(nn.Dense(width)(x))
        return nn.Dense(1)(x)[..., 0]


def _critic_loss(params, critic, xb, yb, eps, gp_weight):
    """Algorithm 2's loss: E f(x) - E f(y) + lambda E (||grad f(x_hat)|| - 1)^2."""
    x_hat = eps[:, None] * xb + (1.0 - eps[:, None]) * yb
    grad_f = jax.vmap(jax.grad(lambda z: critic.apply(params, z)))(x_hat)
    penalty = jnp.mean((jnp.linalg.norm(grad_f + 1e-12, axis=1) - 1.0) ** 2)
    gap = jnp.mean(critic.apply(params, xb)) - jnp.mean(critic.apply(params, yb))
    return gap + gp_weight * penalty


@partial(jax.jit, static_argnames=("critic", "optimizer", "n_steps", "batch_size"))
def _train(params, opt_state, key, xs, ys, a, b, critic, optimizer, n_steps, batch_size, gp_weight):
    def step(carry, k):
        params, opt_state = carry
        kx, ky, ke = jax.random.split(k, 3)
        xb = xs[jax.random.choice(kx, xs.shape[0], (batch_size,), p=a)]
        yb = ys[jax.random.choice(ky, ys.shape[0], (batch_size,), p=b)]
        eps = jax.random.uniform(ke, (batch_size,))
        loss, grads = jax.value_and_grad(_critic_loss)(params, critic, xb, yb, eps, gp_weight)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), loss

    (params, opt_state), losses = jax.lax.scan(
        step, (params, opt_state), jax.random.split(key, n_steps)
    )
    return params, losses


def dual_wasserstein(
    x: np.ndarray,
    y: np.ndarray,
    a: np.ndarray | None = None,
    b: np.ndarray | None = None,
    *,
    n_steps: int = 2000,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    gp_weight: float = 10.0,
    hidden: Sequence[int] = (64, 64),
    seed: int = 0,
) -> float:
    r"""Dual (Kantorovich-Rubinstein) estimate of :math:`W_1` with a gradient-penalty critic.

    .. math::
        W_1(a, b) = \sup_{\|f\|_L \le 1} \mathbb{E}_{y \sim b} f(y) - \mathbb{E}_{x \sim a} f(x)

    The critic ``f`` (an MLP) minimises Algorithm 2's loss
    :math:`\mathbb{E} f(x) - \mathbb{E} f(y) + \lambda\,\mathbb{E}(\|\nabla f(\hat x)\|_2 - 1)^2`
    on minibatches, with :math:`\hat x = \epsilon x + (1-\epsilon) y`, :math:`\epsilon \sim U[0,1]`
    (Gulrajani et al. 2017); the estimate is :math:`\sum_j b_j f(y_j) - \sum_i a_i f(x_i)` over the
    full sets. The penalty only *encourages* unit gradients, so the result estimates :math:`W_1`
    (Euclidean ground metric) **up to the critic's effective Lipschitz factor** :math:`K`, i.e.
    :math:`K\,W_1`, and it is a stochastic optimisation: compare values from the same settings
    only. Use :func:`wasserstein` when an exact value is affordable.

    Parameters
    ----------
    x : ndarray, shape (n, d)
    y : ndarray, shape (m, d)
    a, b : ndarray, optional
        Weights (minibatches are drawn with these probabilities); uniform when omitted.
    n_steps : int
        Critic updates.
    batch_size : int
        Samples from each set per update.
    learning_rate : float
        Adam step size (betas 0.5, 0.9 as in WGAN-GP).
    gp_weight : float
        Gradient-penalty coefficient :math:`\lambda`.
    hidden : sequence of int
        Hidden widths of the critic.
    seed : int

    Returns
    -------
    float

    Examples
    --------
    >>> rng = np.random.default_rng(0); x = rng.normal(size=(256, 2))
    >>> abs(dual_wasserstein(x, x + [3.0, 0.0], n_steps=500) - 3.0) < 0.5
    True

    References
    ----------
    .. [1] Arjovsky, Chintala, Bottou, "Wasserstein GAN", ICML 2017.
    .. [2] Gulrajani et al., "Improved Training of Wasserstein GANs", NeurIPS 2017.
    """
    xs, ys, aw, bw = check_pair(x, y, a, b)
    n_steps = check_count(n_steps, "n_steps")
    batch_size = check_count(batch_size, "batch_size")
    learning_rate = check_positive(learning_rate, "learning_rate")
    gp_weight = check_positive(gp_weight, "gp_weight")
    critic = Critic(tuple(int(h) for h in hidden))
    key_init, key_train = jax.random.split(jax.random.PRNGKey(seed))
    xj, yj = jnp.asarray(xs, jnp.float32), jnp.asarray(ys, jnp.float32)
    params = critic.init(key_init, xj[:1])
    optimizer = optax.adam(learning_rate, b1=0.5, b2=0.9)
    params, _ = _train(
        params,
        optimizer.init(params),
        key_train,
        xj,
        yj,
        jnp.asarray(aw, jnp.float32),
        jnp.asarray(bw, jnp.float32),
        critic,
        optimizer,
        n_steps,
        batch_size,
        gp_weight,
    )
    fx = np.asarray(critic.apply(params, xj), np.float64)
    fy = np.asarray(critic.apply(params, yj), np.float64)
    return float(bw @ fy - aw @ fx)
