"""The report built from a small synthetic fixture of results (no training)."""

import json

import numpy as np
import pytest

from otshare import checks
from otshare.config import TrainConfig
from otshare.experiments.report import build_report
from otshare.experiments.thesis_setup import CORNER_TASKS
from otshare.experiments.presets import multicolor_task_labels

STEPS = np.arange(1, 13) * 100  # total steps of 12 evaluations


def _run(write_run, root, name, config, curves, sharing=None, done=True):
    """curves: (tasks, steps) eval returns at STEPS."""
    rows = [{"task": t, "task_index": i, "agent_step": int(s) // len(config.tasks),
             "total_step": int(s), "eval_return": float(curves[i][k]), "eval_success": 1.0}
            for k, s in enumerate(STEPS) for i, t in enumerate(config.tasks)]
    return write_run(root / name, config, rows, sharing=sharing,
                     done={"wall_time_s": 1.0} if done else False)


def _sac(tasks, sharing, seed):
    return checks.unchecked(TrainConfig, tasks=tasks, sharing=sharing, seed=seed, total_steps=int(STEPS[-1]))


def _left_right(write_run, root):
    rng = np.random.default_rng(0)
    tasks = ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0")
    for seed in (0, 1):
        noise = lambda: rng.normal(0, 0.01, size=(2, STEPS.size))  # noqa: E731
        _run(write_run, root, f"quick-left-right-none-s{seed}", _sac(tasks, "none", seed),
             0.5 + noise())
        _run(write_run, root, f"quick-left-right-ot-s{seed}", _sac(tasks, "ot", seed),
             np.minimum(1.0, STEPS / 300.0) + noise())
        _run(write_run, root, f"quick-left-right-full-s{seed}", _sac(tasks, "full", seed),
             0.5 + 0.4 * (np.arange(STEPS.size) % 2) + noise())


def _multicolor(write_run, root):
    rng = np.random.default_rng(1)
    for k in (2, 4):
        tasks = multicolor_task_labels(k)
        for seed in (0, 1):
            for s, gain in (("none", 0.0), ("full", 0.2), ("ot", 0.4 if k == 2 else 0.05)):
                base = np.minimum(1.0, STEPS / STEPS[-1] * 1.5)
                early = gain * np.exp(-STEPS / 300.0)
                curves = np.clip(base + early, 0, 1) + rng.normal(0, 0.01, (k, STEPS.size))
                sharing = None
                if k == 2 and s == "ot":
                    bump = np.exp(-((STEPS - STEPS[-1] / 2) / 250.0) ** 2)
                    sharing = [{"total_step": int(st), "agent_step": int(st) // 2, "task": a,
                                "other": b, "share_weight": 0.5, "d_self": 1.0,
                                "d_share": 1.0 + bump[j] + rng.normal(0, 0.01), "updates": 10}
                               for j, st in enumerate(STEPS)
                               for a, b in ((tasks[0], tasks[1]), (tasks[1], tasks[0]))]
                _run(write_run, root, f"quick-multicolor-{k}agents-{s}-s{seed}",
                     _sac(tasks, s, seed), curves, sharing)


def _ppo(write_run, root):
    for setting, task in CORNER_TASKS.items():
        goal = {"TopLeft": (1, 1), "TopRight": (5, 1), "BottomRight": (5, 5)}[setting]
        for seed, ret in ((456, 0.96), (579, 0.0 if setting == "TopRight" else 0.97)):
            cfg = checks.unchecked(TrainConfig, tasks=(task,), algo="ppo", sharing="none", seed=seed,
                              total_steps=1200, eval_episodes=100)
            d = write_run(root / f"quick-ppo-{setting}-s{seed}", cfg,
                          [{"task": task, "task_index": 0, "agent_step": 1200, "total_step": 1200,
                            "eval_return": ret, "eval_success": float(ret > 0)}])
            walls = np.zeros((7, 7), bool)
            walls[[0, -1], :] = walls[:, [0, -1]] = True
            probs = np.zeros((7, 7))
            x, y = (3, 3)
            while (x, y) != goal:  # a straight path from the centre: vertical, then horizontal
                if y != goal[1]:
                    y += int(np.sign(goal[1] - y))
                else:
                    x += int(np.sign(goal[0] - x))
                probs[x, y] += 1
            probs /= probs.sum()
            np.savez(d / "visitation_task0.npz", probs=probs, counts=(probs * 100).astype(int),
                     walls=walls, goals=np.array([goal]), goal_colors=np.array(["green"]),
                     episode_returns=np.full(100, ret), episode_lengths=np.full(100, 4),
                     include_start=False)


@pytest.fixture(scope="module")
def report(tmp_path_factory, write_run):
    root = tmp_path_factory.mktemp("sweep")
    _left_right(write_run, root / "left-right")
    _multicolor(write_run, root / "multicolor")
    _ppo(write_run, root / "ppo-corner")
    path = build_report(root)
    return root, path.read_text(), json.loads((root / "report.json").read_text())


def _verdict(claims, text):
    hits = [c["verdict"] for c in claims if text in c["claim"]]
    assert hits, f"no claim containing {text!r}"
    return hits


def test_report_files_and_missing_experiment(report):
    root, text, _ = report
    for fig in ("fig4_4_heatmaps", "fig4_6_left_right", "fig4_8_multicolor", "fig4_9_ot_distance"):
        assert (root / "figures" / f"{fig}.png").stat().st_size > 1000
    # a folder of runs (no sweep.json): titled as such, and the toy example it lacks is left out
    assert text.splitlines()[0].startswith(f"# otshare: the runs in {root.name}")
    assert "## Toy example" not in text and "not run" not in text


def test_quick_is_labelled_everywhere(report):
    _, text, data = report
    assert data["quick"]
    assert text.splitlines()[0].startswith("# ") and "QUICK" in text.splitlines()[0]
    captions = [line for line in text.splitlines() if line.startswith(("*", "!["))
                and not line.startswith("**")]
    assert captions and all("QUICK" in line for line in captions)


def test_verdicts_follow_the_fixture(report):
    _, _, data = report
    claims = data["claims"]
    assert _verdict(claims, "no sharing plateaus at 0.5") == ["reproduced"]
    assert _verdict(claims, "OT sharing performs better") == ["reproduced"]
    assert _verdict(claims, "full sharing is unstable") == ["reproduced"]
    assert _verdict(claims, "peaks in the middle") == ["reproduced"]
    early = _verdict(claims, "sharing (ot) converges faster")
    assert early[0] == "reproduced"  # 2 agents: gain 0.4
    assert _verdict(claims, "less effective when the number of agents") == ["reproduced"]
    assert _verdict(claims, "in some seeds the agent fails") == ["inconclusive"] or \
        _verdict(claims, "in some seeds the agent fails") == ["reproduced"]
    # BottomRight path (3,3)->(3,5)->(5,5) vs TopLeft: further than TopRight is
    assert _verdict(claims, "BottomRight is further from TopLeft") == ["reproduced"]
    assert {c["verdict"] for c in claims} <= {"reproduced", "not reproduced", "inconclusive"}


def test_tables_hold_ours_beside_the_thesis(report):
    _, text, data = report
    assert "| TopLeft (thesis) | 0.967 | 0.974 |" in text
    assert "0.000 / 0.000" in text  # a self pair beside the thesis's zero
    t44 = data["data"]["table_4_4"]
    assert t44["TopLeft-TopLeft"]["WD"] == pytest.approx(0.0)
    assert t44["TopLeft-BottomRight"]["WD"] > t44["TopLeft-TopRight"]["WD"]


def test_partial_sweep_and_errors(tmp_path, write_run):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        build_report(tmp_path / "nothing")
    with pytest.raises(FileNotFoundError, match="holds no results"):
        build_report(tmp_path)
    # only an unfinished left-right run: reported as left out, every experiment "not run"
    tasks = ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0")
    _run(write_run, tmp_path / "left-right", "left-right-ot-s0",
         checks.unchecked(TrainConfig, tasks=tasks, total_steps=10 * int(STEPS[-1])), np.ones((2, STEPS.size)),
         done=False)
    text = build_report(tmp_path).read_text()
    assert "QUICK" not in text
    assert "1 unfinished run(s) left out" in text
    # left-right has a run, but no finished one: it is named, not called "not run"
    assert "no results yet: 1 run(s)" in text and "not run" not in text
    # a reproduction reports what it was asked to run, and only that
    (tmp_path / "sweep.json").write_text(json.dumps({"experiments": ["toy", "left-right"]}))
    text = build_report(tmp_path).read_text()
    assert text.startswith("# otshare: reproduction of the thesis experiments")
    assert "## Toy example" in text and "## Left and right rooms" in text
    assert "## Multi-colour" not in text and text.count("not run") == 1  # toy; left-right named
    assert "no results yet: 1 run(s)" in text
    # a sweep of the beyond experiment alone is not called a reproduction of the thesis
    (tmp_path / "sweep.json").write_text(json.dumps({"experiments": ["beyond"], "quick": True}))
    (tmp_path / "beyond").mkdir()
    first = build_report(tmp_path).read_text().splitlines()[0]
    assert first.startswith("# otshare: beyond the thesis") and "thesis settings" not in first


def test_single_run_directory(tmp_path, write_run):
    tasks = ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0")
    d = _run(write_run, tmp_path, "run", checks.unchecked(TrainConfig, tasks=tasks, total_steps=int(STEPS[-1])),
             np.ones((2, STEPS.size)), done=False)
    text = build_report(d).read_text()
    assert "## Run run" in text and (d / "figures" / "learning_curve.png").is_file()


def test_verdicts_turn_when_the_results_turn(tmp_path, write_run):
    # the opposite of the main fixture: no sharing is good, ot is worse, full is perfectly
    # steady, and the multi-colour gain is buried in noise
    rng = np.random.default_rng(5)
    tasks = ("OTShare/Room-Left-v0", "OTShare/Room-Right-v0")
    lr, mc_root = tmp_path / "left-right", tmp_path / "multicolor"
    for seed in (0, 1, 2):
        noise = lambda: rng.normal(0, 0.02, size=(2, STEPS.size))  # noqa: E731
        _run(write_run, lr, f"left-right-none-s{seed}", _sac(tasks, "none", seed),
             0.95 + noise())
        _run(write_run, lr, f"left-right-ot-s{seed}", _sac(tasks, "ot", seed),
             0.5 + noise())
        _run(write_run, lr, f"left-right-full-s{seed}", _sac(tasks, "full", seed),
             np.full((2, STEPS.size), 0.7))
        mc = multicolor_task_labels(2)
        for s in ("none", "ot"):
            _run(write_run, mc_root, f"multicolor-2agents-{s}-s{seed}", _sac(mc, s, seed),
                 np.clip(0.5 + rng.normal(0, 0.3, (2, STEPS.size)), 0, 1))
    build_report(tmp_path)
    claims = json.loads((tmp_path / "report.json").read_text())["claims"]
    assert _verdict(claims, "no sharing plateaus at 0.5") == ["not reproduced"]
    assert _verdict(claims, "OT sharing performs better") == ["not reproduced"]
    assert _verdict(claims, "full sharing is unstable") == ["not reproduced"]
    assert _verdict(claims, "sharing (ot) converges faster") == ["inconclusive"]


def test_the_exact_toy_table_is_not_labelled_quick(tmp_path):
    from otshare.ot.toy import toy_table

    (tmp_path / "toy").mkdir()
    (tmp_path / "toy" / "table.json").write_text(
        json.dumps([r.as_dict() for r in toy_table(n_projections=200)]))
    (tmp_path / "sweep.json").write_text(json.dumps({"quick": True, "experiments": ["toy"]}))
    text = build_report(tmp_path).read_text()
    caption = next(line for line in text.splitlines() if line.startswith("*Table 4.1"))
    assert "QUICK" not in caption and "QUICK" in text.splitlines()[0]
