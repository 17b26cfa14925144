"""The ``otshare`` command line.

Sub-commands are plain functions whose docstrings are their ``--help`` (parsed by tyro). How a
command ends:

* a user mistake ends in one line, ``otshare: error: ...``, and exit status 2: a
  :class:`~otshare.errors.UserError` (otshare's checks: they name the value and the fix), an
  ``OSError`` (a missing,
  unreadable or damaged file; a folder that cannot be written), a JAX platform that cannot
  start (:func:`otshare.train.platform.check_platform`); parse errors (unknown option, wrong type) are tyro's own message, also exit status 2;
* runs of a comparison that failed: the report of the others, then one line naming the failed
  runs and their logs, exit status 1;
* anything else is a bug, not a mistake in the command, whatever its type (a ``ValueError``
  raised inside NumPy or JAX among them): its traceback, a line saying so, exit status 1;
* Ctrl-C (or SIGTERM): what is kept and how to continue, exit status 130.

``--debug`` (anywhere on the command line) or ``OTSHARE_DEBUG=1`` shows the traceback of every
error, user mistakes included.
"""

from __future__ import annotations

import dataclasses
import json as json_module
import sys
import time
import typing
from collections.abc import Iterable
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

import tyro

from otshare import __version__, checks
from otshare.agents.registry import LEARNERS
from otshare.agents.settings import LEARNER_SETTINGS
from otshare.cli_defaults import DEFAULT_NOTE, train_default
from otshare.config import TrainConfig
from otshare.errors import UserError
from otshare.experiments import registry
from otshare.experiments.comparison import PER_RUN
from otshare.experiments.runner import SINGLE_THREAD_XLA
from otshare.sharing import RULES
from otshare.sharing.registry import rules_help


# --------------------------------------------------------------------------- generated help
# The help of every flag that names learners, learner settings, presets, suites or sharing rules
# is built here from their registries, so that a new one is listed without editing a help text.
def _either(names: Iterable[str]) -> str:
    """``a, b or c``.

    >>> _either(["a", "b", "c"]), _either(["a"])
    ('a, b or c', 'a')
    """
    names = list(names)
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"


RULES_HELP = ", ".join(RULES)
"""The sharing rules (the keys of :data:`otshare.sharing.RULES`), as the help lists them."""
SHARING_HELP = f"Sharing rule. {rules_help()} (docs/train.md)."
"""Every registered rule with its one-line summary (``RuleEntry.summary``)."""
ALGO_HELP = (f"Learner: {_either(k for k, v in LEARNERS.items() if v.shares)} (with sharing), or "
             f"{_either(k for k, v in LEARNERS.items() if not v.shares)} (each task alone, no "
             "sharing); otshare.agents.registry.")
LEARNER_SETTINGS_HELP = _either(f"{name} ({s.algo})" for name, s in LEARNER_SETTINGS.items())
"""Every named learner setting with its learner (:data:`otshare.agents.settings.LEARNER_SETTINGS`)."""
PRESETS_HELP = ", ".join(registry.names("preset"))
SUITES_HELP = ", ".join(registry.names("suite"))

_HINTS = typing.get_type_hints(TrainConfig, include_extras=True)


def _flags(name: str, doc: str, annotations: dict[str, Any]) -> type:
    """A subclass of ``TrainConfig`` called ``name`` as a command's flags: each field named in
    ``annotations`` gets that annotation (its generated help, or hidden), with its default; every
    other field is ``TrainConfig``'s, its docstring its help."""
    defaults = {f.name: f.default for f in dataclasses.fields(TrainConfig)}
    cls = dataclasses.make_dataclass(
        name, [(k, t, dataclasses.field(default=defaults[k])) for k, t in annotations.items()],
        bases=(TrainConfig,), frozen=True)
    cls.__module__, cls.__doc__ = __name__, doc
    return cls


_GENERATED = {
    "sharing": Annotated[_HINTS["sharing"], tyro.conf.arg(help=SHARING_HELP)],
    "algo": Annotated[_HINTS["algo"], tyro.conf.arg(help=ALGO_HELP)],
}

TrainRunConfig = _flags("TrainRunConfig", """``TrainConfig`` as train's flags: the help of the
fields that name registered rules and learners generated from their registries.""", _GENERATED)

CompareRunConfig = _flags("CompareRunConfig", """``TrainConfig`` as compare's flags: the settings
each run takes from compare's own flags (:data:`otshare.experiments.comparison.PER_RUN`) are not
flags of compare (hidden from its ``--help``; given anyway, they are an error).""",
    {**_GENERATED, **{k: tyro.conf.Suppress[_HINTS[k]] for k in PER_RUN}})


@dataclasses.dataclass(frozen=True)
class Toy:
    """Thesis Table 4.1: WD, SWD and Sinkhorn (reg 0.1, 1, 10) between the toy agents 1-2, 1-3, 1-1.

    Builds the three grid agents' state distributions exactly (thesis Fig. 4.1) and prints our
    values beside the thesis's with the relative difference.
    """

    json: bool = False
    """Print the table as JSON instead of a formatted table."""
    n_projections: int = 20_000
    """Random directions for the SWD column (Monte-Carlo error ~0.2% at 20000)."""
    seed: int = 0
    """Seed of the SWD directions."""


def run_toy(args: Toy) -> None:
    from otshare.ot.toy import COLUMNS, toy_table

    rows = toy_table(n_projections=args.n_projections, seed=args.seed)
    if args.json:
        print(json_module.dumps([r.as_dict() for r in rows], indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title="Thesis Table 4.1: OT distances between the toy agents' state distributions")
    for col in ("pair", "metric", "ours", "thesis", "rel. diff", "converged"):
        table.add_column(col, justify="left" if col in ("pair", "metric") else "right")
    for row in rows:
        for i, col in enumerate(COLUMNS):
            rel = row.relative_difference[col]
            table.add_row(
                row.pair if i == 0 else "",
                col,
                f"{row.ours[col]:.6f}",
                f"{row.thesis[col]:.6f}",
                "n/a (thesis 0)" if rel is None else f"{100 * rel:+.2f}%",
                "yes" if row.converged[col] else "NO",
                end_section=i == len(COLUMNS) - 1,
            )
    console = Console()
    console.print(table)
    console.print(
        "WD: exact W_1, Manhattan cost. SWD: SW_1, Euclidean projections. Sinkhorn: <P, M> of the "
        "entropic plan, K = exp(-M/reg), Manhattan cost. Why the self-pair differs: docs/ot.md."
    )



@dataclasses.dataclass(frozen=True)
class Train:
    """Train one agent per task side by side, sharing replay experience (thesis Algorithm 6).

    Without --out the run goes to runs/<date>-<time>-<algo>-<sharing>-s<seed>. Flags given with --preset
    override the preset's values; --resume RUN_DIR continues a killed run with its saved config.
    """

    config: Annotated[TrainRunConfig, tyro.conf.arg(name="")]
    out: Optional[Path] = None
    """Run directory to create (config.json, manifest.json, metrics.csv, sharing.csv, checkpoint.msgpack)."""
    preset: Annotated[Optional[str], tyro.conf.arg(
        help=f"Named preset giving the defaults: {PRESETS_HELP}.")] = None
    learner: Annotated[Optional[str], tyro.conf.arg(
        help=f"Named learner setting giving the learner and its defaults: {LEARNER_SETTINGS_HELP} "
             "(what each is: docs/agents.md).")] = None
    config_file: Optional[Path] = None
    """A config.json (e.g. an earlier run's) giving the defaults; flags override it."""
    resume: Optional[Path] = None
    """Continue the run in this directory from its last checkpoint (no other flags)."""
    allow_pickle: bool = False
    """With --resume: read the pickled checkpoint.pkl of a folder an earlier otshare wrote. Loading a pickle runs whatever code it holds: only for a folder you trust."""
    save_config: Optional[Path] = None
    """Write the resolved config to this JSON file and exit without training."""
    quiet: bool = False
    """No progress display."""


def _default_run_dir(config: TrainConfig) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{stamp}-{config.algo}-{config.sharing}-s{config.seed}"


_INTERRUPTED_HINT: list[str] = []
"""What to tell the user on Ctrl-C: set by the sub-command that is running."""


def run_train(args: Train, default: TrainConfig) -> None:
    from otshare.config import save_config
    from otshare.train import resume, train
    from otshare.train.run_dir import run_status

    if args.allow_pickle and args.resume is None:
        raise UserError("--allow-pickle reads the pickled checkpoint of a run to --resume; "
                        "give it with --resume")
    if args.resume is not None:
        if args.config != default or args.out or args.preset or args.config_file or args.learner:
            raise UserError("--resume continues a run with its saved config: drop the other flags")
        status = run_status(args.resume)
        if status.finished:
            print(f"{args.resume} is finished already ({status.total} agent steps per task); "
                  f"nothing to do. Its results: otshare report {args.resume}")
            return
        _INTERRUPTED_HINT[:] = [f"continue with: otshare train --resume {args.resume}"]
        out = resume(args.resume, progress=not args.quiet, allow_pickle=args.allow_pickle)
        if not args.quiet:
            print(f"run finished: {out}")
        return
    _warn(args.config.warnings())
    if args.save_config is not None:
        if args.save_config.is_dir():
            raise UserError(f"--save-config {args.save_config} is a directory; give a file path")
        save_config(args.config, args.save_config)
        print(f"config written to {args.save_config}")
        return
    out = args.out or _default_run_dir(args.config)
    _INTERRUPTED_HINT[:] = [f"the last checkpoint is kept; continue with: otshare train "
                            f"--resume {out}"]
    train(args.config, out, progress=not args.quiet, notes=_notes(args.quiet))
    if not args.quiet:
        print(f"run finished: {out}")


def _notes(quiet: bool) -> tuple[str, ...]:
    """:data:`otshare.cli_defaults.DEFAULT_NOTE` (the learner and rule chosen for a run that named none), printed
    by the run once its checks have passed; nothing with ``--quiet``."""
    return () if quiet else tuple(DEFAULT_NOTE)


def _warn(lines: list[str]) -> None:
    for line in lines:
        print(f"otshare: warning: {line}", file=sys.stderr)


@dataclasses.dataclass(frozen=True)
class ShowTask:
    """Show a task before training on it: the room and a random policy's state-visitation heatmap.

    Writes one PNG. Task keyword arguments use the training syntax, e.g.
    OTShare/MultiColorRoom-v0:n_goals=4,target_color=red.
    """

    task: tyro.conf.Positional[str]
    """A registered task id, optionally ID:key=value,key=value."""
    episodes: int = 20
    """Random-policy episodes for the heatmap."""
    seed: int = 0
    """Seed of the episodes."""
    out: Optional[Path] = None
    """PNG path (default: <task name>.png in the current directory)."""


def run_show_task(args: ShowTask) -> None:
    from otshare.config import parse_task
    from otshare.envs.preview import preview

    spec = parse_task(args.task)
    out = args.out or Path(spec.env_id.replace("/", "_") + ".png")
    path = preview(spec.env_id, args.episodes, args.seed, out, **dict(spec.kwargs))
    print(f"wrote {path}")


@dataclasses.dataclass(frozen=True)
class Evaluate:
    """Evaluate a saved run's agents: mean return and success per task, optionally a GIF of an episode.

    Episode e of task i resets with the seed the run's own evaluations used (docs/train.md), so a
    finished run with --episodes equal to its eval_episodes plays its last evaluation's episodes.
    """

    run: tyro.conf.Positional[Path]
    """A run directory (otshare train --out)."""
    task: Optional[str] = None
    """One task: its index (0, 1, ...) or its name as written in the run (default: every task)."""
    episodes: int = 10
    """Episodes per task."""
    greedy: bool = False
    """The greedy action instead of a sampled one."""
    render: Optional[Path] = None
    """Folder to write task<i>.gif into: the frames of each task's first episode."""
    seed: int = 0
    """Seed of the sampled actions."""
    json: bool = False
    """Print the scores as JSON."""
    allow_pickle: bool = False
    """Read the pickled files (checkpoint.pkl, learner_task<i>.pkl) of a folder an earlier otshare wrote. Loading a pickle runs whatever code it holds: only for a folder you trust."""


def run_evaluate(args: Evaluate) -> None:
    from otshare.train.playback import evaluate_run
    from otshare.train.progress import short_task

    scores = evaluate_run(args.run, args.task, args.episodes, args.greedy, args.render, args.seed,
                          allow_pickle=args.allow_pickle)
    if args.json:
        print(json_module.dumps([{**dataclasses.asdict(s), "gif": s.gif and str(s.gif)}
                                 for s in scores], indent=2))
        return
    mode = "greedy" if args.greedy else "sampled"
    print(f"{args.run}: {args.episodes} episodes per task, {mode} actions")
    for s in scores:
        line = (f"  {short_task(s.task)}: return {s.mean_return:.3f} (std {s.std_return:.3f}), "
                f"success {'-' if s.success != s.success else f'{s.success:.2f}'}")
        print(line + (f", {s.gif}" if s.gif else ""))


@dataclasses.dataclass(frozen=True)
class Reproduce:
    """Run the thesis experiments and the beyond-the-thesis one (or --only some); write report.md.

    Runs execute in parallel (local worker processes, or a Ray cluster); finished runs are skipped,
    so a stopped sweep continues where it was. See docs/reproduce.md.
    """

    out: Path = Path("results")
    """Sweep directory: run directories, sweep.json, report.md, figures/."""
    quick: bool = False
    """Reduced version (fewer seeds and steps, labelled QUICK everywhere), < 15 min on 2 cores."""
    only: Optional[str] = None
    """Comma-separated experiments to run: toy, ppo-corner, left-right, multicolor (the thesis), beyond (sharing across tasks that differ)."""
    backend: Literal["local", "ray"] = "local"
    """local (worker processes on this machine) or ray (needs `pip install ray`)."""
    address: Optional[str] = None
    """Address of an existing Ray cluster (ray backend); default: start a local Ray instance."""
    workers: Optional[int] = None
    """Local worker processes (default: one per core)."""


def run_reproduce(args: Reproduce) -> None:
    from otshare.experiments.reproduce import reproduce

    _INTERRUPTED_HINT[:] = [f"finished runs are kept; continue with the same command "
                            f"(--out {args.out})"]
    report = reproduce(args.out, quick=args.quick, only=args.only, backend=args.backend,
                       address=args.address, workers=args.workers)
    print(f"report: {report}")


@dataclasses.dataclass(frozen=True)
class Report:
    """Rebuild report.md and its figures from existing results, without training."""

    path: tyro.conf.Positional[Path]
    """A sweep directory (from `otshare reproduce`), a comparison (from `otshare compare`) or one run directory."""


def run_report(args: Report) -> None:
    from otshare.experiments.comparison import COMPARE_FILE, folder_lock
    from otshare.experiments.report import build_report

    if (Path(args.path) / COMPARE_FILE).is_file():  # not while a compare writes the same record
        with folder_lock(args.path):
            print(f"report: {build_report(args.path)}")
        return
    print(f"report: {build_report(args.path)}")


def _as(cls, config: TrainConfig):
    """``config`` as an instance of ``cls`` (``TrainConfig``, :data:`TrainRunConfig` or
    :data:`CompareRunConfig`)."""
    return cls(**{f.name: getattr(config, f.name) for f in dataclasses.fields(TrainConfig)})


@dataclasses.dataclass(frozen=True)
class Compare:
    """Compare sharing rules on one task set: every rule x seed, then compare.md with CIs and verdicts.

    Give the tasks with --tasks (and their groups with --groups) or take a built-in --suite
    (docs/compare.md), whose tasks, groups, learner and budget are the defaults that flags
    override. Every train flag applies to all runs, except --sharing,
    --share-reward and --seed, which compare sets per run from --rules, --share-rewards and
    --seeds (so they are not flags of compare). Needs at least two tasks. Finished runs are
    skipped and killed ones resumed, so the same command continues a comparison.
    """

    config: Annotated[CompareRunConfig, tyro.conf.arg(name="")]
    suite: Annotated[Optional[str], tyro.conf.arg(
        help=f"Built-in suite: {SUITES_HELP} (what each is: docs/compare.md; the held-out ones: "
             "docs/protection.md).")] = None
    rules: Annotated[str, tyro.conf.arg(
        help=f"Comma-separated rules ({RULES_HELP}), each optionally RULE+LABEL (e.g. "
             "ot+relabel); none-Mx is none with M times the own-data updates.")] = "none,full,ot"
    matched: bool = True
    """With none and a sharing rule, also run the matched baseline none-Mx: none with as many own-data updates per round as a sharing round makes (none-2x with one partner per round); every 'sharing helps' is judged against it too (docs/compare.md)."""
    share_rewards: str = "source"
    """Comma-separated reward labels (source, zero, relabel) crossed with the rules given without one."""
    seeds: int = 3
    """Seeds per rule (0 .. N-1)."""
    learner: Annotated[Optional[str], tyro.conf.arg(
        help=f"Named learner setting (the learner and its defaults): {LEARNER_SETTINGS_HELP} (a "
             "suite brings its own; what each is: docs/agents.md).")] = None
    out: Optional[Path] = None
    """Comparison directory (default runs/compare-<suite>-<date>-<time>)."""
    quick: bool = False
    """A fifth of the steps (but at least 600 per task) and at most 2 seeds, labelled QUICK (2 seeds: numbers without intervals or verdicts)."""
    backend: Literal["local", "ray"] = "local"
    """local (worker processes on this machine) or ray (needs `pip install ray`)."""
    address: Optional[str] = None
    """Address of an existing Ray cluster (ray backend)."""
    workers: Optional[int] = None
    """Local worker processes (default: one per core)."""
    quiet: bool = False
    """No progress display."""


def run_compare(args: Compare, default: TrainConfig) -> None:
    from otshare.experiments.compare import RunsFailed, compare
    from otshare.experiments.comparison import parse_arms, quick_config

    arms = parse_arms(args.rules, args.share_rewards)
    config = args.config
    seeds = args.seeds
    if seeds < 1:
        raise UserError(f"--seeds must be >= 1, got {seeds}")
    if args.quick:
        config, seeds = quick_config(config, seeds)
    _warn([w for w in config.warnings() if not w.startswith("one task")])
    name = args.suite or "tasks"
    out = args.out or Path("runs") / f"compare-{name}-{time.strftime('%Y%m%d-%H%M%S')}"
    _INTERRUPTED_HINT[:] = [f"finished runs are kept; continue with the same command and --out {out}"]
    try:
        report = compare(config, arms, range(seeds), out, suite=args.suite, quick=args.quick,
                         backend=args.backend, workers=args.workers, address=args.address,
                         progress=not args.quiet, matched=args.matched,
                         notes=_notes(args.quiet))
    except RunsFailed as failed:
        _print_compare(failed.report)
        raise
    _print_compare(report)


def _print_compare(report: Path) -> None:
    """The arms' table of a comparison (with CIs) and the files it wrote, on stdout."""
    from rich.console import Console
    from rich.table import Table

    from otshare.experiments.comparison import COMPARE_FILE
    from otshare.experiments.report.verdicts import MIN_SEEDS, not_computed

    plan = json_module.loads((report.parent / COMPARE_FILE).read_text())
    arms = plan.get("results", {}).get("arms", {})
    table = Table(title=f"{plan.get('suite') or 'tasks'}: evaluation return, mean over tasks "
                        "and seeds [95% CI]", title_justify="left")
    for col in ("rule", "seeds", "AUC (whole run)", "final (last 20%)"):
        table.add_column(col, justify="left" if col == "rule" else "right")

    def ci(d):
        if d.get("low") is None or d.get("high") is None:
            return f"{d['estimate']:.3f} [not computed]"
        return f"{d['estimate']:.3f} [{d['low']:.3f}, {d['high']:.3f}]"

    for name, a in arms.items():
        table.add_row(name, str(len(a["seeds"])), ci(a["auc"]), ci(a["final"]))
    console = Console(width=110)
    console.print(table)
    pairs = plan.get("results", {}).get("pairs", {})
    # a verdict from too few seeds is never printed as decided, whatever compare.json holds
    seeds = {name: len(a["seeds"]) for name, a in arms.items()}
    missing, decided = set(), []
    for k, v in pairs.items():
        n = min((seeds.get(name, 0) for name in k.split(" - ")), default=0)
        if n < MIN_SEEDS or v["verdict"].startswith("not computed"):
            missing.add(not_computed(n))
        elif v["verdict"] != "inconclusive":
            decided.append(f"{k}: {v['verdict']}")
    missing = sorted(missing)
    if missing:
        console.print("verdicts (AUC, 95% CI): " + "; ".join(missing), highlight=False)
    if decided:
        console.print("verdicts (AUC, 95% CI): " + "; ".join(decided), highlight=False)
    alone = plan.get("results", {}).get("alone", {})
    if alone:
        console.print("against training alone: " + "; ".join(
            f"{name}: {a['verdict']}" for name, a in alone.items()), highlight=False)
    figures = report.parent / "figures"
    console.print(f"report: {report}", highlight=False, soft_wrap=True)
    console.print("figures: " + ", ".join(str(p) for p in sorted(figures.glob("*.png"))),
                  highlight=False, soft_wrap=True)


RUNNERS = {Toy: run_toy, ShowTask: run_show_task, Reproduce: run_reproduce, Report: run_report,
           Evaluate: run_evaluate}
WITH_DEFAULT = {Train: run_train, Compare: run_compare}  # runners that take the resolved defaults


DEBUG_FLAG = "--debug"
DEBUG_ENV = "OTSHARE_DEBUG"


def main(argv: list[str] | None = None) -> int:
    """The command line's work (:func:`otshare.entry.main` is the console script, which
    imports this module)."""
    import os

    from otshare.interrupt import install

    install()
    # one XLA thread, as the runner's workers (a user's XLA_FLAGS wins); read when XLA starts
    os.environ.setdefault("XLA_FLAGS", SINGLE_THREAD_XLA)
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = DEBUG_FLAG in argv or os.environ.get(DEBUG_ENV, "") not in ("", "0")
    argv = [a for a in argv if a != DEBUG_FLAG]
    if argv[:1] in (["--version"], ["-V"]):
        print(f"otshare {__version__}")
        return 0
    try:
        return _main(argv)
    except KeyboardInterrupt:
        hint = f"; {_INTERRUPTED_HINT[0]}" if _INTERRUPTED_HINT else ""
        print(f"otshare: interrupted{hint}", file=sys.stderr)
        return 130
    except Exception as err:  # noqa: BLE001 - sorted into a user's mistake or a bug
        from otshare.experiments.compare import RunsFailed

        if debug:
            raise
        if isinstance(err, RunsFailed):
            print(f"otshare: error: {err}", file=sys.stderr)
            return 1
        if isinstance(err, (UserError, OSError)):
            print(f"otshare: error: {err}", file=sys.stderr)
            return 2
        import traceback

        traceback.print_exc()
        print(f"otshare: internal error ({type(err).__name__}): this is a bug in otshare, not a "
              "mistake in the command; please report it with the traceback above",
              file=sys.stderr)
        return 1


def _main(argv: list[str]) -> int:
    """Parse ``argv`` and run the sub-command (errors go to :func:`main`)."""
    default = train_default(argv)
    commands = Union[
        Annotated[Toy, tyro.conf.subcommand("toy")],
        Annotated[Train, tyro.conf.subcommand(
            "train", default=Train(config=_as(TrainRunConfig, default)))],
        Annotated[Compare, tyro.conf.subcommand(
            "compare", default=Compare(config=_as(CompareRunConfig, default)))],
        Annotated[ShowTask, tyro.conf.subcommand("show-task")],
        Annotated[Evaluate, tyro.conf.subcommand("evaluate")],
        Annotated[Reproduce, tyro.conf.subcommand("reproduce")],
        Annotated[Report, tyro.conf.subcommand("report")],
    ]
    with checks.deferred():  # a bad nested value: our one-line error, not tyro's box
        args = tyro.cli(
            commands,
            prog="otshare",
            description=f"otshare {__version__}: multi-task RL with experience sharing "
            "weighted by optimal-transport distances.",
            args=argv,
        )
    args = checks.checked(args)
    if type(args) in WITH_DEFAULT:  # the runs take a TrainConfig, not the flags' subclass
        args = dataclasses.replace(args, config=_as(TrainConfig, args.config))
        WITH_DEFAULT[type(args)](args, default)
    else:
        RUNNERS[type(args)](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
