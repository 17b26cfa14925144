"""Learners: discrete SAC and PPO as pure ``init`` / ``act`` / ``update`` functions on typed state.

>>> from otshare.agents import sac, ppo, spec_from_env  # doctest: +SKIP

See ``docs/agents.md`` for the choices (network, target entropy, weights) and measured timings.
Names are imported on first use (PEP 562), so that ``otshare.agents.config`` (the
hyper-parameters, which the command line reads) loads without JAX.
"""

from __future__ import annotations

import importlib

_NAMES = {
    "networks": "otshare.agents.networks",
    "sac": "otshare.agents.sac",
    "ppo": "otshare.agents.ppo",
    "settings": "otshare.agents.settings",
    "EnvSpec": "otshare.agents.networks",
    "spec_from_env": "otshare.agents.networks",
    "spec_from_spaces": "otshare.agents.networks",
    "SACConfig": "otshare.agents.config",
    "SACState": "otshare.agents.sac",
    "Batch": "otshare.agents.sac",
    "PPOConfig": "otshare.agents.config",
    "PPOState": "otshare.agents.ppo",
    "Rollout": "otshare.agents.ppo",
    "compute_gae": "otshare.agents.ppo",
    "registry": "otshare.agents.registry",
    "LEARNERS": "otshare.agents.registry",
    "get_learner": "otshare.agents.registry",
}

__all__ = list(_NAMES)


def __getattr__(name: str):
    if name not in _NAMES:
        raise AttributeError(f"module 'otshare.agents' has no attribute {name!r}")
    module = importlib.import_module(_NAMES[name])
    return module if module.__name__.endswith("." + name) else getattr(module, name)
