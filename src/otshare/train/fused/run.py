"""Fused runs: the host loop that drives a fused run's program.

Which runs take it: :mod:`otshare.train.fused.choice`.

The host loop (:func:`run_fused`) runs several seeds of one run's settings as one program: per
window it calls the compiled window and evaluation once, then, for every seed, folds the
rounds' logs into that seed's logging window (:class:`otshare.train.window.Window`), builds the
same ``metrics.csv`` and ``sharing.csv`` rows as the host path (:func:`window_rows`), writes the
seed's checkpoint (:class:`FusedState`, msgpack, no pickle) and gives the rows to its writers.
Each seed's records go to its own run folder, which can be resumed alone.
"""

from __future__ import annotations

import dataclasses
import json
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from otshare.agents.networks import spec_from_spaces
from otshare.agents.registry import learner_of, restore_states
from otshare.envs.jax_rooms import jax_room_of
from otshare.seeds import eval_key_seed
from otshare.sharing.registry import rule_entry
from otshare.train import checkpoint
from otshare.train.fused.choice import fused_reason, uses_fused
from otshare.config import config_json
from otshare.train.fused.program import (
    Carry,
    Program,
    Settings,
    build_program,
    init_carries,
    init_carry,
    seed_slice,
    stack_seeds,
)
from otshare.train.run_dir import RunPaths
from otshare.train.tasks import make_task_env
from otshare.train.window import Window, new_window, window_rows
from otshare.train.writers import Callback, ProgressWriter, make_writers

__all__ = ["FusedState", "fused_reason", "fused_settings", "load_fused", "program_for",
           "run_fused", "save_fused", "uses_fused"]

PROGRAMS_KEPT = 4
"""How many compiled programs a process keeps (:func:`program_for`)."""
NOT_IN_PROGRAM = ("seed", "total_steps", "eval_every", "engine")
"""The config fields :func:`fused_settings` does not read: the seed (the carry's), the budget and
the evaluation schedule (the host loop's window lengths), the engine."""
_programs: dict[str, Program] = {}


def fused_settings(config) -> Settings:
    """The program settings of ``config`` (checked with :func:`fused_reason` first)."""
    learner = learner_of(config)
    entry = rule_entry(config.sharing)
    env = make_task_env(config.task_specs[0])
    try:
        spec = spec_from_spaces(env.observation_space, env.action_space)
    finally:
        env.close()
    return Settings(
        learner=learner.load(), hp=learner.hyper(config), spec=spec,
        rooms=tuple(jax_room_of(s.env_id, dict(s.kwargs)) for s in config.task_specs),
        rule=entry.fused(entry.options(config)), skip_share=entry.constant_weight == 0.0,
        groups=tuple(config.group_ids), share_with=config.share_with,
        eval_episodes=config.eval_episodes, eval_greedy=config.eval_greedy)


def program_for(config) -> Program:
    """The compiled program of ``config``'s settings, built once per process for all runs whose
    configs differ only in what the program does not hold (:data:`NOT_IN_PROGRAM`): a worker
    that trains several jobs of one rule, a run resumed in the process that started it. The
    :data:`PROGRAMS_KEPT` last ones are kept."""
    data = config_json(config)
    key = json.dumps({k: v for k, v in data.items() if k not in NOT_IN_PROGRAM}, sort_keys=True)
    if key not in _programs:
        if len(_programs) >= PROGRAMS_KEPT:
            _programs.pop(next(iter(_programs)))  # the oldest
        _programs[key] = build_program(fused_settings(config))
    return _programs[key]


@dataclasses.dataclass
class FusedState:
    """A fused run's state for one seed, as its checkpoint holds it: the agent step, the
    stacked learners (as the host path's checkpoint holds them, so ``otshare evaluate`` reads
    either), the rest of the program's carry, the rows written so far and the training time."""

    agent_step: int
    learners: Any
    carry: Carry  # with learners None
    rows: list
    share_rows: list
    elapsed: float
    engine: str = "fused"


def _state(carry: Carry, agent_step: int, rows: list, share_rows: list,
           elapsed: float) -> FusedState:
    return FusedState(agent_step, carry.learners, carry._replace(learners=None), rows,
                      share_rows, elapsed)


def save_fused(paths: RunPaths, state: FusedState) -> None:
    """Write ``state`` as the run's checkpoint (:func:`otshare.train.checkpoint.save_state`)."""
    checkpoint.save_state(paths.checkpoint, state)


def load_fused(paths: RunPaths, config, settings: Settings) -> FusedState:
    """The state of a fused run's checkpoint, restored into a fresh one."""
    carry = init_carry(settings, config.seed)
    fresh = _state(jax.tree.map(np.asarray, carry), 0, [], [], 0.0)
    saved = checkpoint.read_state(
        paths.checkpoint, "metrics.csv keeps every row written so far; delete "
        f"{paths.checkpoint.name} and run --resume again to restart {paths.root} from the start")
    fields = checkpoint.restore_fields(fresh, saved, str(paths.checkpoint))
    fields["learners"] = restore_states(settings.learner, jax.tree.map(jnp.asarray,
                                                                       fields["learners"]))
    return FusedState(**fields)


def _fold(window: Window, logs, s: int) -> None:
    """Seed ``s``'s round logs (host arrays with leading axes seed, round) into ``window``."""
    updates = logs.updates[s]
    n = window.n_tasks
    for t in np.nonzero(updates)[0]:
        count = int(updates[t])
        for name, value in logs.metrics.items():
            sums = window.metric_sums.setdefault(name, np.zeros(n))
            sums += np.asarray(value[s, t], np.float64)
        window.updates += count
        for g in range(logs.weight.shape[2]):
            for p in range(logs.weight.shape[3]):
                window.add_share(int(logs.receiver[s, t, g, p]), int(logs.other[s, t, g, p]),
                                 float(logs.weight[s, t, g, p]), float(logs.d_self[s, t, g, p]),
                                 float(logs.d_share[s, t, g, p]))
    ended = logs.ended[s]
    for t, i in zip(*np.nonzero(ended)):
        window.episode_returns[i].append(float(logs.episode_return[s, t, i]))
        window.episode_successes[i].append(float(logs.episode_success[s, t, i]))
    window.steps += len(updates)


def run_fused(configs: list, paths: list[RunPaths], states: list[FusedState | None],
              progress: bool, on_eval: Callback | None = None) -> list[FusedState]:
    """Train the seeds ``configs`` (one run's settings, one seed each) as one program, from
    ``states`` (None: from the start; all at the same agent step), into their folders
    ``paths``; returns their final states (module docstring)."""
    from otshare.train.progress import TrainProgress, describe

    config = configs[0]
    program = program_for(config)
    settings = program.settings
    labels = [s.label for s in config.task_specs]
    if any(s is None for s in states):
        carry = init_carries(settings, [c.seed for c in configs])
        states = [_state(seed_slice(carry, s), 0, [], [], 0.0) for s in range(len(configs))]
    else:
        carry = stack_seeds([s.carry._replace(learners=s.learners) for s in states])
    step, total, every = states[0].agent_step, config.agent_steps, config.eval_every
    eval_keys = jnp.stack([jax.random.PRNGKey(eval_key_seed(c.seed)) for c in configs])
    names = settings.learner.METRIC_NAMES
    resumed = step or None
    with TrainProgress(total, labels, enabled=progress, start=step) as bar:
        writers = [make_writers(c, p, bar, on_eval) for c, p in zip(configs, paths)]
        for ws in writers[1:]:  # one progress bar: the first seed's
            ws[:] = [w for w in ws if not isinstance(w, ProgressWriter)]
        try:
            for c, p in zip(configs, paths):
                bar.print(describe(c, p.root, resumed) + f"; {_path_line(len(configs))}")
            while step < total:
                t0 = time.perf_counter()
                end = min(total, (step // every + 1) * every)
                windows = [new_window(len(labels)) for _ in configs]
                carry, logs = program.window(carry, jnp.arange(step, end, dtype=jnp.int32))
                returns, successes = program.evaluate(carry.learners, eval_keys)
                logs, returns, successes = jax.device_get((logs, returns, successes))
                spent = (time.perf_counter() - t0) / len(configs)
                step = end
                host = jax.device_get(carry)
                for s, (c, p) in enumerate(zip(configs, paths)):
                    _fold(windows[s], logs, s)  # a run of one task logs no pairs (P = 0)
                    st = states[s]
                    rows, share_rows = window_rows(windows[s], step, st.elapsed + spent, labels,
                                                   names, returns[s], successes[s])
                    states[s] = _state(seed_slice(host, s), step, st.rows + rows,
                                       st.share_rows + share_rows, st.elapsed + spent)
                    save_fused(p, states[s])
                    for writer in writers[s]:
                        writer.write(rows, share_rows, states[s])
        finally:
            for ws in writers:
                for writer in ws:
                    writer.close()
    return states


def _path_line(seeds: int) -> str:
    """What the opening line adds on the fused path."""
    together = f", {seeds} seeds in one program" if seeds > 1 else ""
    return f"fused path (the rounds compiled in JAX{together})"
