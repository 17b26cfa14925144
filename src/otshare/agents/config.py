"""The learners' hyper-parameters as frozen dataclasses, apart from the learners themselves, so
that reading or writing a configuration (the command line, ``config.json``) needs no JAX.

:mod:`otshare.agents.sac` and :mod:`otshare.agents.ppo` re-export them.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from otshare import checks
from otshare.errors import UserError

__all__ = ["ActorQ", "DQNConfig", "Encoder", "PPOConfig", "ReplaySettings", "SACConfig",
           "updates_due"]

Encoder = Literal["flat", "conv"]
ActorQ = Literal["min", "mean"]


def updates_due(hp: ReplaySettings, before: int, after: int) -> int:
    """The updates a replay learner makes while each task's env steps go from ``before`` to
    ``after``: ``gradient_steps`` for every step ``s`` in ``(before, after]`` with
    ``s >= learning_starts`` and ``s % update_frequency == 0`` (``hp``: a replay learner's
    hyper-parameters). One round of one env per task (``after = before + 1``) is the thesis's
    "update at every step from learning_starts on"; a round of 8 envs with ``update_frequency``
    4 makes 2 (a replay ratio of 0.25). The trainer's rounds
    (:func:`otshare.train.round.play_round`) and compare's cost columns both count with this.

    >>> from types import SimpleNamespace as hp
    >>> updates_due(hp(learning_starts=0, update_frequency=4, gradient_steps=1), 0, 8)
    2
    >>> updates_due(hp(learning_starts=20, update_frequency=1, gradient_steps=1), 0, 40)
    21
    >>> updates_due(hp(learning_starts=10, update_frequency=3, gradient_steps=2), 8, 12)
    2
    """
    first = max(before + 1, hp.learning_starts)
    if after < first:
        return 0
    every = hp.update_frequency
    return hp.gradient_steps * (after // every - (first - 1) // every)


def _positive(cfg, names: tuple[str, ...]) -> None:
    for name in names:
        if not getattr(cfg, name) > 0:
            raise UserError(f"{type(cfg).__name__}.{name} must be > 0, got {getattr(cfg, name)!r}")


def _unit(cfg, names: tuple[str, ...]) -> None:
    for name in names:
        if not 0.0 <= getattr(cfg, name) <= 1.0:
            raise UserError(f"{type(cfg).__name__}.{name} must be in [0, 1], got "
                             f"{getattr(cfg, name)}")


def _network(cfg) -> None:
    name = type(cfg).__name__
    if cfg.encoder not in ("flat", "conv"):
        raise UserError(f"{name}.encoder must be 'flat' or 'conv', got {cfg.encoder!r}")
    if not cfg.hidden_sizes or any(h <= 0 for h in cfg.hidden_sizes):
        raise UserError(f"{name}.hidden_sizes must be positive widths, got {cfg.hidden_sizes}")


@dataclasses.dataclass(frozen=True)
class ReplaySettings:
    """The replay settings every replay learner (SAC, DQN) takes: its buffer, how it draws from
    it, when it updates and the discount its n-step rows carry. The trainer
    (:mod:`otshare.train.round`), the config checks and compare's cost columns read these
    fields and nothing else of a learner's hyper-parameters. A learner's hyper-parameters are a
    subclass; it may give other defaults (DQN does)."""

    buffer_size: int = 10_000
    """Replay buffer capacity (used by trainers)."""
    batch_size: int = 256
    """Transitions per update batch (used by trainers)."""
    learning_starts: int = 400
    """Env steps of uniformly random actions before the first update (used by trainers)."""
    update_frequency: int = 1
    """Env steps (of each task) between updates; 1 = update every env step (used by trainers)."""
    gradient_steps: int = 1
    """Updates each time an update is due: the replay ratio is gradient_steps / update_frequency updates per env step of each task (used by trainers)."""
    num_envs: int = 1
    """Environments per task, stepped together each round (batched acting; used by trainers)."""
    n_step: int = 1
    """Rewards summed before bootstrapping: 1 is the one-step target (thesis); n > 1 the n-step return, cut at episode ends (used by trainers)."""
    count_bonus: float = 0.0
    """Scale beta of the count-based exploration bonus beta / sqrt(N(s')) added to every stored reward (Tang et al. 2017; otshare.train.novelty); 0: none (used by trainers)."""
    gamma: float = 0.99
    """Discount factor (also of the n-step returns the buffer stores)."""

    def check_replay(self) -> None:
        """``UserError`` naming the first replay setting out of range."""
        name = type(self).__name__
        _positive(self, ("buffer_size", "batch_size", "update_frequency", "gradient_steps",
                         "num_envs", "n_step"))
        if self.buffer_size < self.n_step:
            raise UserError(f"{name}.buffer_size ({self.buffer_size}) must be >= n_step "
                             f"({self.n_step}): an n-step row is extended for n - 1 steps")
        if self.buffer_size < self.n_step * self.num_envs:
            raise UserError(f"{name}.buffer_size ({self.buffer_size}) must be >= n_step * "
                             f"num_envs ({self.n_step} * {self.num_envs}): a round writes "
                             "num_envs rows per task and an n-step row is extended for n - 1 "
                             "rounds")
        if self.learning_starts < 0:
            raise UserError(f"{name}.learning_starts must be >= 0, got {self.learning_starts}")
        if not self.count_bonus >= 0.0:
            raise UserError(f"{name}.count_bonus must be >= 0 (0: no exploration bonus), got "
                             f"{self.count_bonus}")


def _polyak(cfg) -> None:
    if not 0.0 < cfg.tau <= 1.0:
        raise UserError(f"{type(cfg).__name__}.tau must be in (0, 1], got {cfg.tau}")


@dataclasses.dataclass(frozen=True)
class SACConfig(ReplaySettings):
    """Discrete-SAC hyper-parameters (the replay settings first); defaults are the thesis's
    Table 4.5."""

    q_lr: float = 2e-3
    """Adam step size of the twin critics."""
    policy_lr: float = 2e-3
    """Adam step size of the actor."""
    alpha_lr: float = 2e-3
    """Adam step size of log(alpha)."""
    adam_eps: float = 1e-8
    """Adam epsilon (all three optimisers)."""
    tau: float = 0.05
    """Polyak rate: target <- (1 - tau) target + tau online (thesis 'Polyak 0.95' = tau 0.05)."""
    target_network_frequency: int = 1
    """Updates between target moves (1 = every update)."""
    autotune: bool = True
    """Learn alpha towards the target entropy; if False alpha stays at ``alpha``."""
    alpha: float = 0.01
    """Initial temperature (fixed if not ``autotune``); not in Table 4.5, see docs/agents.md."""
    target_entropy_scale: float = 0.4
    """Target entropy as a fraction of log|A| (thesis Table 4.5: 0.4)."""
    target_entropy_nats: float | None = None
    """If set, an absolute target entropy in nats, overriding ``target_entropy_scale``."""
    entropy_backup: bool = True
    """Whether the critics' target includes the entropy bonus, -alpha log pi(s'), the soft backup of every SAC (thesis); False: the policy's expected target Q alone (Yu et al. 2022, SACLite; docs/agents.md)."""
    actor_q: ActorQ = "min"
    """Which value of the twin critics the actor's loss uses: 'min', the minimum of the two (every SAC; thesis), or 'mean', their average (Zhou et al. 2022; docs/agents.md)."""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden layer widths of actor and critics."""
    encoder: Encoder = "flat"
    """'flat' (flatten + scale, then MLP) or 'conv' (small conv encoder for images)."""

    def __post_init__(self) -> None:
        if not checks.active():  # parsing the command line: checked once parsed
            return
        if self.actor_q not in ("min", "mean"):
            raise UserError(f"SACConfig.actor_q must be 'min' or 'mean', got {self.actor_q!r}")
        self.check_replay()
        _positive(self, ("q_lr", "policy_lr", "alpha_lr", "adam_eps", "target_network_frequency",
                         "alpha"))
        _polyak(self)
        _unit(self, ("gamma", "target_entropy_scale"))
        _network(self)


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters; defaults are the thesis's Table 4.2 (``gae_lambda`` our choice)."""

    num_steps: int = 600
    """Horizon T: environment steps per rollout (one update per rollout)."""
    update_epochs: int = 5
    """Passes over each rollout."""
    minibatch_size: int = 128
    """Samples per gradient step (the last minibatch of an epoch is padded and masked)."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE lambda (not in Table 4.2; the PPO paper's value)."""
    learning_rate: float = 1e-3
    """Adam step size."""
    adam_eps: float = 1e-5
    """Adam epsilon."""
    clip_coef: float = 0.2
    """Surrogate clipping parameter epsilon."""
    vf_coef: float = 1.0
    """Value-loss coefficient c1 (the value loss is 0.5 * MSE)."""
    ent_coef: float = 0.01
    """Entropy coefficient c2."""
    max_grad_norm: float = 0.5
    """Global gradient-norm clip."""
    norm_adv: bool = True
    """Normalise advantages per minibatch (masked mean and std)."""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden layer widths of actor and critic (separate networks)."""
    activation: str = "tanh"
    """Hidden activation (flax.linen name), tanh as CleanRL's PPO."""
    encoder: Encoder = "flat"
    """'flat' (flatten + scale, then MLP) or 'conv' (small conv encoder for images)."""

    def __post_init__(self) -> None:
        if not checks.active():  # parsing the command line: checked once parsed
            return
        _positive(self, ("num_steps", "update_epochs", "minibatch_size", "learning_rate",
                         "adam_eps", "clip_coef", "max_grad_norm"))
        _unit(self, ("gamma", "gae_lambda"))
        for name in ("vf_coef", "ent_coef"):
            if getattr(self, name) < 0:
                raise UserError(f"PPOConfig.{name} must be >= 0, got {getattr(self, name)}")
        if self.encoder not in ("flat", "conv"):
            raise UserError(f"PPOConfig.encoder must be 'flat' or 'conv', got {self.encoder!r}")

    @property
    def num_minibatches(self) -> int:
        """Minibatches per epoch, ``ceil(num_steps / minibatch_size)``."""
        return math.ceil(self.num_steps / self.minibatch_size)


@dataclasses.dataclass(frozen=True)
class DQNConfig(ReplaySettings):
    """Double DQN with a dueling head and n-step returns (the Rainbow parts that need no
    distributional head or prioritised replay); defaults as SB3's DQN where it has one."""

    # the replay settings (ReplaySettings) where DQN's defaults differ, as SB3's DQN
    buffer_size: int = 100_000
    batch_size: int = 64
    learning_starts: int = 1_000
    n_step: int = 3
    learning_rate: float = 5e-4
    """Adam step size."""
    adam_eps: float = 1.5e-4
    """Adam epsilon (Rainbow's)."""
    max_grad_norm: float = 10.0
    """Global gradient-norm clip (SB3's DQN)."""
    tau: float = 0.005
    """Polyak rate of the target network (1 with target_network_frequency > 1: hard copies)."""
    target_network_frequency: int = 1
    """Updates between target moves."""
    double: bool = True
    """Double DQN: the online network picks a' and the target network values it."""
    dueling: bool = True
    """Dueling head: Q = V + A - mean(A)."""
    huber: bool = True
    """Huber loss (delta 1) on the TD error; False: squared error."""
    advantage_learning: float = 0.0
    """alpha of the advantage-learning operator (Bellemare et al. 2016): the target minus alpha (max_b Qbar(s, b) - Qbar(s, a)), which widens the action gaps by 1 / (1 - alpha); 0: the plain target. In [0, 1)."""
    epsilon_start: float = 1.0
    """Exploration rate at the first update (after the random warm-up)."""
    epsilon_end: float = 0.05
    """Exploration rate after ``exploration_updates``."""
    exploration_updates: int = 20_000
    """Updates over which epsilon falls linearly from start to end."""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden layer widths of the Q network."""
    encoder: Encoder = "flat"
    """'flat' (flatten + scale, then MLP) or 'conv' (small conv encoder for images)."""

    def __post_init__(self) -> None:
        if not checks.active():  # parsing the command line: checked once parsed
            return
        self.check_replay()
        _positive(self, ("learning_rate", "adam_eps", "max_grad_norm",
                         "target_network_frequency", "exploration_updates"))
        _polyak(self)
        _unit(self, ("gamma", "epsilon_start", "epsilon_end"))
        if not 0.0 <= self.advantage_learning < 1.0:
            raise UserError("DQNConfig.advantage_learning must be in [0, 1) (0: the plain "
                             f"target; 0.9 is the paper's), got {self.advantage_learning}")
        _network(self)
