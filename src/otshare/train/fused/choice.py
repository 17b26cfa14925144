"""Which runs take the fused path (:mod:`otshare.train.fused.program`).

A run takes it when every part of it has a JAX form: its tasks are OTShare rooms with their
default view and actions (:func:`otshare.envs.jax_rooms.is_jax_room`), its learner is a replay
learner with one environment per task and no count bonus, its rule has a JAX form for its
options (``RuleEntry.fused``), the shared rewards are the source task's and the shared rows get
their own update (``share_update="separate"``). ``engine="python"`` forces the host path,
``engine="fused"`` requires the fused one. Nothing here starts JAX's backend (a sweep's parent
process asks).
"""

from __future__ import annotations

from otshare.agents.registry import learner_of
from otshare.envs.jax_rooms import is_jax_room
from otshare.sharing.registry import rule_entry

__all__ = ["fused_reason", "uses_fused"]


def fused_reason(config) -> str | None:
    """None if ``config`` can take the fused path, else why not (one phrase)."""
    learner = learner_of(config)
    if not learner.shares:
        return f"its learner ({config.algo}) trains each task alone"
    hp = learner.hyper(config)
    if hp.num_envs != 1:
        return f"it steps {hp.num_envs} environments per task"
    if hp.count_bonus > 0:
        return "its learner has a count bonus"
    if config.share_reward != "source":
        return f"its shared rewards are {config.share_reward!r}"
    if config.share_update != "separate":
        return "its shared rows are mixed into one update"
    for spec in config.task_specs:
        if not is_jax_room(spec.env_id, dict(spec.kwargs)):
            return f"the task {spec.label} has no JAX form"
    entry = rule_entry(config.sharing)
    if entry.fused is None or entry.fused(entry.options(config)) is None:
        return f"the rule {config.sharing} has no JAX form with these options"
    return None


def uses_fused(config) -> bool:
    """Whether ``config`` trains on the fused path: ``engine`` "fused", or "auto" and
    :func:`fused_reason` finds nothing against it."""
    if config.engine == "python":
        return False
    return config.engine == "fused" or fused_reason(config) is None
