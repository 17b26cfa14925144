"""What a comparison is: its arms, its directory, its runs and its plan (no running, no report).

A comparison directory is locked (:func:`folder_lock`) while a command trains into it.

An *arm* is a sharing rule with a reward label of the shared data, written ``RULE`` (label
``source``) or ``RULE+LABEL`` (e.g. ``ot+relabel``); ``none`` shares nothing, so it has no label.
``none-Mx`` is ``none`` with ``M`` times the base's own-data updates (its learner's
``gradient_steps`` times ``M``): the *matched* baseline, ``none-2x`` beside a rule that shares
one batch per round, makes as many updates as that rule does (:func:`matched_arm`), so that a
gain of sharing can be told from a gain of updating more often.

Layout of a comparison directory::

    OUT/compare.json                 the plan (tasks, groups, arms, seeds, base config), when and
                                     where it ran, the outcomes, and the report's numbers
    OUT/runs/<arm>-s<seed>/          one run directory per arm and seed (docs/train.md)
    OUT/compare.md, OUT/figures/     the report

``otshare compare`` (:mod:`otshare.experiments.compare`) and the beyond-the-thesis experiment
(:mod:`otshare.experiments.beyond`) build comparisons from these definitions; the report
(:mod:`otshare.experiments.report.compare`) reads them. This module imports neither.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

from otshare.config import config_json
from otshare.errors import UserError
from otshare.experiments.runner import RunSpec

__all__ = ["COMPARE_FILE", "LOCK_FILE", "MIN_TASKS", "OUTPUT_ONLY", "PER_RUN", "RUNS_DIR", "Arm",
           "arm_of", "compare_specs", "flag_for", "folder_lock",
           "learner_that_continues", "make_plan", "matched_arm", "matched_times", "parse_arms",
           "quick_config", "quick_sizes", "setting_differences", "shared_settings",
           "with_matched", "with_updates"]

COMPARE_FILE = "compare.json"
LOCK_FILE = ".compare.lock"
"""Held (``flock``) by the command that trains into a comparison folder, for as long as it does."""

MIN_TASKS = 2
"""A comparison compares how tasks share: it needs at least this many."""
RUNS_DIR = "runs"


@dataclasses.dataclass(frozen=True)
class Arm:
    """A sharing rule, the reward label of the data it shares, and (``none`` only) how many
    times the base's own-data updates it makes."""

    rule: str
    label: str = "source"
    updates: int = 1

    @property
    def name(self) -> str:
        if self.updates > 1:
            return f"{self.rule}-{self.updates}x"
        return self.rule if self.label == "source" else f"{self.rule}+{self.label}"

    @property
    def matched(self) -> bool:
        """Whether it is a ``none`` with more own-data updates than the base (``none-Mx``)."""
        return self.updates > 1


@contextlib.contextmanager
def folder_lock(out: Path):
    """Hold ``OUT/.compare.lock`` while the block runs; ``ValueError`` at once if another
    process holds it (two commands training into one folder would train every run twice and
    overwrite each other's checkpoints). The lock goes with the process, also when it is
    killed. Where ``fcntl`` is missing (Windows) the block runs unlocked."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_FILE
    with path.open("a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            raise UserError(f"{out} is in use: {holder} is training into it; wait until it "
                             "ends (the same command then continues it), or choose another "
                             "--out") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"otshare compare (pid {os.getpid()})\n")
        fh.flush()
        try:
            yield
        finally:
            fh.seek(0)
            fh.truncate()
            fcntl.flock(fh, fcntl.LOCK_UN)


def _gradient_steps(config: dict) -> int | None:
    """The replay learner's ``gradient_steps`` in a stored config (None for a rollout learner)."""
    hp = config.get(config.get("algo", "sac"), {})
    value = hp.get("gradient_steps") if isinstance(hp, dict) else None
    return int(value) if isinstance(value, (int, float)) and value > 0 else None


def arm_of(config: dict, base: dict | None = None) -> Arm:
    """The arm of a run from its saved config (``config.json`` as a dict). With the
    comparison's ``base`` config, a ``none`` run whose learner makes ``M > 1`` times the base's
    ``gradient_steps`` is ``none-Mx``."""
    rule = config.get("sharing", "none")
    if rule != "none":
        return Arm(rule, config.get("share_reward", "source"))
    mine, theirs = _gradient_steps(config), None if base is None else _gradient_steps(base)
    if mine and theirs and mine > theirs and mine % theirs == 0:
        return Arm("none", updates=mine // theirs)
    return Arm("none")


def matched_arm(base) -> Arm:
    """The ``none`` that makes as many own-data updates per round as a sharing rule of ``base``
    (a ``TrainConfig``) makes updates: ``base.sharing_updates`` times the base's (``none-2x``
    with one partner per round, ``none-4x`` with ``share_with="all"`` and four tasks)."""
    return Arm("none", updates=base.sharing_updates)


def with_matched(arms: Sequence[Arm], base) -> tuple[Arm, ...]:
    """``arms`` with the matched baseline (:func:`matched_arm`) after ``none``, when ``none``
    and a sharing rule are among them, a sharing round makes more updates than ``none``'s
    (not with ``share_update="mixed"``) and no ``none-Mx`` is there (a user's own is kept)."""
    arms = tuple(arms)
    if (Arm("none") not in arms or not any(a.rule != "none" for a in arms)
            or any(a.matched for a in arms) or base.sharing_updates < 2):
        return arms
    at = arms.index(Arm("none")) + 1
    return arms[:at] + (matched_arm(base),) + arms[at:]


def with_updates(config, times: int):
    """``config`` (a ``TrainConfig``) whose replay learner makes ``times`` times its updates
    (``gradient_steps``); ``ValueError`` for a learner that makes no replay updates."""
    from otshare.agents.registry import learner_of

    learner = learner_of(config)
    if times == 1:
        return config
    if not learner.shares:
        raise UserError(f"none-{times}x needs a replay learner (its gradient_steps); "
                         f"{config.algo} trains each task alone")
    hp = learner.hyper(config)
    return dataclasses.replace(config, **{learner.name: dataclasses.replace(
        hp, gradient_steps=hp.gradient_steps * times)})


def _split(values: str | Sequence[str]) -> list[str]:
    items = [values] if isinstance(values, str) else list(values)
    return [x.strip() for item in items for x in str(item).split(",") if x.strip()]


def parse_arms(rules: str | Sequence[str], labels: str | Sequence[str] = ("source",)) -> tuple[Arm, ...]:
    """Arms from ``--rules`` (``RULE`` or ``RULE+LABEL``, comma-separated) crossed with
    ``--share-rewards`` for the rules given without a label; ``none`` once, unlabelled.

    Examples
    --------
    >>> [a.name for a in parse_arms("none,full,ot+zero", "source,relabel")]
    ['none', 'full', 'full+relabel', 'ot+zero']
    >>> parse_arms("none,none-3x")[1]
    Arm(rule='none', label='source', updates=3)
    """
    from otshare.sharing import RULES
    from otshare.sharing.labels import REWARD_LABELS

    label_list = _split(labels) or ["source"]
    for lab in label_list:
        if lab not in REWARD_LABELS:
            raise UserError(f"unknown reward label {lab!r} in --share-rewards; choose from "
                             f"{', '.join(REWARD_LABELS)}")
    arms: list[Arm] = []
    for item in _split(rules):
        times = matched_times(item)
        if times is not None:
            if Arm("none", updates=times) not in arms:
                arms.append(Arm("none", updates=times))
            continue
        rule, _, lab = item.partition("+")
        if rule not in RULES:
            raise UserError(f"unknown sharing rule {rule!r} in --rules; choose from "
                             f"{', '.join(RULES)} (optionally RULE+LABEL, e.g. ot+relabel)")
        if lab and lab not in REWARD_LABELS:
            raise UserError(f"unknown reward label {lab!r} in --rules item {item!r}; choose "
                             f"from {', '.join(REWARD_LABELS)}")
        for label in ([lab] if lab else label_list):
            arm = Arm(rule, "source" if rule == "none" else label)
            if arm not in arms:
                arms.append(arm)
    if not arms:
        raise UserError("--rules is empty: give at least one rule, e.g. --rules none,full,ot")
    return tuple(arms)


def matched_times(item: str) -> int | None:
    """``M`` of an item ``none-Mx`` of ``--rules`` (``ValueError`` for ``M < 2``), else None."""
    import re

    match = re.fullmatch(r"none-(\d+)x", item)
    if match is None:
        return None
    times = int(match.group(1))
    if times < 2:
        raise UserError(f"--rules item {item!r}: none-Mx needs M >= 2 (none-1x is none)")
    return times


def quick_sizes(total_steps: int, n_tasks: int, seeds: int) -> tuple[int, int]:
    """``--quick``: a fifth of the steps (at least 600 per task) and at most 2 seeds."""
    return max(total_steps // 5, 600 * n_tasks), min(seeds, 2)


def quick_config(config, seeds: int):
    """``(config, seeds)`` of ``--quick``: :func:`quick_sizes`, at least 10 evaluations per run,
    in whole rounds of the learner's envs (:func:`otshare.config.whole_rounds`)."""
    from otshare.config import whole_rounds

    n = len(config.tasks)
    steps, seeds = quick_sizes(config.total_steps, n, seeds)
    per_task, every = whole_rounds(steps // n, max(1, min(config.eval_every, steps // n // 10)),
                                   config.num_envs)
    return dataclasses.replace(config, total_steps=per_task * n, eval_every=every), seeds


def compare_specs(base, arms: Sequence[Arm], seeds: Sequence[int], out: Path,
                  prefix: str = "") -> list[RunSpec]:
    """One run per arm and seed: ``base`` with the arm's rule, label and the seed (and, for
    ``none-Mx``, ``M`` times its learner's updates: :func:`with_updates`)."""
    specs = []
    for arm in arms:
        for seed in seeds:
            cfg = with_updates(dataclasses.replace(base, sharing=arm.rule,
                                                   share_reward=arm.label, seed=seed),
                               arm.updates)
            name = f"{prefix}{arm.name}-s{seed}"
            specs.append(RunSpec(name, cfg, Path(out) / RUNS_DIR / name))
    return specs


PER_RUN = ("sharing", "share_reward", "seed")
"""The settings (``TrainConfig`` fields) each run of a comparison takes from compare's own flags
(its arm and seed: ``--rules``, ``--share-rewards``, ``--seeds``), so they are no flags of
``otshare compare``; every other setting is the comparison's, shared by all its runs."""
OUTPUT_ONLY = ("tensorboard",)
"""Settings that change what a run writes, not what it computes."""


def shared_settings(base: dict) -> dict:
    """The settings of a stored base config that every run of the comparison shares, read as
    this version reads a config (a field added since, with its default, is no difference)."""
    from otshare.config import config_from_dict, saved_before_engine

    try:
        base = config_json(config_from_dict(saved_before_engine(base)))
    except ValueError:  # not a config this version reads: compared as stored
        pass
    return {k: v for k, v in base.items() if k not in PER_RUN}


def setting_differences(a, b, default=None, path: str = "") -> list[str]:
    """Where settings ``a`` and ``b`` (config dicts, nested) differ, as dotted paths. A setting
    that one of them lacks (a later version added it) does not count if the other has it at
    ``default``, this version's default: the older run had no such setting and behaved as its
    default does.

    >>> setting_differences({"x": 1, "sac": {"n_step": 3}}, {"x": 1, "sac": {"n_step": 1}})
    ['sac.n_step']
    """
    if isinstance(a, dict) and isinstance(b, dict):
        default = default if isinstance(default, dict) else {}
        out = []
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                if (a if k in a else b)[k] != default.get(k, object()):
                    out.append(f"{path}{k}")
            else:
                out += setting_differences(a[k], b[k], default.get(k), f"{path}{k}.")
        return out
    return [] if a == b else [path.rstrip(".")]


def flag_for(stored: dict, path: str) -> str:
    """The command-line flag that sets the setting at dotted ``path`` to its value in the
    ``stored`` config dict.

    >>> flag_for({"eval_greedy": False, "sac": {"n_step": 3}}, "eval_greedy")
    '--no-eval-greedy'
    >>> flag_for({"eval_greedy": True, "sac": {"n_step": 3}}, "sac.n_step")
    '--sac.n-step 3'
    """
    value = stored
    for key in path.split("."):
        value = value.get(key) if isinstance(value, dict) else None
    name = path.replace("_", "-")
    if isinstance(value, bool):
        parent, _, leaf = name.rpartition(".")
        return f"--{parent + '.' if parent else ''}{'' if value else 'no-'}{leaf}"
    if isinstance(value, list):
        return f"--{name} {' '.join(map(str, value))}"
    return f"--{name} {value}"


def learner_that_continues(stored_base: dict, base) -> str | None:
    """The named learner setting (``--learner``) that, applied to ``base`` (a ``TrainConfig``),
    gives a stored comparison's shared settings, if one does and ``base`` does not already: the
    flag a user adds to continue a comparison made before its suite changed learner."""
    from otshare.agents.settings import LEARNER_SETTINGS

    stored = shared_settings(stored_base)
    if shared_settings(config_json(base)) == stored:
        return None
    for name, setting in LEARNER_SETTINGS.items():
        try:
            candidate = setting.apply(base)
        except ValueError:
            continue
        if shared_settings(config_json(candidate)) == stored:
            return name
    return None


def make_plan(base, arms: Sequence[Arm], seeds: Sequence[int], suite: str | None,
              quick: bool) -> dict:
    """What ``compare.json`` says the comparison is: its tasks, groups, arms, seeds, base config."""
    return {"kind": "compare", "suite": suite, "quick": bool(quick), "tasks": list(base.tasks),
            "groups": list(base.groups), "arms": [a.name for a in arms],
            "seeds": sorted(seeds), "base": config_json(base)}
