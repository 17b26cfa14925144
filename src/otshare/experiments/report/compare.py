"""The report of a comparison (``otshare compare``): the arms side by side on one task set.

An arm is a sharing rule with the reward label of its shared data
(:class:`~otshare.experiments.comparison.Arm`); the tables head its column "rule".
``compare.md`` holds, with 95% stratified bootstrap CIs over seeds (tasks are the strata),
computed only for arms with at least :data:`~otshare.experiments.report.verdicts.MIN_SEEDS`
seeds (fewer: the numbers, with the interval and verdict "not computed"):

* per arm: the AUC of the evaluation return over the whole run (its mean height), the final
  return (mean of the last 20% of evaluations), and its cost: agent-updates per second in the
  steady windows (:func:`run_cost`: after the first window with updates, where the jit
  compilation happens), the warm-up (training time up to the end of that window) and the whole
  run's time with the process's start-up, both of which depend on the runs a worker ran before;
* learning curves averaged over tasks and per task;
* pairwise verdicts between arms on the AUC: ``A > B``, ``A ~ B`` or ``inconclusive``
  (:func:`~otshare.experiments.report.verdicts.compare_pair`; a user's comparison tests no thesis
  claim, so nothing here is "reproduced");
* for each arm whose rule's weight is not constant, the task x task matrix of its mean sharing
  weight over training (a heatmap) and the weights over training; with declared groups, the rank
  correlation of that matrix with the groups' (the oracle's) matrix.

Runs of one arm with the same seed are one seed: the first (by path) counts, the others are
listed as repeats. The same numbers go to ``compare.json`` beside the plan.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from otshare.agents.registry import learner_of
from otshare.config import config_from_dict
from otshare.errors import UserError
from otshare.experiments import aggregate as agg
from otshare.experiments.comparison import COMPARE_FILE, MIN_TASKS, RUNS_DIR, arm_of
from otshare.experiments.report.alone import alone_table
from otshare.experiments.report.common import (
    Doc,
    Run,
    curve_of,
    fmt,
    jsonable,
    load_runs,
    per_run,
    plot_curves,
    pyplot,
    save_figure,
)
from otshare.experiments.report.costs import RunCost, run_cost
from otshare.experiments.report.field import (
    IMPROVEMENT_TEXT,
    improvement_rows,
    plot_profiles,
)
from otshare.experiments.report.judge import (
    Judgement,
    Protection,
    judge,
    protection_of,
    sharing_updates_of,
)
from otshare.experiments.report.pairs import cell as _cell
from otshare.experiments.report.pairs import ci_of as _ci
from otshare.experiments.report.pairs import pair_of
from otshare.experiments.report.verdicts import (
    COMPARE_VERDICT_TEXT,
    MARGIN,
    MIN_SEEDS,
    PROTECT_TEXT,
)
from otshare.experiments.report.weights import (
    CONSTANT_WEIGHT_RULES,
    group_matrix,
    has_groups,
    nanmean,
    plot_weights,
    rank_correlation,
    weight_matrix,
    weight_series,
)
from otshare.experiments.sweep import write_record
from otshare.train.progress import short_task

__all__ = ["CONSTANT_WEIGHT_RULES", "ArmResults", "Protection", "RunCost",
           "build_compare_report", "group_matrix", "has_groups", "is_compare_dir", "load_arms",
           "pair_of", "protection_of", "rank_correlation", "run_cost",
           "weight_matrix", "weight_series"]

REPORT_FILE = "compare.md"
FINAL_FRAC = 0.2
def is_compare_dir(root: Path) -> bool:
    """Whether ``root`` is a comparison directory (it holds ``compare.json``)."""
    return (Path(root) / COMPARE_FILE).is_file()


@dataclass
class ArmResults:
    """The finished runs of one arm and what the report computes of them."""

    name: str
    runs: list[Run]
    curve: agg.Curve
    auc: np.ndarray  # (runs, tasks): normalised AUC of the eval return over the whole run
    final: np.ndarray  # (runs, tasks): mean of the last 20% of evaluations
    repeats: list[Run] = dataclasses.field(default_factory=list)
    """Further runs of a seed already in ``runs`` (not in the statistics)."""

    @property
    def rule(self) -> str:
        return self.runs[0].config.get("sharing", "none")

    @property
    def n_seeds(self) -> int:
        return len(self.runs)

    @property
    def enough_seeds(self) -> bool:
        """Whether the arm has the seeds (:data:`MIN_SEEDS`) for intervals and verdicts."""
        return self.n_seeds >= MIN_SEEDS


def load_arms(source: Path | Sequence[Run], order: Sequence[str] = (),
              base: dict | None = None) -> tuple[dict[str, ArmResults], list[Run]]:
    """The finished runs of a comparison (its directory: the runs under ``runs/``; or a list of
    runs) grouped by arm (in ``order`` first, then as found), and the unfinished ones. With the
    comparison's stored ``base`` config, a ``none`` run with more updates than the base's is the
    matched baseline ``none-Mx`` (:func:`~otshare.experiments.comparison.arm_of`)."""
    runs = load_runs(Path(source) / RUNS_DIR) if isinstance(source, (str, Path)) else list(source)
    by_arm: dict[str, list[Run]] = {}
    for r in runs:
        if r.finished:
            by_arm.setdefault(arm_of(r.config, base).name, []).append(r)
    names = [a for a in order if a in by_arm] + [a for a in by_arm if a not in order]
    out = {}
    for name in names:
        group, repeats, seen = [], [], set()
        for r in sorted(by_arm[name], key=lambda r: (r.seed, str(r.path))):
            (repeats if r.seed in seen else group).append(r)
            seen.add(r.seed)
        curve = curve_of(group)
        if curve is None:
            continue
        out[name] = ArmResults(name, group, curve, per_run(curve),
                               per_run(curve, last_frac=FINAL_FRAC), repeats)
    return out, [r for r in runs if not r.finished]


# --------------------------------------------------------------------------- weights
def _without_band(curve: agg.Curve) -> agg.Curve:
    nan = np.full_like(curve.mean, np.nan)
    return dataclasses.replace(curve, low=nan, high=nan)


def _protection(doc: Doc, verdicts: Judgement, tasks: Sequence[str]) -> dict:
    """The protection table of :func:`~otshare.experiments.report.judge.judge`'s verdicts
    (every arm but the baselines, against the stronger baseline, with the gain over ``full``
    beside it); its numbers, or {} without a ``none`` arm."""
    baseline = verdicts.baseline
    names = [short_task(t, True) for t in tasks]
    rows, data = [], {}
    for name, p in verdicts.protection.items():
        shown = ("-" if p.tasks_shown_not_hurt is None
                 else f"{p.tasks_shown_not_hurt} of {len(tasks)}")
        gain = ("-" if p.gain_over_full is None
                else f"{_cell(p.gain_over_full)}: {p.gain_verdict}")
        rows.append([name] + [_cell(d) for d in p.per_task] + [p.verdict, shown, gain])
        data[name] = p.as_json()
    if rows:
        doc.table(["rule"] + [f"{i}: {n} - {baseline}" for i, n in enumerate(names)]
                  + ["protection", "tasks shown not hurt", "AUC - full's [95% CI]"], rows,
                  f"protection against {baseline} (the stronger of the baselines): "
                  f"{PROTECT_TEXT} (margin {MARGIN}); beside it the rule's mean AUC minus "
                  "full's, with the pairwise verdict")
    return data


def _to_best(doc: Doc, verdicts: Judgement) -> tuple[str | None, dict]:
    """The table of every arm's mean AUC minus the best arm's (the baselines are candidates
    for the best too); the best arm's name and those gaps (for JSON)."""
    if verdicts.best is None:
        return None, {}
    rows = [(name, _cell(gap)) for name, gap in verdicts.to_best.items()]
    doc.table(("rule", f"AUC - {verdicts.best}'s [95% CI]"), rows,
              f"gap to the best arm of this comparison ({verdicts.best}, the highest mean AUC, "
              "baselines included): how far each rule is from it; over several suites the worst "
              "such gap is a rule's verdict across suites (scripts/protection_summary.py)")
    return verdicts.best, {name: gap.__dict__ for name, gap in verdicts.to_best.items()}


# --------------------------------------------------------------------------- figures
def _plot_arms(doc: Doc, root: Path, arms: dict[str, ArmResults], tasks: Sequence[str],
               title: str, prefix: str = "") -> None:
    plt = pyplot()
    n = len(tasks)
    fig, axes = plt.subplots(1, 1 + n, figsize=(4.2 * (1 + n), 3.6), squeeze=False)
    plot_curves(axes[0][0], {a.name: a.curve if a.enough_seeds else _without_band(a.curve)
                              for a in arms.values()}, "mean over tasks")
    for t, ax in enumerate(axes[0][1:]):
        per_task = {}
        for a in arms.values():
            c = a.curve
            ci = [_ci(c.values[:, k, t], a.enough_seeds) for k in range(c.steps.size)]
            per_task[a.name] = agg.Curve(c.steps, np.array([x.estimate for x in ci]),
                                         np.array([x.low for x in ci]),
                                         np.array([x.high for x in ci]), c.values[..., t:t + 1],
                                         c.runs, (c.tasks[t],))
        plot_curves(ax, per_task, short_task(tasks[t], True))
    fig.suptitle(doc.cap(title), fontsize=10)
    save_figure(doc, fig, root, f"{prefix}learning_curves.png",
                "evaluation return: mean over tasks (left) and per task, mean over seeds with "
                f"95% stratified bootstrap CI (no band with fewer than {MIN_SEEDS} seeds)")


# --------------------------------------------------------------------------- the report
def _few_seeds_note(doc: Doc, arms: dict[str, ArmResults]) -> None:
    few = [a for a in arms.values() if not a.enough_seeds]
    if few:
        doc.add(f"Intervals and verdicts need at least {MIN_SEEDS} seeds per rule "
                "(docs/compare.md); " + ", ".join(f"{a.name} has {a.n_seeds}" for a in few)
                + ": its numbers are shown, its intervals and verdicts are not computed.", "")
    repeats = [r for a in arms.values() for r in a.repeats]
    if repeats:
        doc.add("Repeated seeds (the same rule, settings and seed as a run counted already; not "
                "counted again): " + ", ".join(r.name for r in repeats), "")


def compare_sections(doc: Doc, root: Path, plan: dict, arms: dict[str, ArmResults],
                     figure_prefix: str = "") -> dict:
    """Add the comparison's tables and figures to ``doc`` (figures named ``figure_prefix`` +
    ``learning_curves.png`` / ``weights.png``); return its numbers (for JSON)."""
    tasks = plan.get("tasks", [])
    from otshare.config import parse_groups

    group_ids = parse_groups(tuple(plan.get("groups", ())), tuple(tasks))
    data: dict = {"arms": {}, "min_seeds": MIN_SEEDS}
    if len(tasks) < MIN_TASKS:
        doc.add("One task: there is no other task to share with, so every rule trains it alone "
                "(as none); differences between the rules are differences between seeds.", "")
    _few_seeds_note(doc, arms)
    rows = []
    for a in arms.values():
        auc, fin = _ci(a.auc, a.enough_seeds), _ci(a.final, a.enough_seeds)
        auc_iqm = _ci(a.auc, a.enough_seeds, agg.iqm)
        costs = [run_cost(r) for r in a.runs]
        ups = [c.updates_per_s for c in costs]
        warm = [c.warmup_s for c in costs]
        walls = [c.run_s for c in costs]
        rows.append((a.name, _seeds_cell(a), _cell(auc), _cell(auc_iqm), _cell(fin),
                     fmt(nanmean(ups), 0), fmt(nanmean(warm), 1), fmt(nanmean(walls), 0)))
        data["arms"][a.name] = {"seeds": [r.seed for r in a.runs], "auc": auc.__dict__,
                                "auc_iqm": auc_iqm.__dict__,
                                "final": fin.__dict__, "auc_per_run": a.auc,
                                "final_per_run": a.final, "agent_updates_per_s": ups,
                                "warmup_s": warm, "wall_time_s": walls,
                                "repeats": [r.name for r in a.repeats]}
    doc.table(("rule", "seeds", "AUC (whole run)", "AUC, IQM", "final (last 20% of evals)",
               "agent-updates / s (steady)", "warm-up s (incl. compile)",
               "s per run (incl. start-up)"), rows,
              "the rules: evaluation return, mean over tasks and seeds [95% CI], and the "
              "interquartile mean of the per-run, per-task AUCs [95% CI] (rliable's IQM); cost: "
              "agent-updates per second of training after the first window with updates, "
              "training time up to the end of that window, and the whole run with its process's "
              "start-up (the last two depend on the runs a worker ran before; docs/compare.md)")
    _plot_arms(doc, root, arms, tasks, "learning curves", figure_prefix)
    per_task = []
    for a in arms.values():
        per_task.append([a.name] + [_cell(_ci(a.auc[:, t], a.enough_seeds))
                                    for t in range(a.auc.shape[1])])
    doc.table(["rule"] + [f"{i}: {short_task(t, True)}" for i, t in enumerate(tasks)], per_task,
              "AUC per task [95% CI over seeds]")
    aucs = {name: a.auc for name, a in arms.items()}
    verdicts = judge(aucs, [short_task(t, True) for t in tasks], sharing_updates_of(plan))
    pairs = [(pair, _cell(d), v) for pair, (d, v) in verdicts.pairs.items()]
    data["pairs"] = {pair: {"ci": d.__dict__, "verdict": v}
                     for pair, (d, v) in verdicts.pairs.items()}
    if pairs:
        doc.table(("pair", "AUC difference [95% CI]", "verdict"), pairs,
                  f"pairwise on the AUC: {COMPARE_VERDICT_TEXT} (margin {MARGIN}); not computed "
                  f"with fewer than {MIN_SEEDS} seeds of either rule; a sharing rule's gain "
                  "over none that as many own-data updates match is marked")
    improvement, data["improvement"] = improvement_rows(aucs)
    if improvement:
        doc.table(("pair", "probability of improvement [95% CI]"), improvement,
                  f"probability of improvement on the AUC: {IMPROVEMENT_TEXT}")
    if verdicts.alone:
        header, rows, caption = alone_table(verdicts.alone, verdicts.matched)
        doc.table(header, rows, caption)
        data["alone"] = {name: a.as_json() for name, a in verdicts.alone.items()}
    data["baseline"] = verdicts.baseline
    data["protection"] = _protection(doc, verdicts, tasks)
    data["best"], data["to_best"] = _to_best(doc, verdicts)
    data["profiles"] = plot_profiles(doc, root, aucs, figure_prefix)
    weights = plot_weights(doc, root, arms, tasks, group_ids, figure_prefix)
    if weights:
        wrows = []
        for name, w in weights.items():
            m = w["matrix"]
            off = m[~np.eye(len(tasks), dtype=bool)]
            corr = w["rank_correlation"]
            if corr is None or not np.isfinite(corr).any():
                corr_txt = "-"
            else:
                corr_txt = _cell(_ci(corr[np.isfinite(corr)], arms[name].enough_seeds))
            wrows.append((name, fmt(nanmean(off)), fmt(np.nanmin(off)), fmt(np.nanmax(off)),
                          corr_txt))
        doc.table(("rule", "mean weight", "min pair", "max pair",
                   "rank correlation with the groups [95% CI]"), wrows,
                  "sharing weights over training (off-diagonal pairs)")
        data["weights"] = weights
    return data


def _seeds_cell(a: ArmResults) -> str:
    """The arm's number of seeds, and which they are where they are not 0 .. n-1."""
    seeds = [r.seed for r in a.runs]
    return str(len(seeds)) if seeds == list(range(len(seeds))) else \
        f"{len(seeds)} ({', '.join(map(str, seeds))})"


def _title(plan: dict) -> str:
    what = f"suite {plan['suite']}" if plan.get("suite") else f"{len(plan.get('tasks', []))} tasks"
    return f"otshare compare: {what}"


def learner_summary(base: dict) -> str:
    """The report header's learner: the phrase a run's opening line gives it
    (:attr:`otshare.agents.registry.Learner.describe`), from the comparison's stored base
    configuration, so the report and the runs name a setting the same way (``thesis`` and
    ``sac-stable`` differ in n_step and the entropy bonus, ``minigrid-dqn`` and ``minigrid-al`` in
    the advantage-learning target). A base this version cannot read (a folder written by one
    whose settings have since been renamed) gives the learner's name alone.

    >>> learner_summary({"algo": "sac", "sac": {"n_step": 3, "entropy_backup": False,
    ...                                         "buffer_size": 10000, "learning_starts": 400}})
    'SAC (no entropy bonus in the target, n-step 3, buffer 10000, batch 256, 400 random steps first)'
    >>> learner_summary({"algo": "dqn", "dqn": {"n_step": 3, "advantage_learning": 0.9}})
    'DQN (double dueling, advantage learning 0.9, n-step 3, buffer 100000, batch 64, 1000 random steps first)'
    >>> learner_summary({"algo": "dqn", "dqn": {"no_such_setting": 1}})
    'dqn (settings not readable by this version)'
    """
    try:
        config = config_from_dict(base, "the comparison's base configuration")
    except ValueError:
        return f"{base.get('algo', 'sac')} (settings not readable by this version)"
    learner = learner_of(config)
    return learner.describe(learner.hyper(config))


def _command_lines(plan: dict) -> list[str]:
    """The header's commands: every invocation that trained into the folder, in order (one
    line where there was one), so the seeds and rules shown are those the commands asked for."""
    history = plan.get("command_history") or [{"command": plan.get("command", [])}]
    texts = list(dict.fromkeys(" ".join(h.get("command") or []) for h in history))
    if len(texts) == 1:
        return [f"- command: `{texts[0]}`"]
    return ["- commands, in the order they first ran:",
            *[f"  {k}. `{t}`" for k, t in enumerate(texts, 1)]]


def missing_runs(plan: dict, arms: dict[str, ArmResults], unfinished: Sequence[Run],
                 failed: Sequence[dict]) -> list[str]:
    """The planned runs (every arm x seed of the plan) that are neither finished nor reported
    as unfinished or failed: deleted, or never trained (e.g. a command stopped before them).

    >>> missing_runs({"arms": ["none"], "seeds": [0, 1]}, {}, [], [{"name": "none-s1"}])
    ['none-s0']
    """
    prefix = "quick-" if plan.get("quick") else ""
    present = {f"{prefix}{name}-s{r.seed}" for name, a in arms.items() for r in a.runs}
    present |= {r.name for r in unfinished} | {o["name"] for o in failed}
    return [f"{prefix}{arm}-s{seed}" for arm in plan.get("arms", [])
            for seed in plan.get("seeds", []) if f"{prefix}{arm}-s{seed}" not in present]


def build_compare_report(root: Path) -> Path:
    """Write ``compare.md`` and ``figures/`` of the comparison in ``root`` and its numbers into
    ``compare.json``; return the path of ``compare.md``."""
    root = Path(root)
    plan_path = root / COMPARE_FILE
    try:
        plan = json.loads(plan_path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise FileNotFoundError(f"{plan_path} cannot be read ({err}); is {root} the --out of "
                                "`otshare compare`?") from None
    if len(plan.get("tasks", [])) < MIN_TASKS:
        raise UserError(f"{plan_path} is a comparison of {len(plan.get('tasks', []))} task(s); "
                         "a comparison needs at least 2 tasks (otshare compare refuses fewer "
                         "now): report its runs one by one with otshare report RUN_DIR")
    arms, unfinished = load_arms(root, plan.get("arms", []), plan.get("base"))
    quick = bool(plan.get("quick"))
    doc = Doc(quick)
    doc.add(f"# {_title(plan)}" + (" (QUICK: reduced seeds and steps)" if quick else ""), "")
    base = plan.get("base", {})
    n = max(len(plan.get("tasks", [])), 1)
    wall = plan.get("wall_time_s")
    m = plan.get("machine", {})
    doc.add(f"- tasks: {', '.join(f'`{t}`' for t in plan.get('tasks', []))}",
            f"- groups: {', '.join(plan.get('groups') or []) or 'none declared'}",
            f"- rules: {', '.join(plan.get('arms', []))}; seeds: "
            f"{', '.join(map(str, plan.get('seeds', [])))}",
            f"- {base.get('total_steps')} environment steps in all "
            f"({int(base.get('total_steps', 0)) // n} per task); learner: "
            f"{learner_summary(base)}; share with "
            f"{base.get('share_with')}; {base.get('eval_episodes')} evaluation episodes every "
            f"{base.get('eval_every')} steps per task",
            f"- run {plan.get('first_started')} to {plan.get('finished')}, "
            f"{'-' if wall is None else f'{wall / 60:.1f} min'} (last invocation) on "
            f"{m.get('platform')}, {m.get('cpu_count')} CPUs, {plan.get('workers')} workers",
            *_command_lines(plan), "")
    failed = [o for o in plan.get("outcomes", []) if o.get("status") == "failed"]
    if failed:
        doc.add("**Failed runs** (not in the statistics):", "",
                *[f"- {o['name']}: {o.get('error')} (log: `{o['log']}`)" for o in failed], "")
    if unfinished:
        doc.add(f"{len(unfinished)} unfinished run(s) left out: "
                + ", ".join(r.name for r in unfinished), "")
    missing = missing_runs(plan, arms, unfinished, failed)
    if missing:
        doc.add(f"**Planned runs missing** ({len(missing)} of the plan's "
                f"{len(plan.get('arms', [])) * len(plan.get('seeds', []))}, not in the "
                "statistics; the same command trains them): " + ", ".join(missing), "")
    if not arms:
        doc.add("No finished runs yet.", "")
        data = {}
    else:
        data = compare_sections(doc, root, plan, arms)
    (root / REPORT_FILE).write_text("\n".join(doc.lines).rstrip() + "\n")
    plan["results"] = jsonable(data)
    write_record(plan_path, plan)
    return root / REPORT_FILE
