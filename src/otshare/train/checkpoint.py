"""Checkpoints that run no code when read: the run state and learner states as msgpack, restored
into a template.

A file holds ``{"otshare": kind, "version": CHECKPOINT_VERSION, "body": ...}`` in msgpack
(:func:`flax.serialization.msgpack_serialize`); ``body`` holds only arrays (shape, dtype name
and bytes), numbers, strings, None, lists and string-keyed dicts. Nothing in it names a Python
type, so reading it builds nothing but those values: the caller gives a *template*, a fresh
value of the same kind (a run state :func:`otshare.train.state.init_state` made, a learner's
``init``), and each saved value is restored into it with :func:`flax.serialization.from_state_dict`,
its arrays checked against the template's shapes and dtypes.

How each value of a run state is written, by its kind:

* pytrees (learner states, replay buffers, a rule's NamedTuple state, arrays, numbers, None):
  :func:`flax.serialization.to_state_dict`, restored against the fresh value; where every leaf
  of the fresh value is a JAX array (the learners, the JAX key) the restored leaves are too;
* NumPy's ``Generator``: its ``bit_generator.state``, every integer as a decimal string (PCG64's
  state holds 128-bit integers, which msgpack cannot), restored into the fresh generator;
* lists of plain values (the metrics rows): as they are, NumPy scalars keeping their dtype;
* the environments: what their :class:`~otshare.train.replaylog.ReplayLog` recorded
  (:func:`env_record`). :func:`replay_envs` makes fresh envs and replays the record on them:
  the current episode's reset (its seed, or the saved ``np_random`` state and no seed) and the
  actions since; where that does not give the saved observation and agent position (an env that
  keeps state across episodes), every reset and action since the env was made. An env that
  still does not reproduce (a task that is not deterministic given its seeds and actions)
  makes :func:`replay_envs` return None, and the caller starts new episodes instead.
"""

from __future__ import annotations

import array
import dataclasses
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from flax.serialization import (
    from_state_dict,
    msgpack_restore,
    msgpack_serialize,
    to_state_dict,
)

from otshare.errors import UserError
from otshare.train.buffer import ReplayBuffers, Transitions
from otshare.train.replaylog import replay_log
from otshare.train.run_dir import DamagedFile, write_atomic
from otshare.train.tasks import agent_position

__all__ = ["CHECKPOINT_VERSION", "env_record", "generator_state", "load_tree", "read_buffers",
           "read_state", "replay_envs", "restore", "restore_fields", "save_state", "save_tree",
           "set_generator_state"]

CHECKPOINT_VERSION = 4
"""The layout of the files written here (1 to 3 were pickles: ``checkpoint.pkl``)."""
RUN_STATE = "run state"
LEARNER_STATE = "learner state"


# --------------------------------------------------------------------------- files
def _write(path: Path, kind: str, body: Any) -> None:
    data = {"otshare": kind, "version": CHECKPOINT_VERSION, "body": body}
    # in_place: no copy through jax.tree_util, which would sort the rows' keys (the CSV columns)
    write_atomic(path, msgpack_serialize(data, in_place=True))


def _writable(tree: Any) -> Any:
    """``tree`` with every array copied: msgpack's arrays are read-only views of its bytes."""
    if isinstance(tree, dict):
        return {k: _writable(v) for k, v in tree.items()}
    if isinstance(tree, list):
        return [_writable(v) for v in tree]
    return np.array(tree) if isinstance(tree, np.ndarray) else tree


def _read(path: Path, kind: str, what_to_do: str) -> Any:
    """The body of the ``kind`` file at ``path``; :class:`DamagedFile` naming it and saying
    ``what_to_do`` if it cannot be read or holds something else."""
    try:
        data = msgpack_restore(Path(path).read_bytes())
    except (ValueError, TypeError, KeyError, IndexError) as err:  # msgpack's are ValueErrors
        raise DamagedFile(f"{path} is damaged ({type(err).__name__}: {err}); "
                          f"{what_to_do}") from None
    if not isinstance(data, dict) or data.get("otshare") != kind or "body" not in data:
        raise DamagedFile(f"{path} is damaged (it holds no {kind} of otshare); {what_to_do}")
    if data.get("version") != CHECKPOINT_VERSION:
        raise UserError(f"{path} was written by another otshare version (layout "
                        f"{data.get('version')}, this one reads {CHECKPOINT_VERSION}); "
                        f"{what_to_do}")
    return _writable(data["body"])


# --------------------------------------------------------------------------- random states
def _strings(state: Any) -> Any:
    """A bit generator's state with every integer as a decimal string."""
    if isinstance(state, dict):
        return {k: _strings(v) for k, v in state.items()}
    if isinstance(state, int) and not isinstance(state, bool):
        return str(state)
    return state


def _like(template: Any, saved: Any) -> Any:
    """``saved`` (:func:`_strings` of a state) in the types of ``template``, a state of the same
    bit generator; ``ValueError`` if it is another generator's."""
    if isinstance(template, dict):
        if not isinstance(saved, dict) or set(saved) != set(template):
            raise ValueError(f"a random state with the entries {sorted(template)} was expected, "
                             f"not {saved!r:.80}")
        return {k: _like(v, saved[k]) for k, v in template.items()}
    if isinstance(template, int) and not isinstance(template, bool):
        return int(saved)
    if isinstance(template, np.ndarray):
        return np.asarray(saved, template.dtype)
    if template != saved:  # the generator's name
        raise ValueError(f"a {template} random state was expected, not {saved}")
    return saved


def generator_state(generator: np.random.Generator) -> dict:
    """The state of a NumPy ``Generator`` as msgpack can hold it (integers as strings)."""
    return _strings(generator.bit_generator.state)


def set_generator_state(generator: np.random.Generator, saved: dict) -> np.random.Generator:
    """Put ``generator`` (whose bit generator is of the saved kind) in the state
    :func:`generator_state` saved; returns it."""
    generator.bit_generator.state = _like(generator.bit_generator.state, saved)
    return generator


# --------------------------------------------------------------------------- values
def _is_envs(value: Any) -> bool:
    return isinstance(value, list) and any(isinstance(v, gym.Env) for v in value)


def _encode(value: Any) -> Any:
    """A run state's value as msgpack holds it (module docstring)."""
    if isinstance(value, np.random.Generator):
        return generator_state(value)
    if _is_envs(value):
        return [env_record(env) for env in value]
    if isinstance(value, list):  # plain values (rows): copied, their order kept
        return [dict(v) if isinstance(v, dict) else v for v in value]
    return to_state_dict(jax.device_get(value))


def _describe(x: Any) -> str:
    return f"{x.dtype}{list(x.shape)}" if hasattr(x, "shape") else type(x).__name__


def _check_fits(template: Any, saved: Any, where: str) -> None:
    """Every array of ``saved`` (a state dict) has the shape and dtype of ``template``'s."""
    if isinstance(template, dict) and isinstance(saved, dict):
        for key in template:
            if key in saved:
                _check_fits(template[key], saved[key], f"{where}.{key}")
    elif isinstance(template, (np.ndarray, jax.Array)):
        fits = (isinstance(saved, np.ndarray) and saved.shape == template.shape
                and saved.dtype == template.dtype)
        if not fits:
            raise UserError(f"{where} holds {_describe(saved)} where this run's config makes "
                            f"{_describe(template)}: the checkpoint is not this config's")


def restore(template: Any, saved: Any, where: str) -> Any:
    """``saved`` (as :func:`_encode` wrote it) restored into ``template``, a fresh value of the
    same kind; ``UserError`` naming ``where`` if it does not fit."""
    if isinstance(template, np.random.Generator):
        try:
            return set_generator_state(template, saved)
        except (ValueError, TypeError) as err:
            raise UserError(f"{where} does not fit this run ({err})") from None
    if isinstance(template, list):
        if not isinstance(saved, list):
            raise UserError(f"{where} holds {type(saved).__name__} where a list was expected")
        return saved
    try:
        restored = from_state_dict(template, saved)
    except (ValueError, KeyError, TypeError, AttributeError) as err:
        raise UserError(f"{where} does not fit this run's state ({err})") from None
    _check_fits(to_state_dict(template), saved, where)
    leaves = jax.tree.leaves(template)
    if leaves and all(isinstance(x, jax.Array) for x in leaves):
        restored = jax.tree.map(jnp.asarray, restored)
    return restored


# --------------------------------------------------------------------------- learner states
def save_tree(path: Path, tree: Any) -> None:
    """Write a pytree (a learner's state) atomically to ``path``."""
    _write(path, LEARNER_STATE, to_state_dict(jax.device_get(tree)))


def load_tree(path: Path, template: Any, what_to_do: str) -> Any:
    """The pytree :func:`save_tree` wrote, restored into ``template`` (e.g. the learner's
    ``init``); :class:`DamagedFile` saying ``what_to_do`` if the file is damaged."""
    return restore(template, _read(path, LEARNER_STATE, what_to_do), str(path))


# --------------------------------------------------------------------------- run states
def save_state(path: Path, state: Any, skip: Iterable[str] = ()) -> None:
    """Write every field of the dataclass ``state`` but those in ``skip`` to ``path``
    atomically (module docstring)."""
    skip = frozenset(skip)
    _write(path, RUN_STATE, {f.name: _encode(getattr(state, f.name))
                             for f in dataclasses.fields(state) if f.name not in skip})


def read_state(path: Path, what_to_do: str) -> dict:
    """The fields :func:`save_state` wrote, as saved (restore them with :func:`restore_fields`);
    :class:`DamagedFile` saying ``what_to_do`` if the file is damaged."""
    fields = _read(path, RUN_STATE, what_to_do)
    if not isinstance(fields, dict):
        raise DamagedFile(f"{path} is damaged (its run state is not a record); {what_to_do}")
    return fields


def restore_fields(fresh: Any, saved: dict, where: str, keep: Iterable[str] = ()) -> dict:
    """Every field of the dataclass ``fresh`` (a fresh state): the fields in ``keep`` as they
    are in ``fresh``, every other one :func:`restore`d from ``saved`` into its fresh value.
    ``UserError`` if ``saved`` lacks one of them or holds a field ``fresh`` has not (a file of
    another otshare version)."""
    keep = frozenset(keep)
    names = [f.name for f in dataclasses.fields(fresh)]
    missing = set(names) - keep - set(saved)
    extra = set(saved) - set(names)
    if missing or extra:
        raise UserError(f"{where} was written by another otshare version (its fields differ: "
                        f"{', '.join(sorted(missing | extra))}); train into another --out")
    return {name: getattr(fresh, name) if name in keep
            else restore(getattr(fresh, name), saved[name], f"{where}: {name}") for name in names}


def read_buffers(path: Path) -> ReplayBuffers:
    """The replay buffers of the run state at ``path``, with no config: restored into
    :class:`~otshare.train.buffer.ReplayBuffers` whose arrays are all to be filled (for tools
    that read what a run stored)."""
    saved = read_state(path, "the run's replay buffers are lost")
    if "buffers" not in saved:
        raise DamagedFile(f"{path} holds no replay buffers: it is not a checkpoint of otshare "
                          "train")
    empty = ReplayBuffers(Transitions(*[None] * len(Transitions._fields)), 0, 0)
    return restore(empty, saved["buffers"], f"{path}: buffers")


# --------------------------------------------------------------------------- environments
def env_record(env: gym.Env) -> dict | None:
    """What ``env``'s :class:`~otshare.train.replaylog.ReplayLog` recorded, as msgpack holds it;
    None if it has none or it cannot be replayed."""
    log = replay_log(env)
    if log is None or not log.replayable or not log.resets:
        return None
    return {
        "actions": np.array(log.actions, np.int64),
        "reset_at": np.array([at for at, _ in log.resets], np.int64),
        "reset_seed": [None if seed is None else str(seed) for _, seed in log.resets],
        "episode_rng": None if log.episode_rng is None else _strings(log.episode_rng),
        "action_rng": generator_state(env.action_space.np_random),
    }


def _steps(env: gym.Env, actions: np.ndarray, last: tuple) -> tuple:
    for a in actions:
        obs, _, _, _, info = env.step(int(a))
        last = (obs, info)
    return last


def _reset(env: gym.Env, seed: str | None) -> tuple:
    return env.reset(seed=None if seed is None else int(seed))


def _replay_episode(env: gym.Env, record: dict) -> tuple:
    """The current episode's reset and actions: its (observation, info)."""
    seed = record["reset_seed"][-1]
    if seed is None:
        set_generator_state(env.unwrapped.np_random, record["episode_rng"])
    last = _reset(env, seed)
    return _steps(env, record["actions"][int(record["reset_at"][-1]):], last)


def _replay_history(env: gym.Env, record: dict) -> tuple:
    """Every reset and action since the env was made: its (observation, info)."""
    done, last = 0, None
    for at, seed in zip(record["reset_at"], record["reset_seed"]):
        _steps(env, record["actions"][done:int(at)], last)  # the episode this reset ends
        last, done = _reset(env, seed), int(at)
    return _steps(env, record["actions"][done:], last)


def _replayed(record: dict, make: Callable[[], gym.Env], obs: np.ndarray,
              pos: np.ndarray) -> gym.Env | None:
    """A fresh env (``make()``) brought to ``record``'s state, checked against the saved
    observation and agent position; None if it does not reproduce them."""
    try:
        first = record["reset_seed"][0]
        replays = [_replay_episode]
        if len(record["reset_seed"]) > 1 and first is not None:
            replays.append(_replay_history)  # for an env that keeps state across episodes
    except (KeyError, IndexError, TypeError):  # a record of another layout: not replayable
        return None
    for replay in replays:
        env = make()
        try:
            o, info = replay(env, record)
            if (np.array_equal(np.asarray(o), obs)
                    and np.array_equal(agent_position(info), pos, equal_nan=True)):
                _continue_log(env, record)
                set_generator_state(env.action_space.np_random, record["action_rng"])
                return env
        except Exception:  # noqa: BLE001, S110 - the task's own error on replay: not reproduced
            pass
        env.close()
    return None


def _continue_log(env: gym.Env, record: dict) -> None:
    """``env``'s :class:`~otshare.train.replaylog.ReplayLog` holds ``record``'s whole history
    (a replay of the current episode alone recorded only that episode)."""
    log = replay_log(env)
    if log is None:
        return
    log.actions = array.array("q", record["actions"].tobytes())
    log.resets = [(int(at), None if s is None else int(s))
                  for at, s in zip(record["reset_at"], record["reset_seed"])]
    log.episode_rng = (None if record["episode_rng"] is None
                       else _like(env.unwrapped.np_random.bit_generator.state,
                                  record["episode_rng"]))


def replay_envs(records: list | None, make: Callable[[int], gym.Env], obs: np.ndarray,
                pos: np.ndarray) -> list | None:
    """Fresh envs (``make(k)`` for env ``k``) brought to the saved state by replaying their
    ``records`` (:func:`env_record`), each checked against ``obs[k]`` and ``pos[k]``; None if
    any one does not reproduce (its record is None, or replaying it gives another observation
    or position; or there is not one record per observation), the envs made closed."""
    if not isinstance(records, list) or len(records) != len(obs):
        return None
    envs: list = []
    for k, record in enumerate(records):
        env = None if record is None else _replayed(record, lambda k=k: make(k), obs[k], pos[k])
        if env is None:
            for made in envs:
                made.close()
            return None
        envs.append(env)
    return envs
