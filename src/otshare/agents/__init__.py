"""Learners: discrete SAC and PPO as pure ``init`` / ``act`` / ``update`` functions on typed state.

>>> from otshare.agents import sac, ppo, spec_from_env  # doctest: +SKIP

See ``docs/agents.md`` for the choices (network, target entropy, weights) and measured timings.
"""

from otshare.agents import networks, ppo, sac
from otshare.agents.networks import EnvSpec, spec_from_env, spec_from_spaces
from otshare.agents.ppo import PPOConfig, PPOState, Rollout, compute_gae, train_ppo
from otshare.agents.sac import Batch, SACConfig, SACState

__all__ = [
    "networks",
    "sac",
    "ppo",
    "EnvSpec",
    "spec_from_env",
    "spec_from_spaces",
    "SACConfig",
    "SACState",
    "Batch",
    "PPOConfig",
    "PPOState",
    "Rollout",
    "compute_gae",
    "train_ppo",
]
