"""Defaults that learn: a run that names no learner gets the setting the project recommends for
its tasks, `train` the recommended rule, and the first line says which and why; the thesis's
learner and rule stay one flag away and in the thesis presets."""

import json

import pytest

from otshare import cli, cli_defaults
from otshare.agents.settings import LEARNER_SETTINGS
from otshare.sharing import RECOMMENDED

MINIGRID = ["MiniGrid-Empty-5x5-v0", "MiniGrid-Empty-Random-5x5-v0"]


def _defaults(*argv):
    cli_defaults.DEFAULT_NOTE.clear()
    return cli_defaults.train_default(list(argv)), list(cli_defaults.DEFAULT_NOTE)


def test_the_rooms_get_sac_stable_and_train_gets_the_recommended_rule():
    config, note = _defaults("train")
    assert config.sac == LEARNER_SETTINGS["sac-stable"].hp and config.algo == "sac"
    assert config.sharing == RECOMMENDED == "full"
    assert note[0].startswith("otshare: no --learner given: sac-stable, the setting for "
                              "otshare's rooms")
    assert note[1].startswith("otshare: no --sharing given: full")


def test_stock_minigrid_gets_minigrid_al_evaluated_greedily():
    config, note = _defaults("compare", "--tasks", *MINIGRID, "--rules", "none,full")
    assert config.algo == "dqn" and config.dqn == LEARNER_SETTINGS["minigrid-al"].hp
    assert config.eval_greedy
    assert len(note) == 1 and "minigrid-al" in note[0]  # compare sets the rules itself


def test_other_tasks_get_sac_stable_with_the_reason_that_nothing_was_measured():
    config, note = _defaults("train", "--tasks", "CartPole-v1", "Acrobot-v1")
    assert config.sac == LEARNER_SETTINGS["sac-stable"].hp
    assert "no setting was measured on tasks like these" in note[0]


@pytest.mark.parametrize("argv, sharing, n_step", [
    (["train", "--learner", "thesis"], "full", 1),  # the learner named, the rule recommended
    (["train", "--sharing", "ot"], "ot", 3),  # the rule named, the learner recommended
    (["train", "--sharing", "none"], "none", 3),
    (["train", "--preset", "left-right"], "ot", 1),  # the thesis preset: Table 4.5 and ot
    (["train", "--preset", "tiny"], "ot", 1),
])
def test_what_the_user_names_wins(argv, sharing, n_step, tmp_path):
    saved = tmp_path / "c.json"
    assert cli.main([*argv, "--save-config", str(saved)]) == 0
    stored = json.loads(saved.read_text())
    assert stored["sharing"] == sharing and stored["sac"]["n_step"] == n_step


def test_a_learner_that_trains_alone_is_not_given_a_rule():
    config, note = _defaults("train", "--algo", "ppo")
    assert config.sharing == "none" and note == []


def test_the_saved_defaults_are_the_recommended_ones(tmp_path):
    saved = tmp_path / "c.json"
    assert cli.main(["train", "--tasks", *MINIGRID, "--save-config", str(saved)]) == 0
    stored = json.loads(saved.read_text())
    assert stored["algo"] == "dqn" and stored["eval_greedy"] and stored["sharing"] == "full"


@pytest.mark.slow
def test_the_run_starts_with_the_lines_that_say_why(tmp_path, otshare):
    out = tmp_path / "run"
    proc = otshare("train", "--total-steps", "400", "--eval-every", "100", "--eval-episodes",
                   "1", "--sac.learning-starts", "50", "--sac.batch-size", "16", "--out",
                   str(out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    err = proc.stderr.splitlines()
    assert err[0].startswith("otshare: no --learner given: sac-stable")
    assert err[1].startswith("otshare: no --sharing given: full")
    assert err[2].startswith("otshare train: 2 tasks") and "sharing full" in err[2]
    refused = otshare("train", "--tasks", "Nope-v0", "Nope-v1", "--out", str(tmp_path / "never"))
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1  # the error alone


def test_the_minigrid_suites_evaluate_greedily():
    from otshare.experiments import registry

    for name in ("mt3", "mt5"):
        assert registry.train_defaults("suite", name).eval_greedy
    assert not registry.train_defaults("suite", "rooms").eval_greedy
