"""Build ``report.md`` and its PNG figures from the results of a sweep (no training).

:func:`build_report` reads a sweep directory written by
:func:`otshare.experiments.reproduce.reproduce` (or any directory holding run directories: runs
are recognised from their ``config.json``), aggregates over seeds with 95% stratified bootstrap
CIs (:mod:`otshare.experiments.aggregate`), draws the figures, and puts each of the thesis's
numbers and claims beside ours with a verdict: **reproduced**, **not reproduced** or
**inconclusive**, by the rules written in ``docs/reproduce.md`` (and in :data:`RULES`).
Experiments without results are reported as "not run". Given a single run directory it writes a
short report of that run.
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from otshare.experiments import aggregate as agg

__all__ = [
    "RULES",
    "THESIS_TABLE_4_3",
    "THESIS_TABLE_4_4",
    "Claim",
    "build_report",
    "load_runs",
]

REPORT_FILE = "report.md"
FIG_DIR = "figures"
N_BOOT = 2000
MARGIN = 0.02
"""Advantage in return below which a difference counts as negligible (2% of the best reward)."""
SAME = 0.1
"""Half-width of the band of returns counted as "the same performance"."""

SETTINGS = ("TopLeft", "TopRight", "BottomRight")
SETUPS = ("none", "full", "ot")
SETUP_COLOURS = {"none": "tab:gray", "full": "tab:orange", "ot": "tab:blue"}

# Thesis Table 4.3, seeds 456, 579, 702, 825, 948.
THESIS_TABLE_4_3: dict[str, tuple[float, ...]] = {
    "TopLeft": (0.967, 0.974, 0.964, 0.976, 0.964),
    "BottomRight": (0.957, 0.984, 0.008, 0.985, 0.930),
    "TopRight": (0.983, 0.962, 0.987, 0.955, 0.000),
}
THESIS_SEEDS = (456, 579, 702, 825, 948)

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

RULES: dict[str, str] = {
    "greater": "claim A > B: d = A - B with its 95% CI; reproduced if CI low > 0; not reproduced "
               "if CI high < margin (no advantage beyond a negligible margin); else inconclusive",
    "within": "claim value in [lo, hi]: reproduced if the 95% CI lies inside [lo, hi]; not "
              "reproduced if it lies entirely outside; else inconclusive",
    "count": "claim 'some agents fail': reproduced if at least one agent's return is < 0.1; not "
             "reproduced if none fails among >= 15 agents; inconclusive if none fails among fewer",
    "order": "claim an ordering of point values: reproduced if our values have the same order, "
             "else not reproduced",
}


# --------------------------------------------------------------------------- loading results
@dataclass
class Run:
    """One run directory and what the report needs of it."""

    path: Path
    config: dict
    finished: bool
    metrics: list[dict] = field(default_factory=list)
    sharing: list[dict] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def seed(self) -> int:
        return int(self.config.get("seed", 0))

    @property
    def tasks(self) -> tuple[str, ...]:
        return tuple(self.config.get("tasks", ()))

    @property
    def experiment(self) -> str:
        tasks = self.tasks
        if self.config.get("algo") == "ppo" and len(tasks) == 1 and _corner(tasks[0]):
            return "ppo-corner"
        if tasks == ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0"):
            return "left-right"
        if tasks and all(t.startswith("OTShare/MultiColorRoom-v0") for t in tasks):
            return "multicolor"
        return "other"


def _corner(task: str) -> str | None:
    for name in SETTINGS:
        if task == f"OTShare/EmptyRoom-{name}-v0":
            return name
    return None


def _rows(path: Path) -> list[dict]:
    if not path.is_file() or path.stat().st_size == 0:
        return []
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _f(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def load_runs(root: Path) -> list[Run]:
    """Every run directory under ``root`` (any depth), sorted by path.

    A run counts as finished if it has ``done.json`` or its metrics reached the run's last step.
    """
    runs = []
    for cfg_path in sorted(Path(root).rglob("config.json")):
        d = cfg_path.parent
        try:
            config = json.loads(cfg_path.read_text())
        except json.JSONDecodeError:
            continue
        metrics = _rows(d / "metrics.csv")
        n = max(len(config.get("tasks", ())), 1)
        last_step = int(config.get("total_steps", 0)) // n
        reached = {r.get("task_index") for r in metrics if _f(r.get("agent_step")) >= last_step}
        finished = (d / "done.json").is_file() or (bool(metrics) and len(reached) >= n)
        runs.append(Run(d, config, finished, metrics, _rows(d / "sharing.csv")))
    return runs


# --------------------------------------------------------------------------- verdicts
@dataclass
class Claim:
    """A thesis claim, the thesis's evidence, our measurement and the verdict."""

    section: str
    claim: str
    thesis: str
    ours: str
    verdict: str
    rule: str


def _greater(ci: agg.CI, margin: float = MARGIN) -> str:
    if ci.low > 0:
        return "reproduced"
    if ci.high < margin:
        return "not reproduced"
    return "inconclusive"


def _within(ci: agg.CI, lo: float, hi: float) -> str:
    if lo <= ci.low and ci.high <= hi:
        return "reproduced"
    if ci.high < lo or ci.low > hi:
        return "not reproduced"
    return "inconclusive"


def _combine(verdicts: Sequence[str]) -> str:
    if all(v == "reproduced" for v in verdicts):
        return "reproduced"
    if any(v == "not reproduced" for v in verdicts):
        return "not reproduced"
    return "inconclusive"


# --------------------------------------------------------------------------- helpers
class _Doc:
    def __init__(self, quick: bool):
        self.quick = quick
        self.lines: list[str] = []
        self.claims: list[Claim] = []
        self.data: dict = {}

    def cap(self, text: str) -> str:
        return ("QUICK (reduced seeds and steps): " if self.quick else "") + text

    def add(self, *lines: str) -> None:
        self.lines.extend(lines)

    def table(self, header: Sequence[str], rows: Sequence[Sequence], caption: str) -> None:
        self.add(f"*{self.cap(caption)}*", "")
        self.add("| " + " | ".join(header) + " |", "|" + "---|" * len(header))
        for r in rows:
            self.add("| " + " | ".join(str(c) for c in r) + " |")
        self.add("")

    def figure(self, path: Path, root: Path, caption: str) -> None:
        rel = path.relative_to(root)
        self.add(f"![{self.cap(caption)}]({rel.as_posix()})", "", f"*{self.cap(caption)}*", "")


def _fmt(x: float, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "nan"
    return f"{x:.{digits}f}"


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _curve(runs: Sequence[Run], y: str = "eval_return") -> agg.Curve | None:
    rows = {r.name: r.metrics for r in runs if r.metrics}
    if not rows:
        return None
    curve = agg.learning_curve(rows, y=y, n_boot=N_BOOT)
    return curve if curve.steps.size else None


def _per_run(curve: agg.Curve, until_frac: float | None = None, last_frac: float | None = None,
             total: float | None = None) -> np.ndarray:
    """(runs, tasks) of the curve's normalised AUC up to a fraction of training, or of the mean
    over the last fraction of the evaluation points."""
    v = np.moveaxis(curve.values, 1, -1)  # (runs, tasks, steps)
    if last_frac is not None:
        k = max(1, int(round(last_frac * curve.steps.size)))
        return v[..., -k:].mean(-1)
    until = None if until_frac is None else until_frac * (total or curve.steps[-1])
    if until is not None and until < curve.steps[0]:
        until = curve.steps[0]
    return agg.auc(curve.steps, v, until)


def _diff(a: np.ndarray, b: np.ndarray) -> agg.CI:
    return agg.bootstrap_groups([a, b], lambda g: g[0].mean() - g[1].mean(), N_BOOT)


def _plot_curves(ax, curves: dict[str, agg.Curve], title: str, ylabel: str = "eval return"):
    for name, c in curves.items():
        colour = SETUP_COLOURS.get(name)
        ax.plot(c.steps, c.mean, label=f"{name} (n={len(c.runs)})", color=colour)
        ax.fill_between(c.steps, c.low, c.high, alpha=0.25, color=colour)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("total environment steps")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


# --------------------------------------------------------------------------- sections
def _section_toy(doc: _Doc, root: Path) -> None:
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
            out.append((r["pair"], col, _fmt(ours, 4), _fmt(thesis, 4),
                        "n/a" if rel is None else f"{100 * rel:+.2f}%",
                        "yes" if r["converged"][col] else "NO"))
    doc.table(("pair", "metric", "ours", "thesis", "rel. diff", "converged"), out,
              "Table 4.1: OT distances between the toy agents (exact, no training; "
              "Manhattan cost; see docs/ot.md for the self-pair differences)")
    wd = {r["pair"]: r["ours"]["WD"] for r in rows}
    doc.claims.append(Claim(
        "4.1.1", "WD(1,2) = 3.2 and WD(1,3) = 4 (agent 3 is further from agent 1)",
        "3.2, 4.0", f"{wd.get('1-2', math.nan):.3f}, {wd.get('1-3', math.nan):.3f}",
        "reproduced" if abs(wd.get("1-2", 0) - 3.2) < 1e-6 and abs(wd.get("1-3", 0) - 4) < 1e-6
        else "not reproduced", "exact values (no randomness)"))
    doc.data["toy"] = rows


def _visitation(path: Path):
    from otshare.envs.visitation import Visitation

    z = np.load(path, allow_pickle=False)
    colours = [str(c) for c in z["goal_colors"]] if "goal_colors" in z else []
    goals = tuple((int(x), int(y), colours[i] if i < len(colours) else "green")
                  for i, (x, y) in enumerate(z["goals"].reshape(-1, 2)))
    return Visitation(z["probs"], z["counts"], z["walls"].astype(bool), goals,
                      z["episode_returns"], z["episode_lengths"], bool(z["include_start"]))


def _distances(p: np.ndarray, q: np.ndarray, template, full: bool = True) -> dict[str, tuple]:
    import dataclasses

    from otshare.envs.visitation import to_points_weights
    from otshare.ot import sinkhorn, sliced_wasserstein, wasserstein

    x, a = to_points_weights(dataclasses.replace(template, probs=p / p.sum()))
    y, b = to_points_weights(dataclasses.replace(template, probs=q / q.sum()))
    out = {"WD": (wasserstein(x, y, a, b, metric="cityblock"), True)}
    if not full:
        return out
    out["SWD"] = (sliced_wasserstein(x, y, a, b, n_projections=20_000, seed=0), True)
    for reg in (0.1, 1, 10):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = sinkhorn(x, y, a, b, reg=reg, metric="cityblock", tol=1e-8)
        out[f"Sinkhorn {reg:g}"] = (res.value, bool(res.converged))
    return out


def _section_ppo(doc: _Doc, root: Path, runs: list[Run]) -> None:
    doc.add("## PPO agents in the corner rooms (Sec. 4.1.2: Table 4.3, Figure 4.4, Table 4.4)", "")
    by = {s: sorted((r for r in runs if _corner(r.tasks[0]) == s and r.finished),
                    key=lambda r: r.seed) for s in SETTINGS}
    if not any(by.values()):
        doc.add("not run", "")
        return
    seeds = sorted({r.seed for rs in by.values() for r in rs})
    steps = sorted({int(r.config.get("total_steps", 0)) for rs in by.values() for r in rs})
    doc.add(f"PPO (thesis Table 4.2), one run per room and seed, {', '.join(map(str, steps))} "
            "environment steps, evaluated on 100 episodes (sampled actions).", "")
    # Table 4.3
    ret = {s: {r.seed: _f(r.metrics[-1]["eval_return"]) for r in by[s] if r.metrics}
           for s in SETTINGS}
    rows = []
    for s in SETTINGS:
        rows.append([f"{s} (ours)"] + [_fmt(ret[s].get(sd, math.nan)) for sd in seeds]
                    + [_ci_str(list(ret[s].values()))])
        rows.append([f"{s} (thesis)"] + [
            _fmt(THESIS_TABLE_4_3[s][THESIS_SEEDS.index(sd)]) if sd in THESIS_SEEDS else "-"
            for sd in seeds] + [_ci_str(THESIS_TABLE_4_3[s])])
    doc.table(["setting"] + [f"seed {sd}" for sd in seeds] + ["mean [95% CI]"], rows,
              "Table 4.3: average reward over the evaluation episodes per agent and seed "
              "(the thesis's mean column is over all five of its seeds)")
    doc.data["table_4_3"] = ret
    ours_all = [v for s in SETTINGS for v in ret[s].values()]
    thesis_all = [v for s in SETTINGS for v in THESIS_TABLE_4_3[s]]
    if ours_all:
        common = min(len(ret[s]) for s in SETTINGS if ret[s]) if all(ret.values()) else 0
        if common:
            mat = np.array([[list(ret[s].values())[i] for s in SETTINGS] for i in range(common)])
        else:
            mat = np.array(ours_all)
        ci = agg.bootstrap_ci(mat, agg.iqm, N_BOOT)
        th = agg.bootstrap_ci(np.array(list(THESIS_TABLE_4_3.values())).T, agg.iqm, N_BOOT)
        doc.claims.append(Claim(
            "4.1.2 / Table 4.3", "the rooms are easy: reward approximately one across seeds",
            f"IQM {th.format()}", f"IQM {ci.format()} (n={mat.size})", _within(ci, 0.9, 1.0),
            "within [0.9, 1]: " + RULES["within"]))
        fails = sum(v < 0.1 for v in ours_all)
        n = len(ours_all)
        verdict = "reproduced" if fails else ("not reproduced" if n >= 15 else "inconclusive")
        doc.claims.append(Claim(
            "4.1.2 / Table 4.3", "in some seeds the agent fails to reach its goal (reward ~0)",
            f"{sum(v < 0.1 for v in thesis_all)} of {len(thesis_all)} agents",
            f"{fails} of {n} agents", verdict, RULES["count"]))
    # Figure 4.4
    vis = {s: [] for s in SETTINGS}
    for s in SETTINGS:
        for r in by[s]:
            p = r.path / "visitation_task0.npz"
            if p.is_file():
                vis[s].append((r.seed, _visitation(p)))
    if any(vis.values()):
        plt = _plt()
        from otshare.envs.visitation import draw_heatmap

        ncol = max(len(v) for v in vis.values()) + 1
        fig, axes = plt.subplots(3, ncol, figsize=(2.6 * ncol, 7.5), squeeze=False)
        for i, s in enumerate(SETTINGS):
            for j in range(ncol):
                axes[i][j].axis("off")
            for j, (sd, v) in enumerate(vis[s]):
                axes[i][j].axis("on")
                draw_heatmap(axes[i][j], v, f"{s} seed {sd}")
            if vis[s]:
                import dataclasses

                mean_probs = np.mean([v.probs for _, v in vis[s]], axis=0)
                axes[i][ncol - 1].axis("on")
                draw_heatmap(axes[i][ncol - 1], dataclasses.replace(vis[s][0][1], probs=mean_probs),
                             f"{s} seed average")
        fig.suptitle(doc.cap("Figure 4.4: state-visitation heatmaps (100 episodes per agent)"),
                     fontsize=10)
        fig.tight_layout()
        path = root / FIG_DIR / "fig4_4_heatmaps.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
        plt.close(fig)
        doc.figure(path, root, "Figure 4.4: state-visitation heatmaps per setting and seed, and "
                   "the seed average (sampled PPO policy, 100 episodes, start state not counted)")
    # Table 4.4
    if not all(vis.values()):
        doc.add("Table 4.4: not run (needs visitation rollouts of all three settings)", "")
        return
    template = vis[SETTINGS[0]][0][1]
    stacks = {s: np.stack([v.probs for _, v in vis[s]]) for s in SETTINGS}
    mean_p = {s: stacks[s].mean(0) for s in SETTINGS}
    table = {}
    for a, b in PAIRS_4_4:
        table[(a, b)] = _distances(mean_p[a], mean_p[b], template)
    rows = []
    for a, b in PAIRS_4_4:
        th = THESIS_TABLE_4_4.get((a, b)) or THESIS_TABLE_4_4.get((b, a))
        cells = []
        for i, m in enumerate(METRICS_4_4):
            v, conv = table[(a, b)][m]
            t = "-" if th is None else _fmt(th[i])
            cells.append(f"{_fmt(v)}{'' if conv else ' (not converged)'} / {t}")
        rows.append([f"{a} - {b}"] + cells)
    doc.table(["pair"] + [f"{m} ours / thesis" for m in METRICS_4_4], rows,
              "Table 4.4: OT distances between the seed-averaged state distributions, on cell "
              "coordinates with the Manhattan (cityblock) cost; SWD = SW_1 of the coordinates "
              "(20000 directions); Sinkhorn = <P, M>, K = exp(-M/reg), log domain, tol 1e-8")
    doc.data["table_4_4"] = {f"{a}-{b}": {m: v for m, (v, _) in d.items()}
                             for (a, b), d in table.items()}

    def wd_gap(groups):  # WD(TL, BR) - WD(TL, TR) of seed-averaged distributions
        tl, tr, br = (g[:, 0].mean(0) for g in groups)
        return (_distances(tl, br, template, False)["WD"][0]
                - _distances(tl, tr, template, False)["WD"][0])

    ci = agg.bootstrap_groups([stacks[s][:, None] for s in SETTINGS], wd_gap, 1000)
    th_gap = THESIS_TABLE_4_4[("BottomRight", "TopLeft")][0] - THESIS_TABLE_4_4[
        ("TopRight", "TopLeft")][0]
    doc.claims.append(Claim(
        "4.1.2 / Table 4.4", "expected: BottomRight is further from TopLeft than TopRight is "
        "(WD(TL,BR) - WD(TL,TR) > 0)",
        f"{th_gap:+.3f} (the printed table does not show it)", f"{ci.format()}",
        _greater(ci, 0.0), "margin 0: " + RULES["greater"]))
    thesis_order = sorted([("TopLeft", "TopRight"), ("TopLeft", "BottomRight"),
                           ("TopRight", "BottomRight")],
                          key=lambda p: -(THESIS_TABLE_4_4.get(p) or THESIS_TABLE_4_4[p[::-1]])[0])
    our_order = sorted(thesis_order, key=lambda p: -table[p]["WD"][0])

    def fmt(order):
        return " > ".join(f"{_abbr(a)}-{_abbr(b)}" for a, b in order)

    doc.claims.append(Claim(
        "4.1.2 / Table 4.4", "ordering of the WD between the settings",
        fmt(thesis_order), fmt(our_order), "reproduced" if our_order == thesis_order
        else "not reproduced", RULES["order"]))
    self_ok = all(table[(s, s)]["Sinkhorn 0.1"][0] < table[(s, s)]["Sinkhorn 1"][0]
                  < table[(s, s)]["Sinkhorn 10"][0] for s in SETTINGS)
    doc.claims.append(Claim(
        "4.1.2 / Table 4.4", "Sinkhorn self-distance grows with lambda (no coincidence axiom)",
        "TR-TR 0 / 1.175 / 6.233, BR-BR 0 / 1.265 / 6.703",
        ", ".join(f"{_abbr(s)}: " + " / ".join(_fmt(table[(s, s)][f'Sinkhorn {g}'][0])
                                               for g in ('0.1', '1', '10')) for s in SETTINGS),
        "reproduced" if self_ok else "not reproduced", RULES["order"]))
    finite = all(math.isfinite(table[p]["Sinkhorn 0.1"][0]) for p in PAIRS_4_4)
    doc.claims.append(Claim(
        "4.1.2 / Table 4.4", "Sinkhorn at lambda = 0.1 is numerically unstable (NaN) for "
        "distinct settings", "nan for every distinct pair",
        "finite for every pair" if finite else "nan in some pair",
        "not reproduced" if finite else "reproduced",
        "our Sinkhorn iterates in the log domain (docs/ot.md), so the instability is removed by "
        "design; values at 0.1 are close to WD as theory predicts"))


def _abbr(s: str) -> str:
    return "".join(c for c in s if c.isupper())


def _ci_str(values) -> str:
    values = [v for v in values if not math.isnan(v)]
    if not values:
        return "-"
    return agg.bootstrap_ci(np.array(values), agg.mean, N_BOOT).format()


def _section_left_right(doc: _Doc, root: Path, runs: list[Run]) -> None:
    doc.add("## Left and right rooms (Sec. 4.2.1, Figure 4.6)", "")
    groups = {s: [r for r in runs if r.config.get("sharing") == s and r.finished] for s in SETUPS}
    curves = {s: c for s in SETUPS if (c := _curve(groups[s])) is not None}
    if not curves:
        doc.add("not run", "")
        return
    total = float(next(r for g in groups.values() for r in g).config["total_steps"])
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    _plot_curves(ax, curves, doc.cap("Fig. 4.6: left/right rooms, mean and 95% CI"))
    fig.tight_layout()
    path = root / FIG_DIR / "fig4_6_left_right.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    seeds = {s: len(groups[s]) for s in SETUPS}
    doc.figure(path, root, f"Figure 4.6: evaluation return (mean over both tasks and "
               f"{'/'.join(str(seeds[s]) for s in SETUPS)} seeds of none/full/ot, 95% stratified "
               f"bootstrap CI), {int(total)} total environment steps")
    summary = []
    for s, c in curves.items():
        final = _per_run(c, last_frac=1 / 3)
        area = _per_run(c, total=total)
        summary.append((s, len(c.runs), agg.bootstrap_ci(final, agg.mean, N_BOOT).format(),
                        agg.bootstrap_ci(area, agg.mean, N_BOOT).format()))
    doc.table(("setup", "seeds", "final (last third of evals)", "AUC (whole run)"), summary,
              "Figure 4.6 in numbers: mean eval return [95% CI]")
    if "none" in curves:
        ci = agg.bootstrap_ci(_per_run(curves["none"], last_frac=1 / 3), agg.mean, N_BOOT)
        doc.claims.append(Claim(
            "4.2.1 / Fig. 4.6", "no sharing plateaus at 0.5 (half of the runs fail)", "0.5",
            f"final {ci.format()}", _within(ci, 0.35, 0.65),
            "within [0.35, 0.65], final = mean of the last third of evaluations: "
            + RULES["within"]))
    if {"ot", "none", "full"} <= set(curves):
        a = {s: _per_run(curves[s], total=total) for s in SETUPS}
        d1, d2 = _diff(a["ot"], a["none"]), _diff(a["ot"], a["full"])
        doc.claims.append(Claim(
            "4.2.1 / Fig. 4.6", "OT sharing performs better than both no sharing and full sharing",
            "higher curve", f"AUC ot-none {d1.format()}, ot-full {d2.format()}",
            _combine([_greater(d1), _greater(d2)]),
            "both differences: " + RULES["greater"] + f" (margin {MARGIN})"))
        inst = {s: _instability(curves[s]) for s in SETUPS}
        d3 = _diff(inst["full"], inst["ot"])
        d4 = _diff(inst["full"], inst["none"])
        doc.claims.append(Claim(
            "4.2.1 / Fig. 4.6", "full sharing is unstable", "unstable curve",
            f"mean |change| between evaluations full-ot {d3.format()}, full-none {d4.format()}",
            _combine([_greater(d3, 0.0), _greater(d4, 0.0)]),
            "both differences, margin 0: " + RULES["greater"]))


def _instability(curve: agg.Curve) -> np.ndarray:
    v = np.moveaxis(curve.values, 1, -1)
    if v.shape[-1] < 2:
        return np.zeros(v.shape[:-1])
    return np.abs(np.diff(v, axis=-1)).mean(-1)


def _section_multicolor(doc: _Doc, root: Path, runs: list[Run]) -> None:
    doc.add("## Multi-colour rooms (Sec. 4.2.2, Figures 4.8 and 4.9)", "")
    ks = sorted({len(r.tasks) for r in runs if r.finished})
    if not ks:
        doc.add("not run", "")
        return
    curves: dict[int, dict[str, agg.Curve]] = {}
    totals = {}
    for k in ks:
        group = [r for r in runs if len(r.tasks) == k and r.finished]
        totals[k] = float(group[0].config["total_steps"])
        curves[k] = {s: c for s in SETUPS if (c := _curve(
            [r for r in group if r.config.get("sharing") == s])) is not None}
    plt = _plt()
    fig, axes = plt.subplots(1, len(ks), figsize=(5 * len(ks), 3.8), squeeze=False)
    for ax, k in zip(axes[0], ks):
        _plot_curves(ax, curves[k], f"{k} agents")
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
            early = _per_run(c, until_frac=1 / 3, total=totals[k])
            final = _per_run(c, last_frac=0.2)
            rows.append((k, s, len(c.runs), agg.bootstrap_ci(early, agg.mean, N_BOOT).format(),
                         agg.bootstrap_ci(final, agg.mean, N_BOOT).format(),
                         agg.bootstrap_ci(final, agg.iqm, N_BOOT).format()))
    doc.table(("agents", "setup", "seeds", "AUC first third", "final (last 20% of evals)",
               "final IQM"), rows, "Figure 4.8 in numbers: eval return [95% CI]")
    for k in ks:
        c = curves[k]
        if "none" not in c:
            continue
        none_early = _per_run(c["none"], until_frac=1 / 3, total=totals[k])
        none_final = _per_run(c["none"], last_frac=0.2)
        for s in ("ot", "full"):
            if s not in c:
                continue
            early = _per_run(c[s], until_frac=1 / 3, total=totals[k])
            d = _diff(early, none_early)
            if s == "ot":
                early_adv[k] = (early, none_early)
            doc.claims.append(Claim(
                f"4.2.2 / Fig. 4.8 ({k} agents)",
                f"sharing ({s}) converges faster: higher return early in training",
                "apparent from the start (esp. few agents)",
                f"AUC over the first third, {s}-none {d.format()}", _greater(d),
                RULES["greater"] + f" (margin {MARGIN})"))
        if "ot" in c:
            d = _diff(_per_run(c["ot"], last_frac=0.2), none_final)
            doc.claims.append(Claim(
                f"4.2.2 / Fig. 4.8 ({k} agents)",
                "the gap diminishes and sharing and no sharing converge to the same performance",
                "same final performance",
                f"final ot-none {d.format()}", _within(d, -SAME, SAME),
                f"within [-{SAME}, {SAME}], final = last 20% of evaluations: " + RULES["within"]))
    if len(early_adv) >= 2:
        lo_k, hi_k = min(early_adv), max(early_adv)

        def adv_gap(g):
            return (g[0].mean() - g[1].mean()) - (g[2].mean() - g[3].mean())

        ci = agg.bootstrap_groups([*early_adv[lo_k], *early_adv[hi_k]], adv_gap, N_BOOT)
        doc.claims.append(Claim(
            "4.2.2 / Fig. 4.8", "sharing is less effective when the number of agents increases",
            "smaller gain with more agents",
            f"early gain (ot-none AUC, first third) at {lo_k} minus at {hi_k} agents "
            f"{ci.format()}", _greater(ci), RULES["greater"] + f" (margin {MARGIN})"))
    _section_fig_4_9(doc, root, [r for r in runs if len(r.tasks) == 2 and r.finished
                                 and r.config.get("sharing") == "ot"])


def _section_fig_4_9(doc: _Doc, root: Path, runs: list[Run]) -> None:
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
    plt = _plt()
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
        f"curve maximum at step {peak:.0f}", _combine([_greater(d1, 0.0), _greater(d2, 0.0)]),
        "both differences, margin 0: " + RULES["greater"]))


def _section_other(doc: _Doc, runs: list[Run]) -> None:
    if runs:
        doc.add("## Other runs", "", "Not part of a thesis experiment (not aggregated): "
                + ", ".join(r.name for r in runs), "")


def _single_run(doc: _Doc, root: Path, run: Run) -> None:
    doc.add(f"## Run {run.name}", "", f"tasks: {', '.join(run.tasks)}; sharing "
            f"{run.config.get('sharing')}; seed {run.seed}; finished: {run.finished}", "")
    if not run.metrics:
        doc.add("no metrics yet", "")
        return
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    for t in run.tasks:
        pts = [(_f(r["total_step"]), _f(r["eval_return"])) for r in run.metrics if r["task"] == t]
        if pts:
            ax.plot(*zip(*pts), marker=".", label=t)
    ax.set_xlabel("total environment steps")
    ax.set_ylabel("eval return")
    ax.legend(fontsize=6)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = root / FIG_DIR / "learning_curve.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    doc.figure(path, root, "evaluation return per task")
    last = {r["task"]: r for r in run.metrics}
    doc.table(("task", "last step", "eval return", "success"),
              [(t, r["total_step"], _fmt(_f(r["eval_return"])), _fmt(_f(r["eval_success"])))
               for t, r in last.items()], "last evaluation")


# --------------------------------------------------------------------------- entry point
def build_report(sweep_dir: Path) -> Path:
    """Write ``report.md`` and ``figures/*.png`` into ``sweep_dir`` from its results; return the
    path of ``report.md``.

    ``sweep_dir`` is a directory written by ``reproduce`` (or any directory holding run
    directories), or a single run directory. Raises ``FileNotFoundError`` if it does not exist or
    holds no results.
    """
    root = Path(sweep_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"{root} does not exist or is not a directory")
    sweep = {}
    if (root / "sweep.json").is_file():
        sweep = json.loads((root / "sweep.json").read_text())
    runs = load_runs(root)
    if not runs and not (root / "toy" / "table.json").is_file():
        raise FileNotFoundError(
            f"{root} holds no results (no run directory with config.json, no toy/table.json); "
            "give the --out of `otshare reproduce` or of `otshare train`"
        )
    quick = bool(sweep.get("quick")) or any(r.name.startswith("quick-") for r in runs)
    doc = _Doc(quick)
    title = "otshare: reproduction of the thesis experiments"
    doc.add(f"# {title}" + (" (QUICK: reduced seeds and steps, not the thesis settings)"
                            if quick else ""), "")
    if sweep:
        m = sweep.get("machine", {})
        wall = sweep.get("wall_time_s")
        doc.add(f"- date: first started {sweep.get('first_started', sweep.get('started'))}, "
                f"last run {sweep.get('started')} to {sweep.get('finished')}",
                f"- machine: {m.get('platform')}, {m.get('processor')}, "
                f"{m.get('cpu_count')} CPUs, Python {m.get('python')}",
                f"- command: `{' '.join(sweep.get('command', []))}`",
                f"- backend: {sweep.get('backend')}, workers: {sweep.get('workers')}",
                f"- wall time: {'-' if wall is None else f'{wall / 60:.1f} min'} (last "
                f"invocation), {sweep.get('total_wall_time_s', wall or 0) / 60:.1f} min over "
                f"{sweep.get('invocations', 1)} invocation(s)"
                + (f" and {sweep['interrupted_invocations']} interrupted one(s), whose time is "
                   "not counted" if sweep.get("interrupted_invocations") else "")
                + "; finished runs are skipped", "")
        failed = [o for o in sweep.get("outcomes", []) if o.get("status") == "failed"]
        if failed:
            doc.add("**Failed runs** (not in the statistics):", "")
            doc.add(*[f"- {o['name']}: {o.get('error')} (log: `{o['log']}`)" for o in failed])
            doc.add("")
    if quick:
        doc.add("> QUICK reproduction: fewer seeds and far fewer environment steps than the "
                "thesis; the verdicts below judge the quick runs, not the thesis settings.", "")
    unfinished = [r for r in runs if not r.finished]
    if unfinished:
        doc.add(f"{len(unfinished)} unfinished run(s) left out: "
                + ", ".join(r.name for r in unfinished), "")
    single = (root / "config.json").is_file()
    if single:
        _single_run(doc, root, runs[0] if runs[0].path == root else load_runs(root)[0])
    else:
        by_exp = {}
        for r in runs:
            by_exp.setdefault(r.experiment, []).append(r)
        _section_toy(doc, root)
        _section_ppo(doc, root, by_exp.get("ppo-corner", []))
        _section_left_right(doc, root, by_exp.get("left-right", []))
        _section_multicolor(doc, root, by_exp.get("multicolor", []))
        _section_other(doc, by_exp.get("other", []))
    body = doc.lines
    doc.lines = []
    if doc.claims:
        counts = {v: sum(c.verdict == v for c in doc.claims)
                  for v in ("reproduced", "not reproduced", "inconclusive")}
        doc.add("## Claims and verdicts", "",
                ", ".join(f"{n} {v}" for v, n in counts.items()) + ". Rules: "
                "docs/reproduce.md (95% stratified bootstrap CIs over seeds, "
                f"{N_BOOT} resamples).", "")
        doc.table(("section", "thesis claim", "thesis", "ours", "verdict", "rule"),
                  [(c.section, c.claim, c.thesis, c.ours, f"**{c.verdict}**", c.rule)
                   for c in doc.claims], "claims of the thesis beside our measurements")
    lines = body[:_header_end(body)] + doc.lines + body[_header_end(body):]
    path = root / REPORT_FILE
    path.write_text("\n".join(lines).rstrip() + "\n")
    (root / "report.json").write_text(json.dumps({
        "quick": quick,
        "claims": [c.__dict__ for c in doc.claims],
        "data": _jsonable(doc.data),
    }, indent=2) + "\n")
    return path


def _header_end(lines: list[str]) -> int:
    for i, line in enumerate(lines):
        if line.startswith("## "):
            return i
    return len(lines)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if math.isnan(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    return x
