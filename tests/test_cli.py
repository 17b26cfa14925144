"""The otshare command line, end to end, as a user runs it."""

import json

import pytest


def test_help_explains_every_command(otshare):
    out = otshare("--help")
    assert out.returncode == 0
    assert "toy" in out.stdout
    sub = otshare("toy", "--help")
    assert sub.returncode == 0 and "--json" in sub.stdout and "Table 4.1" in sub.stdout


def test_toy_json_has_every_pair_and_metric(otshare):
    out = otshare("toy", "--json", "--n-projections", "500")
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)
    assert [r["pair"] for r in rows] == ["1-2", "1-3", "1-1"]
    assert rows[0]["ours"]["WD"] == pytest.approx(3.2)
    assert set(rows[0]["thesis"]) == set(rows[0]["ours"])


def test_toy_table_prints_thesis_values_beside_ours(otshare):
    out = otshare("toy", "--n-projections", "500")
    assert out.returncode == 0, out.stderr
    assert "3.256199" in out.stdout and "rel. diff" in out.stdout


@pytest.mark.parametrize(
    "args, needle",
    [
        (("toy", "--bogus"), "Unrecognized options"),
        (("toy", "--n-projections", "abc"), "--n-projections"),
        (("nope",), "Unrecognized"),
        (("toy", "--n-projections", "0"), "n_projections must be an integer >= 1"),
    ],
)
def test_user_mistakes_exit_nonzero_without_traceback(args, needle, otshare):
    out = otshare(*args)
    assert out.returncode != 0
    assert needle in out.stderr + out.stdout
    assert "Traceback" not in out.stderr


def test_show_task_writes_a_png(tmp_path, otshare):
    png = tmp_path / "room.png"
    out = otshare("show-task", "OTShare/MultiColorRoom-v0:n_goals=3,target_color=red",
                  "--episodes", "2", "--out", str(png))
    assert out.returncode == 0, out.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_show_task_unknown_id_lists_the_registered_ones(otshare):
    out = otshare("show-task", "OTShare/Nope-v0")
    assert out.returncode == 2 and "OTShare/Room-Left-v0" in out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize("command", ["train", "compare"])
def test_learner_help_names_every_learner_setting(command, otshare):
    from otshare.agents.settings import LEARNER_SETTINGS

    out = otshare(command, "--help")
    assert out.returncode == 0, out.stderr
    block = " ".join(out.stdout.split())  # the help wraps its lines
    start = block.index("--learner")
    text = block[start:start + 600]
    missing = [name for name in LEARNER_SETTINGS if name not in text]
    assert not missing, f"--learner help of {command} does not name {missing}"
