"""Configuration of a training run: one frozen dataclass, its field docstrings are the CLI help.

Tasks are written ``ID`` or ``ID:key=value,key=value`` (values are Python literals, else strings),
e.g. ``OTShare/MultiColorRoom-v0:n_goals=4,target_color=red``.
"""

from __future__ import annotations

import ast
import dataclasses
import json
from pathlib import Path
from typing import Any, Literal

from otshare import checks
from otshare.agents.config import DQNConfig, PPOConfig, SACConfig, updates_due
from otshare.agents.registry import LEARNERS
from otshare.errors import UserError
from otshare.sharing import RULES, AgreeConfig, AlignConfig, CDSConfig, OTConfig, check_rule
from otshare.sharing.labels import REWARD_LABELS

__all__ = ["TaskSpec", "TrainConfig", "parse_groups", "parse_task", "config_json", "config_to_dict",
           "config_from_dict",
           "save_config", "load_config"]


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """A gymnasium id and the keyword arguments passed to ``gymnasium.make``."""

    env_id: str
    kwargs: tuple[tuple[str, Any], ...] = ()

    @property
    def label(self) -> str:
        """The task as written on the command line (``ID:key=value,...``)."""
        if not self.kwargs:
            return self.env_id
        return self.env_id + ":" + ",".join(f"{k}={v}" for k, v in self.kwargs)


def _literal(text: str) -> Any:
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def parse_task(text: str) -> TaskSpec:
    """Parse ``ID`` or ``ID:key=value,key=value``.

    >>> parse_task("OTShare/MultiColorRoom-v0:n_goals=4,target_color=red").kwargs
    (('n_goals', 4), ('target_color', 'red'))
    """
    env_id, _, rest = text.partition(":")
    if not env_id:
        raise UserError(f"task {text!r} has no id: write ID or ID:key=value,key=value")
    kwargs = []
    for item in filter(None, rest.split(",")):
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise UserError(
                f"task {text!r}: keyword argument {item!r} is not key=value "
                "(write ID:key=value,key=value)"
            )
        kwargs.append((key.strip(), _literal(value.strip())))
    return TaskSpec(env_id, tuple(kwargs))


def _task_ref(ref: str, tasks: tuple[str, ...], group: str) -> int:
    ref = ref.strip()
    if ref.isdigit():
        i = int(ref)
        if i >= len(tasks):
            raise UserError(f"group {group!r} names task {i}, but the run has tasks 0.."
                             f"{len(tasks) - 1} only")
        return i
    hits = [i for i, t in enumerate(tasks) if t == ref]
    if not hits:
        raise UserError(f"group {group!r} names task {ref!r}, which is not in --tasks; name "
                         "a task by its index (0, 1, ...) or exactly as written in --tasks")
    if len(hits) > 1:
        raise UserError(f"group {group!r}: task {ref!r} appears {len(hits)} times in --tasks; "
                         "name it by its index")
    return hits[0]


def parse_groups(groups: tuple[str, ...], tasks: tuple[str, ...]) -> tuple[int, ...]:
    """The group number of each task from groups written ``REF+REF+...`` (a task's index or its
    string in ``tasks``); tasks in no group get groups of their own, numbered after.

    >>> parse_groups(("0+2", "1"), ("a", "b", "c", "d"))
    (0, 1, 0, 2)
    """
    ids: dict[int, int] = {}
    for g, group in enumerate(groups):
        refs = str(group).split("+")
        if not any(r.strip() for r in refs):
            raise UserError(f"group {group!r} is empty; write tasks joined by +, e.g. 0+1")
        if not all(r.strip() for r in refs):
            raise UserError(f"group {group!r} has an empty entry (a + with no task beside it); "
                             "write tasks joined by +, e.g. 0+1")
        for ref in refs:
            i = _task_ref(ref, tasks, group)
            if i in ids:
                raise UserError(f"task {tasks[i]!r} (index {i}) is in two groups; a task "
                                 "belongs to one group")
            ids[i] = g
    nxt = len(groups)
    out = []
    for i in range(len(tasks)):
        if i not in ids:
            ids[i], nxt = nxt, nxt + 1
        out.append(ids[i])
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """A multi-task training run (thesis Algorithm 6 on discrete SAC, or PPO per task)."""

    tasks: tuple[str, ...] = ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0")
    """Gymnasium task ids, each ID or ID:key=value,key=value; all must share observation and action spaces."""
    sharing: Literal[tuple(RULES)] = "ot"  # type: ignore[valid-type]  # the rule registry
    """Sharing rule: a key of otshare.sharing.RULES (otshare train --help lists them; what each weighs: docs/train.md); none trains each task alone."""
    share_reward: Literal["source", "zero", "relabel"] = "source"
    """Reward of shared transitions: source (the other task's, the thesis), zero (reward 0, as UDS), relabel (the receiving task's reward function; tasks must provide one)."""
    groups: tuple[str, ...] = ()
    """Declared task groups, each a +-separated list of tasks (index from 0 or label as in --tasks), e.g. 0+1 2+3; tasks named in none are groups of their own. Used by the oracle rule and compare's reports."""
    algo: Literal[tuple(LEARNERS)] = "sac"  # type: ignore[valid-type]  # the learner registry
    """Learner: a key of otshare.agents.registry.LEARNERS (otshare train --help lists them); replay learners share, rollout learners train each task alone."""
    seed: int = 0
    """Seed of everything: parameters, replay sampling, environments, directions."""
    total_steps: int = 100_000
    """Environment steps of all agents together; each of n tasks gets total_steps // n."""
    eval_every: int = 2_000
    """Evaluate, log and checkpoint every this many environment steps of each agent."""
    eval_episodes: int = 10
    """Evaluation episodes per task (separate evaluation environments with their own seeds)."""
    eval_greedy: bool = False
    """Evaluate with the greedy action instead of a sampled one."""
    tensorboard: bool = False
    """Also write every metrics row as TensorBoard scalars into RUN/tensorboard (pip install 'otshare[tensorboard]')."""
    share_with: Literal["random", "all"] = "random"
    """Other task j of each share update: random (one other task, uniform, each update) or all (every other task, one share update each)."""
    share_update: Literal["separate", "mixed"] = "separate"
    """How a receiver learns from the shared batches: separate (Algorithm 6: its update on its own batch, then one update per shared batch with the rule's weights) or mixed (one update on one batch of batch_size rows, its own and an equal part of each shared batch's, the shared rows weighted by the rule, as CDS and UDS mix shared data into the batch: as many updates and rows as none makes)."""
    engine: Literal["auto", "fused", "python"] = "auto"
    """How the rounds run: auto (compiled in JAX where every part has a JAX form: otshare's rooms, a replay learner with one env per task, a rule with a JAX form; else on the host), fused (require the JAX path), python (the host path: MiniGrid in Python, one jitted update call per round)."""
    ot: OTConfig = OTConfig()
    """Options of the ot rule."""
    cds: CDSConfig = CDSConfig()
    """Options of the cds rule."""
    align: AlignConfig = AlignConfig()
    """Options of the align rule."""
    agree: AgreeConfig = AgreeConfig()
    """Options of the agree rule."""
    sac: SACConfig = SACConfig()
    """Discrete-SAC hyper-parameters (thesis Table 4.5)."""
    ppo: PPOConfig = PPOConfig()
    """PPO hyper-parameters (thesis Table 4.2)."""
    dqn: DQNConfig = DQNConfig()
    """Double/dueling n-step DQN hyper-parameters (--algo dqn; docs/agents.md)."""

    def __post_init__(self) -> None:
        if not checks.active():  # parsing the command line: checked once parsed
            return
        if not self.tasks:
            raise UserError("tasks is empty: give at least one task id with --tasks")
        for t in self.tasks:
            parse_task(t)
        twice = sorted({t for t in self.tasks if self.tasks.count(t) > 1})
        if twice:
            env_id = parse_task(twice[0]).env_id
            raise UserError(
                f"task {twice[0]!r} is listed more than once: the record files and reports tell "
                "tasks apart by how they are written, so two agents' rows would mix; list each "
                "task once (for two agents on one task, write the second with an argument that "
                f"leaves it unchanged, e.g. {env_id}:max_episode_steps=N with its own horizon N)")
        if self.sharing not in RULES:
            raise UserError(f"sharing must be one of {', '.join(RULES)}; got {self.sharing!r}")
        if self.algo not in LEARNERS:
            raise UserError(f"algo must be one of {', '.join(LEARNERS)}; got {self.algo!r}")
        if self.total_steps < len(self.tasks):
            raise UserError(
                f"total_steps must be at least the number of tasks ({len(self.tasks)}), "
                f"got {self.total_steps}"
            )
        if self.eval_every < 1:
            raise UserError(f"eval_every must be >= 1, got {self.eval_every}")
        if self.eval_episodes < 1:
            raise UserError(f"eval_episodes must be >= 1, got {self.eval_episodes}")
        if self.share_with not in ("random", "all"):
            raise UserError(f"share_with must be random or all; got {self.share_with!r}")
        if self.engine not in ("auto", "fused", "python"):
            raise UserError(f"engine must be auto, fused or python; got {self.engine!r}")
        if self.share_update not in ("separate", "mixed"):
            raise UserError(f"share_update must be separate or mixed; got {self.share_update!r}")
        if self.share_reward not in REWARD_LABELS:
            raise UserError(
                f"share_reward must be one of {', '.join(REWARD_LABELS)}; got {self.share_reward!r}")
        parse_groups(self.groups, self.tasks)  # raises on a bad group
        learner = LEARNERS[self.algo]
        hp = learner.hyper(self)
        if not learner.shares and self.sharing != "none":
            raise UserError(
                f"{self.algo} trains each task alone and shares nothing: give --sharing none "
                f"(or a learner that shares: {', '.join(k for k, v in LEARNERS.items() if v.shares)})")
        # the trainer's own count of the updates a run makes (agents.config.updates_due)
        every = hp.update_frequency if learner.shares else 1
        if learner.shares and updates_due(hp, 0, self.agent_steps) == 0:
            raise UserError(
                f"no update would happen: {self.algo}'s learning_starts ({hp.learning_starts} "
                f"random steps first, then an update every {every}) is past the steps of each "
                f"task ({self.agent_steps} = total_steps {self.total_steps} // {len(self.tasks)} "
                f"tasks); raise --total-steps or lower --{self.algo}.learning-starts")
        if learner.shares and hp.num_envs > 1:
            for name, steps in (("total_steps // tasks", self.agent_steps),
                                ("eval_every", self.eval_every)):
                if steps % hp.num_envs:
                    raise UserError(
                        f"{name} ({steps}) must be a multiple of {self.algo}'s num_envs "
                        f"({hp.num_envs}): each round steps every env of each task once; "
                        f"change --total-steps, --eval-every or --{self.algo}.num-envs")
        if (learner.shares and self.share_update == "mixed"
                and hp.batch_size < 1 + self.partners):
            raise UserError(
                f"share_update=mixed splits each batch between the receiver and its "
                f"{self.partners} partner(s): {self.algo}'s batch_size ({hp.batch_size}) must be "
                f"at least {1 + self.partners}; raise --{self.algo}.batch-size")
        check_rule(self)  # what the rule itself requires (e.g. oracle: declared groups)

    def warnings(self) -> list[str]:
        """Settings that can train but are probably not what was meant (the CLI prints them)."""
        out = []
        if len(self.tasks) == 1 and self.sharing != "none":
            out.append(f"one task and rule {self.sharing!r}: there is no other task to share "
                       "with, so the run trains alone (as --sharing none)")
        learner = LEARNERS[self.algo]
        hp = learner.hyper(self)
        if learner.shares and hp.batch_size > hp.buffer_size:
            out.append(f"{self.algo}'s batch_size ({hp.batch_size}) is larger than its "
                       f"buffer_size ({hp.buffer_size}): every batch repeats the buffer's "
                       f"transitions, at the cost of a full batch; lower --{self.algo}.batch-size "
                       f"or raise --{self.algo}.buffer-size")
        return out

    @property
    def task_specs(self) -> tuple[TaskSpec, ...]:
        return tuple(parse_task(t) for t in self.tasks)

    @property
    def group_ids(self) -> tuple[int, ...]:
        """The group number of every task (:func:`parse_groups` of ``groups``)."""
        return parse_groups(self.groups, self.tasks)

    @property
    def agent_steps(self) -> int:
        """Environment steps of each agent (round-robin split of ``total_steps``)."""
        return self.total_steps // len(self.tasks)

    @property
    def partners(self) -> int:
        """Shared batches each receiver learns from in one update round: one with
        ``share_with="random"``, every other task's with ``"all"`` (none with one task)."""
        n = len(self.tasks)
        return 0 if n < 2 else (1 if self.share_with == "random" else n - 1)

    @property
    def sharing_updates(self) -> int:
        """Updates of each agent in one update round of a sharing rule: ``1 + partners`` with
        ``share_update="separate"`` (its own batch, then each shared batch), 1 with ``"mixed"``;
        ``none`` makes one."""
        return 1 + self.partners if self.share_update == "separate" else 1

    @property
    def num_envs(self) -> int:
        """Training envs per task: the replay learner's ``num_envs`` (1 for a rollout learner)."""
        learner = LEARNERS[self.algo]
        return getattr(learner.hyper(self), "num_envs", 1) if learner.shares else 1


def whole_rounds(steps_per_task: int, eval_every: int, num_envs: int) -> tuple[int, int]:
    """``steps_per_task`` and ``eval_every`` rounded down to multiples of ``num_envs`` (at least
    one round), as a round steps every env of each task once. For budgets a program derives (a
    suite's, compare's ``--quick``); a user's own numbers are checked instead, with an error
    naming them.

    >>> whole_rounds(25_000, 2_500, 8)
    (25000, 2496)
    >>> whole_rounds(1_000, 5, 1)
    (1000, 5)
    """
    return (max(num_envs, steps_per_task // num_envs * num_envs),
            max(num_envs, eval_every // num_envs * num_envs))


def config_to_dict(config: TrainConfig) -> dict:
    return dataclasses.asdict(config)


def config_json(config: TrainConfig) -> dict:
    """The config as ``config.json`` stores it (JSON's types: tuples as lists)."""
    return json.loads(json.dumps(config_to_dict(config)))


REMOVED_KEYS = {"SACConfig": {"total_timesteps"}, "PPOConfig": {"total_timesteps"}}
"""Keys older versions wrote into config.json and this one ignores (the run's budget is
``total_steps``, its one source)."""


def _type_error(where: str, name: str, value: Any, want: str) -> UserError:
    return UserError(f"{where}: {name} must be {want}, got {value!r}")


def _checked(where: str, name: str, value: Any, default: Any) -> Any:
    """``value`` for a field whose default is ``default``, type-checked (ints also as floats)."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise _type_error(where, name, value, "true or false")
    elif isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise _type_error(where, name, value, "an integer")
    elif isinstance(default, float) or (default is None and name.endswith("nats")):
        if value is None and default is None:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _type_error(where, name, value, "a number")
        return float(value)
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise _type_error(where, name, value, "a string")
    elif isinstance(default, tuple):
        if not isinstance(value, (list, tuple)):
            raise _type_error(where, name, value, "a list")
        want = type(default[0]) if default else None
        if want is not None and not all(isinstance(v, want) and not isinstance(v, bool)
                                        for v in value):
            raise _type_error(where, name, value, f"a list of {want.__name__}")
        return tuple(value)
    return value


def _build(cls, data: Any, where: str = "config"):
    if not isinstance(data, dict):
        raise UserError(f"{where} must be a JSON object of {cls.__name__} fields (as written by "
                         f"--save-config), got a {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    data = {k: v for k, v in data.items() if k not in REMOVED_KEYS.get(cls.__name__, ())}
    unknown = set(data) - set(fields)
    if unknown:
        raise UserError(f"{where}: unknown {cls.__name__} keys {', '.join(sorted(map(str, unknown)))}; "
                         f"known: {', '.join(fields)}")
    defaults = cls() if cls is not TrainConfig else TrainConfig()
    kwargs = {}
    for name, value in data.items():
        default = getattr(defaults, name)
        if dataclasses.is_dataclass(default):
            kwargs[name] = _build(type(default), value, f"{where}: {name}")
        elif name == "tasks":
            kwargs[name] = _checked(where, name, value, ("",))
        else:
            kwargs[name] = _checked(where, name, value, default)
    try:
        return cls(**kwargs)
    except ValueError as err:
        if str(err).startswith(where):
            raise
        raise UserError(f"{where}: {err}") from None


def saved_before_engine(data: dict) -> dict:
    """A stored config dict as this version reads it: one without ``engine`` was written
    before the fused path existed, so its runs ran on the host (``engine="python"``)."""
    if isinstance(data, dict) and "tasks" in data and "engine" not in data:
        return {**data, "engine": "python"}
    return data


def config_from_dict(data: dict, where: str = "config") -> TrainConfig:
    """A :class:`TrainConfig` from its dict (``config_to_dict`` / ``config.json``); ``ValueError``
    naming ``where`` and the key for anything that is not one."""
    return _build(TrainConfig, data, where)


def save_config(config: TrainConfig, path: Path) -> None:
    Path(path).write_text(json.dumps(config_to_dict(config), indent=2) + "\n")


def load_config(path: Path) -> TrainConfig:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file {path} does not exist")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise UserError(f"config file {path} is not valid JSON ({err}); write it with "
                         "--save-config, or give an earlier run's config.json") from None
    except (OSError, UnicodeDecodeError) as err:
        raise UserError(f"config file {path} cannot be read: {err}") from None
    return config_from_dict(data, f"config file {path}")

