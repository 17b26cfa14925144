"""The record of a sweep: one JSON file that says what a set of runs is, when and where each
invocation ran it, how long that took, and how every run ended.

``otshare compare`` keeps one (``compare.json``), ``otshare reproduce`` another (``sweep.json``);
both write it through :func:`run_recorded`, which owns the protocol:

1. the caller reads the previous record with :func:`read_record` (``{}`` if there is none; a file
   that is not JSON, or that the caller's ``conflict`` finds incompatible, is a ``ValueError``
   before anything is written) and builds this invocation's ``record`` (its plan, and where and
   when it runs: :func:`now`, :func:`first_started`, :func:`interrupted_invocations`);
2. the record is written with ``"finished": None`` before any run starts, so an invocation that
   is killed leaves that mark (the next one counts it);
3. the runs go through :func:`otshare.experiments.runner.run_all` (finished ones skipped, killed
   ones resumed, a failed one isolated);
4. the wall time (this invocation's and the total over invocations), the finish time and the
   outcomes are added, the outcomes merged with the previous ones by run name, and the record
   is rewritten. An outcome's ``run_dir`` and ``log`` are relative to the record's folder
   (:func:`rebase_outcomes`), so a record can be moved or committed as it is.

A record is a JSON object: the previous record's keys, updated with this invocation's.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from otshare.errors import UserError
from otshare.experiments.runner import RunSpec, outcomes_table, run_all

__all__ = ["SWEEP_FILE", "TIME_FORMAT", "RunOptions", "first_started", "interrupted_invocations",
           "now", "read_record", "rebase_outcomes", "run_recorded", "write_record"]

SWEEP_FILE = "sweep.json"
"""The record of ``otshare reproduce`` in its sweep directory (a comparison's is
:data:`otshare.experiments.comparison.COMPARE_FILE`)."""

TIME_FORMAT = "%Y-%m-%dT%H:%M:%S%z"
"""How a record writes a moment (``started``, ``first_started``, ``finished``)."""


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """Where and how the runs of a sweep execute (:func:`~otshare.experiments.runner.run_all`)."""

    backend: str = "local"
    workers: int | None = None
    address: str | None = None
    progress: bool = True


def now() -> str:
    """The current local time as a record writes it (:data:`TIME_FORMAT`)."""
    return time.strftime(TIME_FORMAT)


def read_record(path: Path, conflict: Callable[[dict], str | None] | None = None) -> dict:
    """The record at ``path``, or ``{}`` if there is none.

    Raises ``ValueError`` if the file is not JSON, or if ``conflict(previous)`` returns a message
    (the previous record describes a sweep this invocation cannot continue).
    """
    path = Path(path)
    if not path.is_file():
        return {}
    try:
        previous = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise UserError(f"{path} is not valid JSON ({err}); remove it or choose another "
                         "--out") from None
    message = conflict(previous) if conflict is not None else None
    if message:
        raise UserError(message)
    return previous


def write_record(path: Path, record: dict) -> None:
    """Write a record (indented JSON, one trailing newline)."""
    Path(path).write_text(json.dumps(record, indent=2) + "\n")


def first_started(previous: dict, started: str) -> str:
    """When the sweep first started: kept from the very first invocation, also when that one
    was killed before it finished."""
    return previous.get("first_started") or previous.get("started") or started


def interrupted_invocations(previous: dict) -> int:
    """Invocations killed before they finished: the previous count, plus one if the previous
    record still says ``"finished": None``."""
    return previous.get("interrupted_invocations", 0) + (
        1 if previous and previous.get("finished") is None else 0)


def rebase_outcomes(rows: Sequence[dict], root: Path, base: Path | None = None) -> list[dict]:
    """``rows`` (outcomes as plain rows) with their ``run_dir`` and ``log`` relative to ``root``
    where they lie inside it, so that a record names no folder of the machine it ran on and
    stays right when its folder is moved or committed. A relative path is taken relative to
    ``base`` (default ``root``); a path outside ``root`` is kept absolute."""
    root = Path(root).resolve()
    base = root if base is None else Path(base).resolve()

    def rebased(p: str) -> str:
        full = (base / p).resolve()  # an absolute p stays p
        return str(full.relative_to(root)) if full.is_relative_to(root) else str(full)

    return [{**o, **{k: rebased(o[k]) for k in ("run_dir", "log") if k in o}} for o in rows]


def run_recorded(path: Path, previous: dict, record: dict, specs: Sequence[RunSpec],
                 options: RunOptions = RunOptions(), *,
                 before_runs: Callable[[], None] | None = None,
                 count_invocations: bool = False) -> dict:
    """Run ``specs`` under the record at ``path`` (steps 2 to 4 of the module docstring) and
    return the record as written.

    Parameters
    ----------
    path : Path
        The record file; its folder is created.
    previous : dict
        The record before this invocation (:func:`read_record`).
    record : dict
        This invocation's keys (the plan, when and where it runs); they replace the previous
        record's. ``wall_time_s``, ``total_wall_time_s``, ``finished`` and ``outcomes`` are added
        (and ``invocations``, with ``count_invocations``).
    specs : sequence of RunSpec
        The runs; none is fine (nothing runs, the outcomes are the previous ones).
    options : RunOptions
        Backend, workers, Ray address and progress display of :func:`run_all`.
    before_runs : callable, optional
        Called after the record is first written, before the runs (its time is counted in
        ``wall_time_s``).
    count_invocations : bool
        Add ``invocations``: the previous count plus one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    record = dict(record)
    write_record(path, {**previous, **record, "finished": None})
    t0 = time.perf_counter()
    if before_runs is not None:
        before_runs()
    outcomes = run_all(list(specs), backend=options.backend, workers=options.workers,
                       address=options.address, progress=options.progress) if specs else []
    record["wall_time_s"] = time.perf_counter() - t0
    record["total_wall_time_s"] = previous.get("total_wall_time_s", 0.0) + record["wall_time_s"]
    if count_invocations:
        record["invocations"] = previous.get("invocations", 0) + 1
    record["finished"] = now()
    # the previous record's paths are relative to its folder (or absolute, older records);
    # this invocation's are as the runner got them, relative to the working directory
    merged = {o["name"]: o for o in rebase_outcomes(previous.get("outcomes", []), path.parent)}
    merged.update({o["name"]: o for o in rebase_outcomes(outcomes_table(outcomes), path.parent,
                                                           Path.cwd())})
    record["outcomes"] = list(merged.values())
    written = {**previous, **record}
    write_record(path, written)
    return written
