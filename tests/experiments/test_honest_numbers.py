"""Issue 19: the numbers of a comparison and of a folder of runs say what they measure.

On hand-made run folders (no training): intervals and verdicts need enough seeds; the cost
columns measure the rule, not the order the runs ran in; a report never pools two budgets, never
counts a seed twice and files only runs of the thesis's settings under the thesis's figures; a
user's comparison never says "reproduced"; one task and the weights figure's labels.
"""

import csv
import json

import matplotlib.pyplot as plt
import numpy as np
import pytest

from otshare.agents.sac import SACConfig
from otshare.config import TrainConfig, config_to_dict
from otshare.experiments.report import build_report
from otshare.experiments.report.common import Run
from otshare.experiments.report.compare import build_compare_report, run_cost
from otshare.experiments.report.verdicts import MIN_SEEDS

TASKS = ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0")
USER_SAC = SACConfig(learning_starts=10, batch_size=16, buffer_size=200)  # not the thesis's


def fake_run(d, rule, seed, *, tasks=TASKS, agent_steps=(20, 40, 60, 80, 100), level=0.0,
             wall=None, total_steps=None, sac=USER_SAC, share_updates=5, done=True):
    """A finished run folder: ``eval_return = level + 0.01 * k + 0.001 * seed`` at window k,
    cumulative training time ``wall`` (default 1 s per window), ``share_updates`` share updates
    per pair and window (rules other than none)."""
    n = len(tasks)
    d.mkdir(parents=True)
    total = total_steps or agent_steps[-1] * n
    cfg = TrainConfig(tasks=tasks, sharing=rule, seed=seed, total_steps=total, eval_every=20,
                      eval_episodes=1, sac=sac)
    (d / "config.json").write_text(json.dumps(config_to_dict(cfg)))
    wall = wall or [float(k + 1) for k in range(len(agent_steps))]
    with (d / "metrics.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, ["task", "task_index", "agent_step", "total_step", "eval_return",
                                "wall_time_s"])
        w.writeheader()
        for k, s in enumerate(agent_steps):
            for i, t in enumerate(tasks):
                w.writerow({"task": t, "task_index": i, "agent_step": s, "total_step": s * n,
                            "eval_return": level + 0.01 * k + 0.001 * seed,
                            "wall_time_s": wall[k]})
    with (d / "sharing.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, ["total_step", "agent_step", "task", "other", "share_weight",
                                "d_self", "d_share", "updates"])
        w.writeheader()
        if rule != "none":
            for s in agent_steps:
                for i in range(n):
                    for j in range(n):
                        if i != j:
                            w.writerow({"total_step": s * n, "agent_step": s, "task": tasks[i],
                                        "other": tasks[j], "share_weight": 0.5, "d_self": 1.0,
                                        "d_share": 2.0, "updates": share_updates})
    if done:
        (d / "done.json").write_text(json.dumps({"wall_time_s": wall[-1] + 5.0}))
    return d


def comparison(root, seeds, levels=(("none", 0.0), ("ot", 0.5))):
    (root / "compare.json").parent.mkdir(parents=True, exist_ok=True)
    (root / "compare.json").write_text(json.dumps(
        {"kind": "compare", "suite": None, "quick": False, "tasks": list(TASKS), "groups": [],
         "arms": [a for a, _ in levels], "seeds": list(range(seeds)), "base": {}}))
    for rule, level in levels:
        for seed in range(seeds):
            fake_run(root / "runs" / f"{rule}-s{seed}", rule, seed, level=level)
    return build_compare_report(root)


def _load(path):
    cfg = json.loads((path / "config.json").read_text())
    from otshare.train.run_dir import read_rows

    return Run(path, cfg, True, read_rows(path / "metrics.csv"), read_rows(path / "sharing.csv"))


# --------------------------------------------------------------------------- 1: too few seeds
@pytest.mark.parametrize("seeds", [1, MIN_SEEDS - 1])
def test_too_few_seeds_give_numbers_without_intervals_or_verdicts(tmp_path, seeds):
    report = comparison(tmp_path, seeds)
    text = report.read_text()
    res = json.loads((tmp_path / "compare.json").read_text())["results"]
    word = "seed" if seeds == 1 else "seeds"
    want = f"not computed ({seeds} {word}; a verdict needs at least {MIN_SEEDS})"
    assert res["pairs"]["none - ot"]["verdict"] == want
    assert res["pairs"]["none - ot"]["ci"]["low"] is None
    assert res["pairs"]["none - ot"]["ci"]["estimate"] == pytest.approx(-0.5)
    assert res["arms"]["ot"]["auc"]["low"] is None and res["arms"]["ot"]["auc"]["high"] is None
    assert res["arms"]["ot"]["auc"]["estimate"] == pytest.approx(0.52, abs=0.01)
    assert f"| none - ot | -0.500 [CI not computed] | {want} |" in text
    assert "ot > none" not in text
    assert f"at least {MIN_SEEDS} seeds per rule" in text


def test_enough_seeds_give_a_verdict(tmp_path):
    text = comparison(tmp_path, MIN_SEEDS).read_text()
    assert "| ot > none |" in text and "[CI not computed]" not in text


def test_the_cli_prints_no_decided_verdict_from_too_few_seeds(tmp_path, capsys):
    from otshare.cli import _print_compare

    _print_compare(comparison(tmp_path / "few", 1))
    out = capsys.readouterr().out
    assert "ot > none" not in out and "not computed (1 seed; a verdict needs at least" in out
    _print_compare(comparison(tmp_path / "enough", MIN_SEEDS))
    assert "none - ot: ot > none" in capsys.readouterr().out
    # a compare.json written before this rule (a verdict from one seed) is not printed either
    plan_path = tmp_path / "few" / "compare.json"
    plan = json.loads(plan_path.read_text())
    plan["results"]["pairs"]["none - ot"]["verdict"] = "ot > none"
    plan_path.write_text(json.dumps(plan))
    _print_compare(tmp_path / "few" / "compare.md")
    out = capsys.readouterr().out
    assert "ot > none" not in out and "not computed (1 seed" in out


# --------------------------------------------------------------------------- 2: cost columns
def test_steady_update_rate_does_not_depend_on_compilation(tmp_path):
    # 2 tasks, learning starts at agent step 10, windows end at 20, 40, ..., 100: the first
    # window holds 2 * 11 self updates (and the compilation), each later one 2 * 20 self
    # updates plus 2 pairs x 5 share updates; the later windows take 1 s each.
    slow = run_cost(_load(fake_run(tmp_path / "first", "ot", 0, wall=[10, 11, 12, 13, 14])))
    warm = run_cost(_load(fake_run(tmp_path / "later", "ot", 0, wall=[3, 4, 5, 6, 7])))
    assert slow.updates_per_s == pytest.approx(4 * (40 + 10) / 4)
    assert warm.updates_per_s == pytest.approx(slow.updates_per_s)
    assert (slow.warmup_s, warm.warmup_s) == (10, 3)
    assert (slow.run_s, warm.run_s) == (19, 12)  # done.json: the whole invocation
    none = run_cost(_load(fake_run(tmp_path / "none", "none", 0)))
    assert none.updates_per_s == pytest.approx(4 * 40 / 4)  # no share updates


def test_update_rate_counts_update_frequency_and_needs_two_update_windows(tmp_path):
    every4 = SACConfig(learning_starts=10, batch_size=16, buffer_size=200, update_frequency=4)
    run = _load(fake_run(tmp_path / "a", "none", 0, sac=every4))
    assert run_cost(run).updates_per_s == pytest.approx(4 * 2 * 5 / 4)  # 5 update steps each
    late = SACConfig(learning_starts=90, batch_size=16, buffer_size=200)
    assert np.isnan(run_cost(_load(fake_run(tmp_path / "b", "none", 0, sac=late))).updates_per_s)


def test_the_report_shows_the_steady_rate_apart_from_start_up(tmp_path):
    text = comparison(tmp_path, 1).read_text()
    assert "agent-updates / s (steady)" in text and "warm-up s (incl. compile)" in text
    assert "s per run (incl. start-up)" in text


# --------------------------------------------------------------------------- 3: folders of runs
def test_a_folder_never_pools_two_budgets(tmp_path):
    fake_run(tmp_path / "long", "ot", 0, agent_steps=(20, 40, 60, 80, 100))
    fake_run(tmp_path / "short", "ot", 0, agent_steps=(20, 40, 60))
    text = build_report(tmp_path).read_text()
    assert text.count("## Runs on 2 task(s)") == 2
    assert "| ot | 2 |" not in text and text.count("| ot | 1 |") == 2
    assert "these runs differ from the other sections' in: total_steps=120" in text
    assert "Figure 4.6" not in text


def test_a_repeated_seed_counts_once(tmp_path):
    fake_run(tmp_path / "ot-a", "ot", 0)
    fake_run(tmp_path / "ot-b", "ot", 0)
    text = build_report(tmp_path).read_text()
    assert "| ot | 1 |" in text and "| ot | 2 |" not in text
    assert "Repeated seeds" in text and "ot-b" in text.split("Repeated seeds", 1)[1]


def test_thesis_headings_need_the_thesis_settings(tmp_path):
    for rule in ("none", "ot"):
        fake_run(tmp_path / "user" / rule, rule, 0)  # the thesis's rooms, the user's SAC
        fake_run(tmp_path / "thesis" / rule, rule, 0, sac=SACConfig(), total_steps=4000,
                 agent_steps=(400, 800, 1200, 1600, 2000))
    user = build_report(tmp_path / "user").read_text()
    assert "Left and right rooms" not in user and "Figure 4.6" not in user
    assert "## Runs on 2 task(s)" in user
    thesis = build_report(tmp_path / "thesis").read_text()
    assert "## Left and right rooms (Sec. 4.2.1, Figure 4.6)" in thesis
    assert "## Runs on" not in thesis


def test_a_thesis_section_keeps_one_budget(tmp_path):
    fake_run(tmp_path / "a", "ot", 0, sac=SACConfig(), total_steps=4000,
             agent_steps=(400, 800, 1200, 1600, 2000))
    fake_run(tmp_path / "b", "ot", 1, sac=SACConfig(), total_steps=4000,
             agent_steps=(400, 800, 1200, 1600, 2000))
    fake_run(tmp_path / "c", "ot", 2, sac=SACConfig(), total_steps=2000,
             agent_steps=(400, 800, 1000))
    text = build_report(tmp_path).read_text()
    fig = text.split("## Left and right rooms", 1)[1].split("\n## ", 1)[0]
    assert "| ot | 2 |" in fig and "4000 total environment steps" in fig
    assert "reported among the other runs: c" in text and "## Runs on 2 task(s)" in text


# --------------------------------------------------------------------------- 4: wording
def test_a_users_comparison_never_says_reproduced(tmp_path):
    text = comparison(tmp_path / "cmp", MIN_SEEDS).read_text()
    assert "reproduced" not in text and "| ot > none |" in text  # a verdict in compare's words
    for rule, level in (("none", 0.0), ("ot", 0.5)):
        for seed in range(MIN_SEEDS):
            fake_run(tmp_path / "runs" / f"{rule}-{seed}", rule, seed, level=level)
    folder = build_report(tmp_path / "runs").read_text()
    assert "reproduced" not in folder and "| ot > none |" in folder


# --------------------------------------------------------------------------- 7: one task
def test_compare_refuses_one_task_before_anything_is_written(tmp_path):
    from otshare.experiments.compare import compare
    from otshare.experiments.comparison import parse_arms

    cfg = TrainConfig(tasks=(TASKS[0],), sharing="none", total_steps=60, eval_every=30,
                      eval_episodes=1, sac=USER_SAC)
    with pytest.raises(ValueError, match="compare needs at least 2 tasks"):
        compare(cfg, parse_arms("none,ot"), [0], tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


def test_report_of_a_one_task_comparison_is_one_line(tmp_path):
    (tmp_path / "compare.json").write_text(json.dumps({"kind": "compare", "tasks": [TASKS[0]],
                                                       "arms": ["none"], "seeds": [0]}))
    with pytest.raises(ValueError, match="needs at least 2 tasks"):
        build_compare_report(tmp_path)


def test_report_of_a_folder_of_one_task_runs(tmp_path):
    for seed in range(MIN_SEEDS):
        fake_run(tmp_path / f"none-{seed}", "none", seed, tasks=(TASKS[0],))
        fake_run(tmp_path / f"ot-{seed}", "ot", seed, tasks=(TASKS[0],))
    text = build_report(tmp_path).read_text()
    assert "One task: there is no other task to share with" in text


# --------------------------------------------------------------------------- 12: figures
def _kept_figures(monkeypatch):
    figures = []
    monkeypatch.setattr(plt, "close", lambda fig=None: figures.append(fig))
    return figures


def test_weights_figure_labels_are_readable(tmp_path, monkeypatch):
    figures = _kept_figures(monkeypatch)
    comparison(tmp_path, 1)
    (weights,) = [f for f in figures if f is not None and any(ax.images for ax in f.axes)]
    heat = next(ax for ax in weights.axes if ax.images)
    for label in heat.get_yticklabels() + heat.get_xticklabels():
        assert label.get_fontsize() >= 8
    assert all(len(t.get_text()) <= 32 for t in heat.get_yticklabels())


def test_learning_curve_draws_each_task_in_its_target_colour(tmp_path, monkeypatch):
    from matplotlib.colors import to_rgb

    from otshare.train.plots import plot_learning_curve

    tasks = ("OTShare/MultiColorRoom-v0:n_goals=2,target_color=red",
             "OTShare/MultiColorRoom-v0:n_goals=2,target_color=blue")
    rows = [{"task": t, "total_step": s, "eval_return": 0.5} for s in (1, 2) for t in tasks]
    figures = _kept_figures(monkeypatch)
    plot_learning_curve(rows, tasks, tmp_path / "c.png")
    lines = figures[-1].axes[0].lines
    assert [to_rgb(x.get_color()) for x in lines] == [to_rgb("tab:red"), to_rgb("tab:blue")]
