"""What every test folder shares, one owner each, as fixtures:

* ``otshare``: the command line in a subprocess, as a user runs it (``otshare("train", ...)``,
  ``otshare.popen(...)`` to stop it midway, ``otshare.python(...)`` for a script of the repo).
* ``write_run``: a fake run folder (config.json, metrics.csv, sharing.csv, done.json) for the
  report tests, written without training.
* ``read_rows``: the rows of a run's metrics.csv or sharing.csv as dicts of strings
  (:func:`otshare.train.run_dir.read_rows`); ``timing=False`` drops the timing columns, the only
  ones two runs of one config may differ in.
* ``kill_and_resume``: train a config in-process, stop it at an evaluation (as a kill would),
  then resume it to its end.

Fixtures rather than ``from conftest import ...``: pytest imports the tests with
``--import-mode=importlib``, which puts no test folder on ``sys.path``, so a bare ``import
conftest`` finds nothing; and tests/agents, tests/envs and tests/train hold a conftest.py of
their own (two of them put their folder first on ``sys.path``), so the name ``conftest`` would be
ambiguous even with a path entry. Pytest hands a fixture to any test below tests/, whatever the
import mode or the working directory, with no import at all. The fixtures are session-scoped
(they only return functions), so module-scoped fixtures can use them too.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from otshare.config import config_to_dict
from otshare.train import run_dir

REPO = Path(__file__).resolve().parent.parent


class Cli:
    """Starts the project's programs in a fresh Python process, as a user would."""

    command = (sys.executable, "-m", "otshare.cli")
    root = REPO

    def __call__(self, *args, cwd=None, timeout=600) -> subprocess.CompletedProcess:
        """``otshare *args``, run to its end; its output captured as text."""
        return self.python("-m", "otshare.cli", *args, cwd=cwd, timeout=timeout)

    def python(self, *args, cwd=None, timeout=600) -> subprocess.CompletedProcess:
        """``python *args`` (a script of the repo, ``-c code``), run to its end, output captured."""
        return subprocess.run([sys.executable, *map(str, args)], check=False, capture_output=True,
                              text=True, timeout=timeout, cwd=cwd)

    def popen(self, *args, **kwargs) -> subprocess.Popen:
        """``otshare *args`` started and left running (to be signalled or killed midway)."""
        return subprocess.Popen([*self.command, *map(str, args)], **kwargs)


@pytest.fixture(scope="session")
def otshare() -> Cli:
    return Cli()


def _write_csv(path: Path, rows: list[dict], columns=None) -> None:
    """``rows`` under a header of ``columns`` (default: the first row's keys); an empty file
    when there are neither."""
    columns = list(columns or (rows[0] if rows else ()))
    if not columns:
        path.write_text("")
        return
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)


def write_run(folder: Path, config, metrics: list[dict], *, sharing: list[dict] | None = None,
              sharing_columns=None, done: dict | bool = True) -> Path:
    """A fake run in ``folder`` (made here; it must not exist): ``config`` (a TrainConfig or its
    dict) as config.json, ``metrics`` rows as metrics.csv, ``sharing`` rows (header
    ``sharing_columns``, default the first row's keys; ``[]`` with no columns: an empty file) as
    sharing.csv if given, and done.json: ``{}`` if ``done`` is True, the dict ``done`` if one is
    given, none if False (an unfinished run)."""
    folder.mkdir(parents=True)
    if not isinstance(config, dict):
        config = config_to_dict(config)
    (folder / "config.json").write_text(json.dumps(config))
    _write_csv(folder / "metrics.csv", metrics)
    if sharing is not None:
        _write_csv(folder / "sharing.csv", sharing, sharing_columns)
    if done is not False:
        (folder / "done.json").write_text(json.dumps({} if done is True else done))
    return folder


@pytest.fixture(scope="session", name="write_run")
def _write_run_fixture():
    return write_run


def read_rows(path: Path, *, timing: bool = True) -> list[dict]:
    """The rows of ``path`` (metrics.csv, sharing.csv) as dicts of strings, [] if it is missing or
    empty; ``timing=False`` drops :data:`otshare.train.run_dir.TIMING_COLUMNS`."""
    rows = run_dir.read_rows(path)
    if timing:
        return rows
    return [{k: v for k, v in r.items() if k not in run_dir.TIMING_COLUMNS} for r in rows]


@pytest.fixture(scope="session", name="read_rows")
def _read_rows_fixture():
    return read_rows


class Killed(Exception):
    """Raised from ``on_eval`` to stop a run at an evaluation, as a kill after its checkpoint."""


def kill_and_resume(config, out: Path, at_step: int) -> None:
    """Train ``config`` into ``out``, stopped at the evaluation of agent step ``at_step``, then
    resume it to its end (``otshare.train.resume``)."""
    from otshare.train import resume, train

    def kill(state, rows_):
        if state.agent_step == at_step:
            raise Killed

    with pytest.raises(Killed):
        train(config, out, progress=False, on_eval=kill)
    resume(out, progress=False)


@pytest.fixture(scope="session", name="kill_and_resume")
def _kill_and_resume_fixture():
    return kill_and_resume
