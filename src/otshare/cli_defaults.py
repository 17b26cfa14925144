"""The defaults a command line resolves before it is parsed: for ``train`` and ``compare``, the
``--config-file``, ``--preset`` or ``--suite`` defaults, a ``--learner``'s setting, and where
none gives them the learner and rule the project recommends for the tasks, with the lines that
say so (:data:`DEFAULT_NOTE`). The parser then fills the flags given on top of them."""

from __future__ import annotations

from pathlib import Path

from otshare.agents.registry import LEARNERS
from otshare.config import TrainConfig
from otshare.errors import UserError
from otshare.experiments import registry
from otshare.experiments.comparison import PER_RUN

__all__ = ["DEFAULT_NOTE", "command_of", "flag_of", "prescan", "recommended", "tasks_in",
           "train_default"]


def prescan(argv: list[str], flag: str) -> str | None:
    """The value of the last ``flag VALUE`` or ``flag=VALUE`` in ``argv`` (the last one wins)."""
    found = None
    for i, a in enumerate(argv):
        if a == flag and i + 1 < len(argv):
            found = argv[i + 1]
        elif a.startswith(flag + "="):
            found = a.split("=", 1)[1]
    return found


def flag_of(field: str) -> str:
    """The flag of a ``TrainConfig`` field: ``share_reward`` -> ``--share-reward``."""
    return "--" + field.replace("_", "-")


def command_of(argv: list[str]) -> str | None:
    """The sub-command named in ``argv`` (its first word that is one)."""
    return next((a for a in argv if a in ("train", "compare")), None)


DEFAULT_NOTE: list[str] = []
"""The lines a run that named no learner (or, ``train``, no rule) starts with: set by
:func:`train_default`, printed once the run's checks have passed, before its own first line."""


def tasks_in(argv: list[str]) -> list[str]:
    """The values of the last ``--tasks`` in ``argv``: the words after it up to the next flag,
    with ``--tasks=ID`` giving the first (the last one wins, as in the parser).

    >>> tasks_in(["train", "--tasks", "A", "B", "--seed", "1"]), tasks_in(["--tasks=A", "B"])
    (['A', 'B'], ['A', 'B'])
    """
    starts = [k for k, a in enumerate(argv) if a == "--tasks" or a.startswith("--tasks=")]
    if not starts:
        return []
    flag = argv[starts[-1]]
    rest = argv[starts[-1] + 1:]
    end = next((k for k, a in enumerate(rest) if a.startswith("--")), len(rest))
    first = [flag.split("=", 1)[1]] if "=" in flag else []
    return first + rest[:end]


def recommended(argv: list[str], default: TrainConfig, command: str,
                 recommend_learner: bool) -> TrainConfig:
    """``default`` with the learner setting the project recommends for the tasks of ``argv``
    (:func:`otshare.agents.settings.recommended_learner`) and, for ``train`` without
    ``--sharing``, the recommended rule (:data:`otshare.sharing.RECOMMENDED`); the line saying
    which and why goes to :data:`DEFAULT_NOTE`."""
    import dataclasses as dc

    from otshare.agents.settings import learner_setting, recommended_learner
    from otshare.sharing import RECOMMENDED

    notes = []
    if recommend_learner:
        name, why = recommended_learner(tasks_in(argv) or default.tasks)
        default = learner_setting(name).apply(default)
        notes.append(f"no --learner given: {name}, {why} (--learner NAME chooses another; "
                     "--learner thesis is Table 4.5's SAC)")
    if (command == "train" and prescan(argv, "--sharing") is None
            and LEARNERS[default.algo].shares):
        default = dc.replace(default, sharing=RECOMMENDED)
        notes.append(f"no --sharing given: {RECOMMENDED}, the rule the project's comparisons "
                     "recommend (--sharing ot is the thesis's)")
    DEFAULT_NOTE[:] = [f"otshare: {note}" for note in notes]
    return default


def train_default(argv: list[str]) -> TrainConfig:
    """Defaults of the train flags: the --config-file, else the --preset (train) or --suite
    (compare), else TrainConfig(); then --learner's setting (a learner and its defaults); where
    neither a file, a preset nor a suite gives them, the recommended learner for the tasks (if
    no --learner or --algo names one) and, for ``train``, the recommended rule
    (:func:`recommended`). A preset's and a suite's come from
    :func:`otshare.experiments.registry.train_defaults`."""
    import dataclasses as dc

    from otshare.agents.settings import learner_setting
    from otshare.config import load_config

    command = command_of(argv)
    if command is None:
        return TrainConfig()
    config_file, preset = prescan(argv, "--config-file"), prescan(argv, "--preset")
    suite = prescan(argv, "--suite") if command == "compare" else None
    if command == "compare":
        given = [f for f in (flag_of(k) for k in PER_RUN) if f in argv
                 or any(a.startswith(f + "=") for a in argv)]
        if given:
            raise UserError(f"compare sets {', '.join(given)} per run: use --rules, "
                             "--share-rewards and --seeds instead")
        if suite is None and "--tasks" not in argv and not {"-h", "--help"} & set(argv):
            raise UserError("compare needs the tasks: give --tasks ID ... or --suite NAME "
                             f"({', '.join(registry.names('suite'))})")
    if config_file and preset:
        raise UserError("--preset and --config-file both give the defaults; give one of them")
    if config_file:
        default = load_config(Path(config_file))
    elif preset and command == "train":
        default = registry.train_defaults("preset", preset)
    elif suite:
        default = registry.train_defaults("suite", suite)
    else:
        default = TrainConfig()
    learner = prescan(argv, "--learner")
    if learner:
        default = learner_setting(learner).apply(default)
    algo = prescan(argv, "--algo")
    if algo in LEARNERS and not LEARNERS[algo].shares and prescan(argv, "--sharing") is None:
        default = dc.replace(default, algo=algo, sharing="none")  # it trains each task alone
    if not (config_file or (preset and command == "train") or suite):
        default = recommended(argv, default, command, recommend_learner=not (learner or algo))
    return default
