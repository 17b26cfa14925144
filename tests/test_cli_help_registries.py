"""The help of `otshare train` and `otshare compare` names every registered learner, learner
setting, sharing rule, preset and suite: those help texts are built from the registries, so a new
entry is listed without editing a help text (and this fails if one is written by hand again)."""

import re

import pytest

from otshare.agents.registry import LEARNERS
from otshare.agents.settings import LEARNER_SETTINGS
from otshare.experiments import registry
from otshare.sharing import RULES


def flag_help(help_text: str, flag: str) -> str:
    """The description of ``flag`` in tyro's help box: its lines up to the next flag, without
    the box, the flag itself and its ``{a,b,c}`` choices (which tyro writes from the type, so
    they would name every choice whatever the help says)."""
    lines = help_text.splitlines()
    start = next(k for k, line in enumerate(lines) if re.match(rf"^│ {re.escape(flag)}\b", line))
    block = [lines[start]]
    for line in lines[start + 1:]:
        if re.match(r"^│ -", line) or not line.startswith("│"):
            break
        block.append(line)
    text = " ".join(line.strip("│ ") for line in block)
    text = re.sub(r"\{[^}]*\}", " ", text.replace(flag, " ", 1))
    return " ".join(text.split())


def missing(names, text: str) -> list[str]:
    return [n for n in names if not re.search(rf"(?<![\w-]){re.escape(n)}(?![\w-])", text)]


def test_flag_help_leaves_out_the_choices_tyro_writes():
    box = ("│ --algo {sac,ppo,dqn}      Learner: sac or dqn (with sharing), or ppo (each   │\n"
           "│                           task alone).                                       │\n"
           "│ --seed INT                Seed of everything.                                │\n")
    assert flag_help(box, "--algo") == "Learner: sac or dqn (with sharing), or ppo (each task alone)."
    assert missing(["sac", "ppo", "a2c"], flag_help(box, "--algo")) == ["a2c"]
    assert missing(["dqn"], "minigrid-dqn (dqn)") == [] and missing(["dqn"], "minigrid-dqn") == ["dqn"]


@pytest.fixture(scope="module")
def helps(otshare):
    out = {}
    for command in ("train", "compare"):
        proc = otshare(command, "--help")
        assert proc.returncode == 0, proc.stderr
        out[command] = proc.stdout
    return out


@pytest.mark.parametrize("command, flag, kind", [
    ("train", "--algo", "learner"),
    ("compare", "--algo", "learner"),
    ("train", "--learner", "learner setting"),
    ("compare", "--learner", "learner setting"),
    ("train", "--sharing", "rule"),
    ("compare", "--rules", "rule"),
    ("train", "--preset", "preset"),
    ("compare", "--suite", "suite"),
])
def test_help_names_every_registered_one(helps, command, flag, kind):
    names = {"learner": list(LEARNERS), "learner setting": list(LEARNER_SETTINGS),
             "rule": list(RULES)}.get(kind) or registry.names(kind)
    text = flag_help(helps[command], flag)
    assert not missing(names, text), f"{command} {flag}'s help ({text!r}) misses {missing(names, text)}"
