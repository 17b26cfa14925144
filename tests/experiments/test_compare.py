"""`otshare compare` end to end on a tiny task set, its report rebuilt by `otshare report`, its
bad inputs; the beyond-the-thesis claims on a synthetic fixture."""

import json
from pathlib import Path

import numpy as np
import pytest

from otshare import checks
from otshare.config import TrainConfig, config_to_dict
from otshare.experiments.comparison import Arm, parse_arms
from otshare.experiments.report.beyond import beyond_claims
from otshare.experiments.report.compare import load_arms

TINY = ["--tasks", "OTShare/Room-Left-v0", "OTShare/Room-Right-v0", "--total-steps", "240",
        "--eval-every", "40", "--eval-episodes", "1", "--sac.learning-starts", "50",
        "--sac.batch-size", "16", "--sac.buffer-size", "300"]


# trains a run: every test that uses it is marked slow
@pytest.fixture(scope="module")
def tiny_compare(tmp_path_factory, otshare):
    out = tmp_path_factory.mktemp("cmp") / "c"
    proc = otshare("compare", *TINY, "--groups", "0+1", "--rules", "none,ot,oracle,cds",
                   "--seeds", "2", "--out", str(out), "--workers", "2", "--quiet")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, proc


@pytest.mark.slow
def test_compare_writes_report_json_and_figures(tiny_compare):
    out, proc = tiny_compare
    assert f"report: {out / 'compare.md'}" in proc.stdout
    plan = json.loads((out / "compare.json").read_text())
    # the matched baseline none-2x beside none: as many own-data updates as a sharing round
    assert plan["arms"] == ["none", "none-2x", "ot", "oracle", "cds"] and plan["seeds"] == [0, 1]
    assert plan["command"][:2] == ["otshare", "compare"]  # no folder of this machine
    assert sorted(p.name for p in (out / "runs").iterdir()) == sorted(
        f"{a}-s{s}" for a in plan["arms"] for s in (0, 1))
    for o in plan["outcomes"]:
        assert o["status"] == "done"
        # named relative to the comparison's folder, so it can be moved or committed
        assert not Path(o["run_dir"]).is_absolute() and (out / o["log"]).is_file()
        assert (out / o["run_dir"] / "metrics.csv").is_file()
    assert str(out) not in json.dumps(plan["outcomes"])
    text = (out / "compare.md").read_text()
    assert text.startswith("# otshare compare: 2 tasks")
    for rule in ("none", "none-2x", "ot", "oracle", "cds"):
        assert f"| {rule} | 2 |" in text
    assert "| none - ot |" in text and "rank correlation with the groups" in text
    for fig in ("learning_curves.png", "weights.png"):
        assert (out / "figures" / fig).stat().st_size > 5000
    res = plan["results"]
    assert set(res["arms"]) == {"none", "none-2x", "ot", "oracle", "cds"}
    runs = {p.name: json.loads((p / "config.json").read_text()) for p in (out / "runs").iterdir()}
    assert runs["none-2x-s0"]["sharing"] == "none"
    assert runs["none-2x-s0"]["sac"]["gradient_steps"] == 2 * runs["none-s0"]["sac"]["gradient_steps"]
    # the oracle shares fully within the one declared group
    assert np.nanmean(np.array(res["weights"]["oracle"]["matrix"], float)) == 1.0


@pytest.mark.slow
def test_report_rebuilds_a_comparison(tiny_compare, tmp_path, otshare):
    import shutil

    out, _ = tiny_compare
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    before = json.loads((copy / "compare.json").read_text())["results"]
    (copy / "compare.md").unlink()
    shutil.rmtree(copy / "figures")
    proc = otshare("report", str(copy))
    assert proc.returncode == 0, proc.stderr
    assert (copy / "compare.md").is_file() and (copy / "figures" / "weights.png").is_file()
    assert json.loads((copy / "compare.json").read_text())["results"] == before


@pytest.mark.slow
def test_compare_again_skips_finished_runs(tiny_compare, otshare):
    out, _ = tiny_compare
    proc = otshare("compare", *TINY, "--groups", "0+1", "--rules", "none,ot", "--seeds", "2",
                   "--out", str(out), "--workers", "2")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stderr.count("skipped") == 6  # none, none-2x and ot, 2 seeds each


@pytest.mark.parametrize("args, message", [
    (["--rules", "none,half"], "unknown sharing rule 'half'"),
    (["--rules", "ot+wrong"], "unknown reward label 'wrong'"),
    (["--groups", "0+OTShare/Nope-v0"], "which is not in --tasks"),
    (["--rules", "oracle"], "oracle rule needs declared groups"),
    (["--rules", "full+relabel", "--tasks", "MiniGrid-Empty-5x5-v0",
      "MiniGrid-Empty-Random-5x5-v0", "--learner", "thesis"],
     "'MiniGrid-Empty-5x5-v0' has no reward function"),
    (["--suite", "nope"], "unknown suite 'nope'"),
    (["--sharing", "ot"], "use --rules"),
    (["--sharing=ot"], "compare sets --sharing per run"),  # the = form too
    (["--share-reward=zero"], "compare sets --share-reward per run"),
    (["--seed=1"], "compare sets --seed per run"),
    (["--seeds", "0"], "--seeds must be"),
])
def test_bad_compare_input_is_one_line_and_writes_nothing(args, message, tmp_path, otshare):
    out = tmp_path / "never"
    proc = otshare("compare", *TINY, *args, "--out", str(out))
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0
    assert not out.exists()


def test_compare_needs_tasks_or_a_suite(tmp_path, otshare):
    proc = otshare("compare", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2 and "give --tasks ID ... or --suite NAME" in proc.stderr
    helped = otshare("compare", "--help")
    assert helped.returncode == 0 and "--share-rewards" in helped.stdout


def test_arms():
    assert [a.name for a in parse_arms("none,full,ot", "source,zero")] == [
        "none", "full", "full+zero", "ot", "ot+zero"]
    assert parse_arms("ot+relabel") == (Arm("ot", "relabel"),)


def test_every_arm_and_seed_has_its_own_run_folder(tmp_path):
    from otshare.experiments.comparison import compare_specs

    specs = compare_specs(TrainConfig(), parse_arms("none,ot,ot+relabel"), [0, 1], tmp_path,
                          "quick-")
    assert [s.name for s in specs] == ["quick-none-s0", "quick-none-s1", "quick-ot-s0",
                                       "quick-ot-s1", "quick-ot+relabel-s0",
                                       "quick-ot+relabel-s1"]
    assert len({s.run_dir for s in specs}) == 6
    assert all(s.run_dir == tmp_path / "runs" / s.name for s in specs)
    assert [(s.config.sharing, s.config.share_reward, s.config.seed) for s in specs][2:] == [
        ("ot", "source", 0), ("ot", "source", 1), ("ot", "relabel", 0), ("ot", "relabel", 1)]


# --------------------------------------------------------------------------- beyond claims
def _fake_run(write_run, root, name, tasks, sharing, label, seed, curves, weights=None):
    cfg = checks.unchecked(TrainConfig, tasks=tasks, sharing="none", seed=seed, total_steps=100 * len(tasks))
    cfg = {**config_to_dict(cfg), "sharing": sharing, "share_reward": label}
    steps = np.arange(1, 11) * 10
    metrics = [{"task": t, "task_index": i, "agent_step": s, "total_step": s * len(tasks),
                "eval_return": curves[i][k], "wall_time_s": 1.0}
               for k, s in enumerate(steps) for i, t in enumerate(tasks)]
    sharing_rows = [{"total_step": 100, "task": tasks[i], "other": tasks[j], "share_weight": v,
                     "updates": 10} for (i, j), v in (weights or {}).items()]
    write_run(root / "runs" / name, cfg, metrics, sharing=sharing_rows,
              sharing_columns=["total_step", "task", "other", "share_weight", "updates"])


def test_beyond_claims_follow_a_synthetic_suite(tmp_path, write_run):
    tasks = ("A-v0", "B-v0", "C-v0", "D-v0")
    groups = (0, 0, 1, 1)
    rng = np.random.default_rng(0)
    level = {"none": [0.5, 0.5, 0.5, 0.5], "full": [0.7, 0.7, 0.2, 0.5],
             "ot": [0.7, 0.7, 0.5, 0.5], "cds": [0.4, 0.4, 0.4, 0.4],
             "oracle": [0.7, 0.7, 0.5, 0.5], "full+relabel": [0.9, 0.9, 0.9, 0.9]}
    within, across = 0.9, 0.2
    for arm, lv in level.items():
        rule, _, label = arm.partition("+")
        for seed in range(5):
            curves = np.array(lv)[:, None] + rng.normal(0, 0.01, (4, 10))
            wts = {(i, j): (within if groups[i] == groups[j] else across) + rng.normal(0, 0.02)
                   for i in range(4) for j in range(4) if i != j} if rule == "ot" else None
            _fake_run(write_run, tmp_path, f"{arm}-s{seed}", tasks, rule, label or "source", seed,
                      curves, wts)
    arms, _ = load_arms(tmp_path)
    claims = {c.claim: c.verdict for c in beyond_claims("fake", list(tasks), groups, arms)}
    assert claims["ot avoids negative transfer: on no task worse than none"] == "reproduced"
    assert claims["ot keeps the gain: not worse than full where full beats none"] == "reproduced"
    assert claims["ot's weight matrix recovers the declared groups"] == "reproduced"
    assert claims["ot is not worse than cds"] == "reproduced"
    assert claims["ot is not worse than oracle"] == "reproduced"
    assert claims["relabel labels beat source labels (full)"] == "reproduced"
    # and turned round: full as ot's weights, so ot hurts task C
    arms["ot"], arms["full"] = arms["full"], arms["ot"]
    claims = {c.claim: c.verdict for c in beyond_claims("fake", list(tasks), groups, arms)}
    assert claims["ot avoids negative transfer: on no task worse than none"] == "not reproduced"
