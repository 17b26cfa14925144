"""The thesis's PPO experiment in the report (Sec. 4.1.2, Tables 4.3 and 4.4): each corner room's
agent alone, its returns, and the OT distances between the agents' state-visitation
distributions."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from otshare.experiments import aggregate as agg
from otshare.experiments.report.common import (
    FIG_DIR,
    N_BOOT,
    Doc,
    Run,
    ci_text,
    fmt,
    pyplot,
    to_float,
)
from otshare.experiments.report.thesis import (
    METRICS_4_4,
    PAIRS_4_4,
    THESIS_TABLE_4_3,
    THESIS_TABLE_4_4,
    abbreviation,
    not_run,
)
from otshare.experiments.report.verdicts import (
    VERDICT_TEXTS,
    Claim,
    count_some,
    greater,
    holds,
    same_order,
    within,
)
from otshare.experiments.thesis_setup import CORNERS, THESIS_PPO_SEEDS, corner_of

__all__ = ["section_ppo"]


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


def section_ppo(doc: Doc, root: Path, runs: list[Run]) -> None:
    doc.add("## PPO agents in the corner rooms (Sec. 4.1.2: Table 4.3, Figure 4.4, Table 4.4)", "")
    by = {s: sorted((r for r in runs if corner_of(r.tasks[0]) == s and r.finished),
                    key=lambda r: r.seed) for s in CORNERS}
    if not any(by.values()):
        doc.add(not_run(runs), "")
        return
    seeds = sorted({r.seed for rs in by.values() for r in rs})
    steps = sorted({int(r.config.get("total_steps", 0)) for rs in by.values() for r in rs})
    doc.add(f"PPO (thesis Table 4.2), one run per room and seed, {', '.join(map(str, steps))} "
            "environment steps, evaluated on 100 episodes (sampled actions).", "")
    # Table 4.3
    ret = {s: {r.seed: to_float(r.metrics[-1]["eval_return"]) for r in by[s] if r.metrics}
           for s in CORNERS}
    rows = []
    for s in CORNERS:
        rows.append([f"{s} (ours)"] + [fmt(ret[s].get(sd, math.nan)) for sd in seeds]
                    + [ci_text(list(ret[s].values()))])
        rows.append([f"{s} (thesis)"] + [
            fmt(THESIS_TABLE_4_3[s][THESIS_PPO_SEEDS.index(sd)]) if sd in THESIS_PPO_SEEDS else "-"
            for sd in seeds] + [ci_text(THESIS_TABLE_4_3[s])])
    doc.table(["setting"] + [f"seed {sd}" for sd in seeds] + ["mean [95% CI]"], rows,
              "Table 4.3: average reward over the evaluation episodes per agent and seed "
              "(the thesis's mean column is over all five of its seeds)")
    doc.data["table_4_3"] = ret
    ours_all = [v for s in CORNERS for v in ret[s].values()]
    thesis_all = [v for s in CORNERS for v in THESIS_TABLE_4_3[s]]
    if ours_all:
        common = min(len(ret[s]) for s in CORNERS if ret[s]) if all(ret.values()) else 0
        if common:
            mat = np.array([[list(ret[s].values())[i] for s in CORNERS] for i in range(common)])
        else:
            mat = np.array(ours_all)
        ci = agg.bootstrap_ci(mat, agg.iqm, N_BOOT)
        th = agg.bootstrap_ci(np.array(list(THESIS_TABLE_4_3.values())).T, agg.iqm, N_BOOT)
        doc.claims.append(Claim(
            "4.1.2 / Table 4.3", "the rooms are easy: reward approximately one across seeds",
            f"IQM {th.format()}", f"IQM {ci.format()} (n={mat.size})", within(ci, 0.9, 1.0),
            "within [0.9, 1]: " + VERDICT_TEXTS["within"]))
        fails = sum(v < 0.1 for v in ours_all)
        n = len(ours_all)
        verdict = count_some(fails, n)
        doc.claims.append(Claim(
            "4.1.2 / Table 4.3", "in some seeds the agent fails to reach its goal (reward ~0)",
            f"{sum(v < 0.1 for v in thesis_all)} of {len(thesis_all)} agents",
            f"{fails} of {n} agents", verdict, VERDICT_TEXTS["count"]))
    # Figure 4.4
    vis = {s: [] for s in CORNERS}
    for s in CORNERS:
        for r in by[s]:
            p = r.path / "visitation_task0.npz"
            if p.is_file():
                vis[s].append((r.seed, _visitation(p)))
    if any(vis.values()):
        plt = pyplot()
        from otshare.envs.visitation import draw_heatmap

        ncol = max(len(v) for v in vis.values()) + 1
        fig, axes = plt.subplots(3, ncol, figsize=(2.6 * ncol, 7.5), squeeze=False)
        for i, s in enumerate(CORNERS):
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
    template = vis[CORNERS[0]][0][1]
    stacks = {s: np.stack([v.probs for _, v in vis[s]]) for s in CORNERS}
    mean_p = {s: stacks[s].mean(0) for s in CORNERS}
    table = {}
    for a, b in PAIRS_4_4:
        table[(a, b)] = _distances(mean_p[a], mean_p[b], template)
    rows = []
    for a, b in PAIRS_4_4:
        th = THESIS_TABLE_4_4.get((a, b)) or THESIS_TABLE_4_4.get((b, a))
        cells = []
        for i, m in enumerate(METRICS_4_4):
            v, conv = table[(a, b)][m]
            t = "-" if th is None else fmt(th[i])
            cells.append(f"{fmt(v)}{'' if conv else ' (not converged)'} / {t}")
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

    ci = agg.bootstrap_groups([stacks[s][:, None] for s in CORNERS], wd_gap, 1000)
    th_gap = THESIS_TABLE_4_4[("BottomRight", "TopLeft")][0] - THESIS_TABLE_4_4[
        ("TopRight", "TopLeft")][0]
    doc.claims.append(Claim(
        "4.1.2 / Table 4.4", "expected: BottomRight is further from TopLeft than TopRight is "
        "(WD(TL,BR) - WD(TL,TR) > 0)",
        f"{th_gap:+.3f} (the printed table does not show it)", f"{ci.format()}",
        greater(ci, 0.0), "margin 0: " + VERDICT_TEXTS["greater"]))
    thesis_order = sorted([("TopLeft", "TopRight"), ("TopLeft", "BottomRight"),
                           ("TopRight", "BottomRight")],
                          key=lambda p: -(THESIS_TABLE_4_4.get(p) or THESIS_TABLE_4_4[p[::-1]])[0])
    our_order = sorted(thesis_order, key=lambda p: -table[p]["WD"][0])

    def order_text(order):
        return " > ".join(f"{abbreviation(a)}-{abbreviation(b)}" for a, b in order)

    doc.claims.append(Claim(
        "4.1.2 / Table 4.4", "ordering of the WD between the settings",
        order_text(thesis_order), order_text(our_order), same_order(our_order, thesis_order), VERDICT_TEXTS["order"]))
    self_ok = all(table[(s, s)]["Sinkhorn 0.1"][0] < table[(s, s)]["Sinkhorn 1"][0]
                  < table[(s, s)]["Sinkhorn 10"][0] for s in CORNERS)
    doc.claims.append(Claim(
        "4.1.2 / Table 4.4", "Sinkhorn self-distance grows with lambda (no coincidence axiom)",
        "TR-TR 0 / 1.175 / 6.233, BR-BR 0 / 1.265 / 6.703",
        ", ".join(f"{abbreviation(s)}: " + " / ".join(fmt(table[(s, s)][f'Sinkhorn {g}'][0])
                                               for g in ('0.1', '1', '10')) for s in CORNERS),
        holds(self_ok), VERDICT_TEXTS["order"]))
    finite = all(math.isfinite(table[p]["Sinkhorn 0.1"][0]) for p in PAIRS_4_4)
    doc.claims.append(Claim(
        "4.1.2 / Table 4.4", "Sinkhorn at lambda = 0.1 is numerically unstable (NaN) for "
        "distinct settings", "nan for every distinct pair",
        "finite for every pair" if finite else "nan in some pair",
        holds(not finite),
        "our Sinkhorn iterates in the log domain (docs/ot.md), so the instability is removed by "
        "design; values at 0.1 are close to WD as theory predicts"))
