"""The thesis's experiments in the report: Table 4.1, Fig. 4.6 (left/right rooms), Figs. 4.8 / 4.9
(multi-colour rooms), and which runs belong to which experiment; Tables 4.3 / 4.4 and Fig. 4.4
(PPO in the corner rooms) are :mod:`.thesis_ppo`'s.

Each section puts the thesis's numbers and claims beside ours, with a verdict by
:mod:`otshare.experiments.report.verdicts`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from otshare.agents.registry import LEARNERS, get_learner
from otshare.config import config_json
from otshare.experiments import aggregate as agg
from otshare.experiments.comparison import OUTPUT_ONLY
from otshare.experiments.report.common import (
    FIG_DIR,
    N_BOOT,
    Doc,
    Run,
    curve_of,
    diff_ci,
    fmt,
    per_run,
    plot_curves,
    pyplot,
)
from otshare.experiments.report.verdicts import (
    MARGIN,
    SAME,
    VERDICT_TEXTS,
    Claim,
    combine,
    greater,
    holds,
    within,
)
from otshare.experiments.thesis_setup import (
    AGENT_COUNTS,
    LEFT_RIGHT_TASKS,
    THESIS_RULES,
    corner_of,
)
from otshare.sharing import RULES

# Thesis Table 4.3, seeds THESIS_PPO_SEEDS (456, 579, 702, 825, 948).
THESIS_TABLE_4_3: dict[str, tuple[float, ...]] = {
    "TopLeft": (0.967, 0.974, 0.964, 0.976, 0.964),
    "BottomRight": (0.957, 0.984, 0.008, 0.985, 0.930),
    "TopRight": (0.983, 0.962, 0.987, 0.955, 0.000),
}

METRICS_4_4 = ("WD", "SWD", "Sinkhorn 0.1", "Sinkhorn 1", "Sinkhorn 10")
# Thesis Table 4.4 as we read it: the printed table lost its row-group labels; the group holding
# the TopRight-TopRight zeros is TopRight's, the one holding BottomRight-BottomRight BottomRight's
# (the TopRight-BottomRight entries of both groups agree, 3.012). No TopLeft group survived.
THESIS_TABLE_4_4: dict[tuple[str, str], tuple[float, ...]] = {
    ("TopRight", "BottomRight"): (3.012, 1.650, math.nan, 3.577, 7.294),
    ("TopRight", "TopLeft"): (4.582, 2.301, math.nan, 4.943, 8.673),
    ("TopRight", "TopRight"): (0.000, 0.000, 0.000, 1.175, 6.233),
    ("BottomRight", "BottomRight"): (0.000, 0.000, 0.000, 1.265, 6.703),
    ("BottomRight", "TopLeft"): (3.897, 2.044, math.nan, 4.322, 8.474),
}
PAIRS_4_4 = (("TopLeft", "TopRight"), ("TopLeft", "BottomRight"), ("TopRight", "BottomRight"),
             ("TopLeft", "TopLeft"), ("TopRight", "TopRight"), ("BottomRight", "BottomRight"))


BUDGET_KEYS = ("total_steps", "eval_every", "eval_episodes")
"""A run's budget: what ``otshare reproduce`` sizes (full or quick) and a thesis experiment's
run may change; runs of two budgets are never pooled (the report keeps one per section)."""
_OUTPUT_KEYS = ("seed", "sharing") + OUTPUT_ONLY


def _thesis_config(name: str, n_tasks: int) -> dict | None:
    """The settings (``config.json`` as a dict) of a thesis experiment's runs, from its preset."""
    from otshare.experiments.presets import get_preset

    preset = {"ppo-corner": "corner-ppo", "left-right": "left-right"}.get(
        name, f"multicolor-{n_tasks}")
    try:
        return config_json(get_preset(preset))
    except ValueError:  # no preset of that many multi-colour agents
        return None


def has_thesis_settings(run: Run, name: str) -> bool:
    """Whether ``run`` has the settings of thesis experiment ``name``: its preset's, except the
    seed, the rule (one of the thesis's) and the budget (:data:`BUDGET_KEYS`); of the learners'
    and rules' options only those of the run's learner and rule count."""
    thesis = _thesis_config(name, len(run.tasks))
    if thesis is None:
        return False
    cfg = run.config
    rules = ("none",) if name == "ppo-corner" else THESIS_RULES
    if cfg.get("sharing", "none") not in rules:
        return False
    algo = thesis["algo"]
    skip = set(BUDGET_KEYS) | set(_OUTPUT_KEYS) | {"tasks"}
    skip |= {k for k in LEARNERS if k != algo}  # the other learners' options
    # the options of every rule but the run's own (a thesis run's rule keeps its thesis options)
    skip |= {e.options_field for e in RULES.values()
             if e.options_field and e.name != cfg.get("sharing")}
    return all(cfg.get(k, v) == v for k, v in thesis.items() if k not in skip)


def experiment_of(run: Run) -> str:
    """The thesis experiment a run belongs to (``ppo-corner``, ``left-right``, ``multicolor``), or
    ``other``: its tasks are the experiment's and its settings the thesis's
    (:func:`has_thesis_settings`); a run on the thesis's tasks with settings of its own is
    ``other`` (the report compares it with the runs like it, not with the thesis)."""
    from otshare.experiments.presets import multicolor_task_labels

    tasks = run.tasks
    alone = not get_learner(run.config.get("algo", "sac")).shares  # Sec. 4.1.2: PPO
    if alone and len(tasks) == 1 and corner_of(tasks[0]):
        name = "ppo-corner"
    elif tasks == LEFT_RIGHT_TASKS:
        name = "left-right"
    elif len(tasks) in AGENT_COUNTS and tasks == multicolor_task_labels(len(tasks)):
        name = "multicolor"
    else:
        return "other"
    return name if has_thesis_settings(run, name) else "other"


def not_run(runs: list[Run]) -> str:
    """What a section without results says: "not run", or which runs have no results yet."""
    if not runs:
        return "not run"
    return (f"no results yet: {len(runs)} run(s) of this experiment without a finished "
            "evaluation (" + ", ".join(r.name for r in runs) + ")")


def section_toy(doc: Doc, root: Path) -> None:
    doc.add("## Toy example (Sec. 4.1.1, Table 4.1)", "")
    path = root / "toy" / "table.json"
    if not path.is_file():
        doc.add("not run", "")
        return
    rows = json.loads(path.read_text())
    out = []
    for r in rows:
        for col, ours in r["ours"].items():
            thesis = r["thesis"][col]
            rel = r["relative_difference"][col]
            out.append((r["pair"], col, fmt(ours, 4), fmt(thesis, 4),
                        "n/a" if rel is None else f"{100 * rel:+.2f}%",
                        "yes" if r["converged"][col] else "NO"))
    doc.table(("pair", "metric", "ours", "thesis", "rel. diff", "converged"), out,
              "Table 4.1: OT distances between the toy agents (exact, no training; "
              "Manhattan cost; see docs/ot.md for the self-pair differences)", exact=True)
    wd = {r["pair"]: r["ours"]["WD"] for r in rows}
    doc.claims.append(Claim(
        "4.1.1", "WD(1,2) = 3.2 and WD(1,3) = 4 (agent 3 is further from agent 1)",
        "3.2, 4.0", f"{wd.get('1-2', math.nan):.3f}, {wd.get('1-3', math.nan):.3f}",
        holds(abs(wd.get("1-2", 0) - 3.2) < 1e-6 and abs(wd.get("1-3", 0) - 4) < 1e-6),
        "exact values (no randomness)"))
    doc.data["toy"] = rows


def abbreviation(s: str) -> str:
    return "".join(c for c in s if c.isupper())



def section_left_right(doc: Doc, root: Path, runs: list[Run]) -> None:
    doc.add("## Left and right rooms (Sec. 4.2.1, Figure 4.6)", "")
    groups = {s: [r for r in runs if r.config.get("sharing") == s and r.finished]
              for s in THESIS_RULES}
    curves = {s: c for s in THESIS_RULES if (c := curve_of(groups[s])) is not None}
    if not curves:
        doc.add(not_run(runs), "")
        return
    total = float(next(r for g in groups.values() for r in g).config["total_steps"])
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    plot_curves(ax, curves, doc.cap("Fig. 4.6: left/right rooms, mean and 95% CI"))
    fig.tight_layout()
    path = root / FIG_DIR / "fig4_6_left_right.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    seeds = {s: len(groups[s]) for s in THESIS_RULES}
    doc.figure(path, root, f"Figure 4.6: evaluation return (mean over both tasks and "
               f"{'/'.join(str(seeds[s]) for s in THESIS_RULES)} seeds of none/full/ot, 95% "
               f"stratified bootstrap CI), {int(total)} total environment steps")
    summary = []
    for s, c in curves.items():
        final = per_run(c, last_frac=1 / 3)
        area = per_run(c, total=total)
        summary.append((s, len(c.runs), agg.bootstrap_ci(final, agg.mean, N_BOOT).format(),
                        agg.bootstrap_ci(area, agg.mean, N_BOOT).format()))
    doc.table(("setup", "seeds", "final (last third of evals)", "AUC (whole run)"), summary,
              "Figure 4.6 in numbers: mean eval return [95% CI]")
    if "none" in curves:
        ci = agg.bootstrap_ci(per_run(curves["none"], last_frac=1 / 3), agg.mean, N_BOOT)
        doc.claims.append(Claim(
            "4.2.1 / Fig. 4.6", "no sharing plateaus at 0.5 (half of the runs fail)", "0.5",
            f"final {ci.format()}", within(ci, 0.35, 0.65),
            "within [0.35, 0.65], final = mean of the last third of evaluations: "
            + VERDICT_TEXTS["within"]))
    if {"ot", "none", "full"} <= set(curves):
        a = {s: per_run(curves[s], total=total) for s in THESIS_RULES}
        d1, d2 = diff_ci(a["ot"], a["none"]), diff_ci(a["ot"], a["full"])
        doc.claims.append(Claim(
            "4.2.1 / Fig. 4.6", "OT sharing performs better than both no sharing and full sharing",
            "higher curve", f"AUC ot-none {d1.format()}, ot-full {d2.format()}",
            combine([greater(d1), greater(d2)]),
            "both differences: " + VERDICT_TEXTS["greater"] + f" (margin {MARGIN})"))
        inst = {s: _instability(curves[s]) for s in THESIS_RULES}
        d3 = diff_ci(inst["full"], inst["ot"])
        d4 = diff_ci(inst["full"], inst["none"])
        doc.claims.append(Claim(
            "4.2.1 / Fig. 4.6", "full sharing is unstable", "unstable curve",
            f"mean |change| between evaluations full-ot {d3.format()}, full-none {d4.format()}",
            combine([greater(d3, 0.0), greater(d4, 0.0)]),
            "both differences, margin 0: " + VERDICT_TEXTS["greater"]))


def _instability(curve: agg.Curve) -> np.ndarray:
    v = np.moveaxis(curve.values, 1, -1)
    if v.shape[-1] < 2:
        return np.zeros(v.shape[:-1])
    return np.abs(np.diff(v, axis=-1)).mean(-1)


def section_multicolor(doc: Doc, root: Path, runs: list[Run]) -> None:
    doc.add("## Multi-colour rooms (Sec. 4.2.2, Figures 4.8 and 4.9)", "")
    ks = sorted({len(r.tasks) for r in runs if r.finished})
    if not ks:
        doc.add(not_run(runs), "")
        return
    curves: dict[int, dict[str, agg.Curve]] = {}
    totals = {}
    for k in ks:
        group = [r for r in runs if len(r.tasks) == k and r.finished]
        totals[k] = float(group[0].config["total_steps"])
        curves[k] = {s: c for s in THESIS_RULES if (c := curve_of(
            [r for r in group if r.config.get("sharing") == s])) is not None}
    plt = pyplot()
    fig, axes = plt.subplots(1, len(ks), figsize=(5 * len(ks), 3.8), squeeze=False)
    for ax, k in zip(axes[0], ks):
        plot_curves(ax, curves[k], f"{k} agents")
    fig.suptitle(doc.cap("Fig. 4.8: multi-colour rooms, mean and 95% CI"), fontsize=10)
    fig.tight_layout()
    path = root / FIG_DIR / "fig4_8_multicolor.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    doc.figure(path, root, "Figure 4.8: evaluation return, mean over tasks and seeds with 95% "
               "stratified bootstrap CI, per number of agents "
               f"({', '.join(f'{k}: {int(totals[k])}' for k in ks)} total environment steps)")
    rows, early_adv = [], {}
    for k in ks:
        for s, c in curves[k].items():
            early = per_run(c, until_frac=1 / 3, total=totals[k])
            final = per_run(c, last_frac=0.2)
            rows.append((k, s, len(c.runs), agg.bootstrap_ci(early, agg.mean, N_BOOT).format(),
                         agg.bootstrap_ci(final, agg.mean, N_BOOT).format(),
                         agg.bootstrap_ci(final, agg.iqm, N_BOOT).format()))
    doc.table(("agents", "setup", "seeds", "AUC first third", "final (last 20% of evals)",
               "final IQM"), rows, "Figure 4.8 in numbers: eval return [95% CI]")
    for k in ks:
        c = curves[k]
        if "none" not in c:
            continue
        none_early = per_run(c["none"], until_frac=1 / 3, total=totals[k])
        none_final = per_run(c["none"], last_frac=0.2)
        for s in ("ot", "full"):
            if s not in c:
                continue
            early = per_run(c[s], until_frac=1 / 3, total=totals[k])
            d = diff_ci(early, none_early)
            if s == "ot":
                early_adv[k] = (early, none_early)
            doc.claims.append(Claim(
                f"4.2.2 / Fig. 4.8 ({k} agents)",
                f"sharing ({s}) converges faster: higher return early in training",
                "apparent from the start (esp. few agents)",
                f"AUC over the first third, {s}-none {d.format()}", greater(d),
                VERDICT_TEXTS["greater"] + f" (margin {MARGIN})"))
        if "ot" in c:
            d = diff_ci(per_run(c["ot"], last_frac=0.2), none_final)
            doc.claims.append(Claim(
                f"4.2.2 / Fig. 4.8 ({k} agents)",
                "the gap diminishes and sharing and no sharing converge to the same performance",
                "same final performance",
                f"final ot-none {d.format()}", within(d, -SAME, SAME),
                f"within [-{SAME}, {SAME}], final = last 20% of evaluations: " + VERDICT_TEXTS["within"]))
    if len(early_adv) >= 2:
        lo_k, hi_k = min(early_adv), max(early_adv)

        def adv_gap(g):
            return (g[0].mean() - g[1].mean()) - (g[2].mean() - g[3].mean())

        ci = agg.bootstrap_groups([*early_adv[lo_k], *early_adv[hi_k]], adv_gap, N_BOOT)
        doc.claims.append(Claim(
            "4.2.2 / Fig. 4.8", "sharing is less effective when the number of agents increases",
            "smaller gain with more agents",
            f"early gain (ot-none AUC, first third) at {lo_k} minus at {hi_k} agents "
            f"{ci.format()}", greater(ci), VERDICT_TEXTS["greater"] + f" (margin {MARGIN})"))
    section_fig_4_9(doc, root, [r for r in runs if len(r.tasks) == 2 and r.finished
                                 and r.config.get("sharing") == "ot"])


def section_fig_4_9(doc: Doc, root: Path, runs: list[Run]) -> None:
    doc.add("### Figure 4.9: OT distance over training (two agents, ot sharing)", "")
    rows = {}
    for r in runs:
        rs = [{**x, "pair": f"{x['task']} <- {x['other']}"} for x in r.sharing]
        if rs:
            rows[r.name] = rs
    if not rows:
        doc.add("not run", "")
        return
    curve = agg.learning_curve(rows, y="d_share", task="pair", n_boot=N_BOOT)
    if curve.steps.size < 3:
        doc.add("not enough points (fewer than 3 logged windows)", "")
        return
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.8))
    ax.plot(curve.steps, curve.mean, color="tab:blue", label=f"D_share (n={len(curve.runs)})")
    ax.fill_between(curve.steps, curve.low, curve.high, alpha=0.25, color="tab:blue")
    ax.set_xlabel("total environment steps")
    ax.set_ylabel("sliced OT distance to the other task")
    ax.set_title(doc.cap("Fig. 4.9: OT distance, 2 agents"), fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = root / FIG_DIR / "fig4_9_ot_distance.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    doc.figure(path, root, "Figure 4.9: D_share (distance between an agent's batch and the other "
               "agent's batch, mean per logging window) over training, mean over both directions "
               "and seeds, 95% CI")
    v = np.moveaxis(curve.values, 1, -1)  # (runs, pairs, steps)
    thirds = np.array_split(np.arange(v.shape[-1]), 3)
    m = [v[..., t].mean(-1) for t in thirds]
    d1 = agg.bootstrap_groups([m[1] - m[0]], lambda g: g[0].mean(), N_BOOT)
    d2 = agg.bootstrap_groups([m[1] - m[2]], lambda g: g[0].mean(), N_BOOT)
    peak = float(curve.steps[int(np.argmax(curve.mean))])
    doc.claims.append(Claim(
        "4.2.2 / Fig. 4.9", "the OT distance peaks in the middle of training, then decreases "
        "and plateaus", "peak mid-training, lower at the end",
        f"middle third - first third {d1.format()}, middle - last third {d2.format()}; "
        f"curve maximum at step {peak:.0f}", combine([greater(d1, 0.0), greater(d2, 0.0)]),
        "both differences, margin 0: " + VERDICT_TEXTS["greater"]))
