"""The state of a replay learner's run: everything a checkpoint holds, how it starts, and how it is
written to and read from the run folder's checkpoint."""

from __future__ import annotations

import dataclasses
import sys
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from otshare.agents.networks import spec_from_spaces
from otshare.agents.registry import learner_of, restore_states
from otshare.sharing import rule_of
from otshare.seeds import env_seed, restart_seed
from otshare.sharing.labels import Relabel
from otshare.train import checkpoint, run_dir
from otshare.train.buffer import ReplayBuffers, init_buffers
from otshare.train.steps import stack
from otshare.train.tasks import agent_position, check_spaces, make_task_env
from otshare.train.window import Window, new_window

__all__ = ["RunState", "init_state", "load_state", "save_state"]


@dataclasses.dataclass
class RunState:
    """Everything a checkpoint holds."""

    agent_step: int
    learners: Any
    buffers: ReplayBuffers
    rng: np.random.Generator
    key: Any
    envs: list
    obs: np.ndarray
    pos: np.ndarray
    ep_return: np.ndarray
    window: Window
    rows: list
    share_rows: list
    elapsed: float
    streams: int = 1
    """Training envs per task (the learner's ``num_envs``): ``envs``, ``obs``, ``pos`` and
    ``ep_return`` hold ``n_tasks * streams`` entries, those of task ``t`` at ``t * streams``
    onwards; checkpoints written before this field existed hold one env per task."""
    rule_state: Any = None
    """The sharing rule's state (``rule.init_state(n_tasks)``: None for a rule without one,
    else a NamedTuple of NumPy arrays, e.g. the align rule's last measured cosines)."""
    visit_counts: np.ndarray | None = None
    """Per task, the visits of each observation bucket of the count bonus
    (:mod:`otshare.train.novelty`); None without the bonus, and in checkpoints written before
    this field existed."""

    @property
    def n_tasks(self) -> int:
        return len(self.envs) // self.streams


def make_envs(config, streams: int, seed_of) -> tuple[list, np.ndarray, np.ndarray]:
    """The training envs of every task (``streams`` each, task-major), each reset with
    ``seed_of(task, env)``: (envs, observations, agent positions). ``ValueError`` naming the
    first two tasks whose spaces differ (:func:`~otshare.train.tasks.check_spaces`), before
    their observations are stacked."""
    envs, obs, pos = [], [], []
    specs = config.task_specs
    for i, spec in enumerate(specs):
        for e in range(streams):
            env = make_task_env(spec)
            o, info = env.reset(seed=seed_of(i, e))
            envs.append(env)
            obs.append(o)
            pos.append(agent_position(info))
    check_spaces(envs[::streams], [s.label for s in specs])
    return envs, np.stack(obs), np.stack(pos)


def init_state(config, relabel: Relabel | None) -> tuple[RunState, list[str]]:
    """A run's state at step 0: the learners initialised, empty buffers, the envs reset (seeds:
    :mod:`otshare.seeds`); and the tasks' labels. ``ValueError`` if the tasks' spaces differ
    (:func:`make_envs` checks them)."""
    learner = learner_of(config)
    module, hp = learner.load(), learner.hyper(config)
    specs = config.task_specs
    labels = [s.label for s in specs]
    streams = hp.num_envs
    envs, obs, pos = make_envs(config, streams, lambda i, e: env_seed(config.seed, i, e))
    for k, env in enumerate(envs):
        env.action_space.seed(env_seed(config.seed, k // streams, k % streams))
    obs_space, act_space = envs[0].observation_space, envs[0].action_space  # checked there
    spec = spec_from_spaces(obs_space, act_space)
    n = len(labels)
    rng = np.random.default_rng(config.seed)
    key = jax.random.PRNGKey(config.seed)
    key, *init_keys = jax.random.split(key, n + 1)
    learners = stack([module.init(k, spec, hp) for k in init_keys])
    buffers = init_buffers(n, hp.buffer_size, obs_space.shape, obs_space.dtype,
                           info_width=relabel.width * hp.n_step if relabel else 0,
                           streams=streams)  # n-step rows keep each step's record
    state = RunState(
        agent_step=0,
        learners=learners,
        buffers=buffers,
        rng=rng,
        key=key,
        envs=envs,
        obs=obs,
        pos=pos,
        ep_return=np.zeros(n * streams),
        window=new_window(n),
        rows=[],
        share_rows=[],
        elapsed=0.0,
        streams=streams,
        rule_state=rule_of(config).init_state(n),
    )
    return state, labels


def save_state(paths: run_dir.RunPaths, state: RunState) -> None:
    """Write ``state`` as the run's checkpoint, with no pickle (:mod:`otshare.train.checkpoint`):
    every field but the logging window, which the evaluation before a checkpoint empties."""
    checkpoint.save_state(paths.checkpoint, state, skip=("window",))


def _restarted(config, state: RunState, paths: run_dir.RunPaths, why: str) -> None:
    """``state``'s envs made anew, reset with :func:`otshare.seeds.restart_seed`, their episode
    returns zeroed; one warning line says so."""
    print(f"otshare: warning: the training environments of {paths.root} could not be restored "
          f"({why}); they start new episodes (otshare.seeds.restart_seed), so the resumed run "
          "will not repeat an uninterrupted one exactly", file=sys.stderr, flush=True)
    state.envs, state.obs, state.pos = make_envs(
        config, state.streams, lambda i, e: restart_seed(config.seed, i, state.agent_step, e))
    state.ep_return[:] = 0


def load_state(paths: run_dir.RunPaths, config, relabel: Relabel | None,
               allow_pickle: bool = False) -> RunState:
    """The state of the run's checkpoint, with a fresh logging window.

    A fresh state (:func:`init_state` with ``relabel``, as the run started) is the template
    every saved field is restored into (:func:`otshare.train.checkpoint.restore_fields`). The
    environments are fresh ones brought to their saved state by replaying what each recorded
    (:func:`otshare.train.checkpoint.replay_envs`); if any one does not reproduce its saved
    observation, every env is made anew and reset with :func:`otshare.seeds.restart_seed`
    instead, and a warning on stderr says so. A folder that holds only the pickled checkpoint
    of an earlier otshare is read only with ``allow_pickle``
    (:func:`otshare.train.run_dir.load_pickle`): its fields as they were pickled, those it
    lacks from the fresh state."""
    pickled = not paths.checkpoint.is_file() and paths.pickled_checkpoint.is_file()
    old = run_dir.load_pickled_checkpoint(paths, allow_pickle) if pickled else None
    fresh, _ = init_state(config, relabel)
    if old is None:
        saved = checkpoint.read_state(
            paths.checkpoint,
            "metrics.csv keeps every row written so far. To go on, delete "
            f"{paths.checkpoint.name} and run --resume again (it restarts {paths.root} from the "
            "start and rewrites metrics.csv), or keep this folder and train into another --out")
        payload = checkpoint.restore_fields(fresh, saved, str(paths.checkpoint),
                                            keep=("window", "envs"))
        records = saved.get("envs")
    else:  # a pickled checkpoint, allowed: its envs as pickled (None: they could not be)
        payload = {f.name: old.get(f.name, getattr(fresh, f.name))
                   for f in dataclasses.fields(RunState)}
        payload["learners"] = jax.tree.map(jnp.asarray, payload["learners"])
        payload["key"] = jnp.asarray(payload["key"])
        payload["window"], records = fresh.window, None
    payload["learners"] = restore_states(learner_of(config).load(), payload["learners"])
    state = RunState(**payload)
    if old is None:
        specs = config.task_specs
        state.envs = checkpoint.replay_envs(
            records, lambda k: make_task_env(specs[k // state.streams]), state.obs, state.pos)
        if state.envs is None:
            _restarted(config, state, paths, "replaying their recorded resets and actions does "
                       "not give the saved observations: a task that does not repeat itself")
    elif state.envs is None:
        _restarted(config, state, paths, "they could not be pickled")
    for env in fresh.envs:
        if env not in state.envs:
            env.close()
    state.window = new_window(state.n_tasks)
    return state
