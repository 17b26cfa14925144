#!/usr/bin/env python3
"""Mutation check: apply one-line bugs, one at a time, to a copy of the project and see which the
tests catch.

Each mutation in the list (default ``tests/mutations.toml``) names a file, an exact piece of one
line (``find``, which must occur exactly once in that file), what to put instead (``replace``)
and the tests to run. For each, the project's ``src``, ``tests``, ``scripts``, ``benchmarks``,
``docs`` (tests read its pages), ``mkdocs.yml`` and ``pyproject.toml`` are copied to a temporary folder, the one change is made there, and pytest
runs the listed tests against the copy (``PYTHONPATH`` puts the copy's ``src`` first, also for
the CLI subprocesses the tests start). A mutation is *caught* when those tests fail, *survived*
when they pass. First the tests run once on an unchanged copy: they must pass there, or a
"caught" would mean nothing. Nothing in the working tree is changed.

Usage::

    .venv/bin/python scripts/mutation_check.py                 # every mutation of the list
    .venv/bin/python scripts/mutation_check.py --only NAME ... # some of them
    .venv/bin/python scripts/mutation_check.py --list FILE     # another list (same format)
    .venv/bin/python scripts/mutation_check.py --tests tests   # run these tests for every mutation

Exit status 0 if every mutation was caught, 1 if one survived, 2 for a bad list. See
docs/testing.md for the list's format and how to check a change of your own.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
COPIED = ("src", "tests", "scripts", "benchmarks", "docs", "mkdocs.yml", "pyproject.toml")


@dataclass(frozen=True)
class Mutation:
    name: str
    file: str
    find: str
    replace: str
    tests: tuple[str, ...]
    why: str = ""


def load(path: Path) -> list[Mutation]:
    """The mutations of a TOML list (``[[mutation]]`` tables); ``SystemExit(2)`` if malformed."""
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise SystemExit(f"mutation_check: error: cannot read {path}: {err}") from None
    out = []
    for k, m in enumerate(data.get("mutation", [])):
        missing = [f for f in ("name", "file", "find", "replace", "tests") if f not in m]
        if missing:
            raise SystemExit(f"mutation_check: error: mutation {k} of {path} lacks "
                             f"{', '.join(missing)}")
        out.append(Mutation(m["name"], m["file"], m["find"], m["replace"], tuple(m["tests"]),
                            m.get("why", "")))
    names = [m.name for m in out]
    if len(set(names)) != len(names):
        raise SystemExit(f"mutation_check: error: duplicate mutation names in {path}")
    return out


def _copy(dest: Path) -> None:
    ignore = shutil.ignore_patterns("__pycache__", ".pytest_cache", ".hypothesis", "*.egg-info")
    for name in COPIED:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=ignore)
        elif src.is_file():
            shutil.copy2(src, dest / name)


def apply(root: Path, m: Mutation) -> None:
    """Make the change in the copy at ``root``; ``ValueError`` if ``find`` is not there once."""
    path = root / m.file
    text = path.read_text()
    count = text.count(m.find)
    if count != 1:
        raise ValueError(f"{m.name}: {m.find!r} occurs {count} times in {m.file} (must be once)")
    path.write_text(text.replace(m.find, m.replace))


def _pytest(root: Path, tests: tuple[str, ...], timeout: float) -> tuple[int | None, float, str]:
    """Run pytest on ``tests`` in the copy at ``root``: (exit code or None on timeout, seconds,
    last output line)."""
    env = dict(os.environ, PYTHONPATH=str(root / "src") + os.pathsep
               + os.environ.get("PYTHONPATH", ""))
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True,
                              timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, time.perf_counter() - t0, f"timed out after {timeout} s"
    lines = [x for x in (proc.stdout + proc.stderr).splitlines() if x.strip()]
    return proc.returncode, time.perf_counter() - t0, lines[-1] if lines else ""


def run(m: Mutation, tests: tuple[str, ...] | None, timeout: float) -> tuple[str, float, str]:
    """``(outcome, seconds, last output line)``; outcome is caught, survived or not applicable."""
    with tempfile.TemporaryDirectory(prefix="otshare-mutant-") as tmp:
        root = Path(tmp)
        _copy(root)
        try:
            apply(root, m)
        except ValueError as err:
            return "not applicable", 0.0, str(err)
        code, seconds, last = _pytest(root, tests or m.tests, timeout)
        if code is None:
            return "caught (timeout)", seconds, last
        outcome = "survived" if code == 0 else "caught"
        if code not in (0, 1):  # collection error, usage error: not a test verdict
            outcome = f"caught (pytest exit {code})"
        return outcome, seconds, last


def baseline(tests: tuple[str, ...], timeout: float) -> tuple[int | None, str]:
    """The tests on an unchanged copy: they must pass, or "caught" would mean nothing."""
    with tempfile.TemporaryDirectory(prefix="otshare-baseline-") as tmp:
        _copy(Path(tmp))
        code, _, last = _pytest(Path(tmp), tests, timeout)
        return code, last


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--list", type=Path, default=ROOT / "tests" / "mutations.toml",
                   help="TOML list of mutations (default tests/mutations.toml)")
    p.add_argument("--only", nargs="+", metavar="NAME", help="run only these mutations")
    p.add_argument("--tests", nargs="+", help="tests to run for every mutation instead of its own")
    p.add_argument("--timeout", type=float, default=900.0, help="seconds per mutation")
    p.add_argument("--no-baseline", action="store_true",
                   help="skip the first run of the tests on the unchanged copy")
    args = p.parse_args(argv)
    mutations = load(args.list)
    if args.only:
        unknown = set(args.only) - {m.name for m in mutations}
        if unknown:
            print(f"mutation_check: error: unknown mutation(s) {', '.join(sorted(unknown))}; "
                  f"known: {', '.join(m.name for m in mutations)}", file=sys.stderr)
            return 2
        mutations = [m for m in mutations if m.name in args.only]
    if not args.no_baseline:
        union = tuple(args.tests) if args.tests else tuple(dict.fromkeys(
            t for m in mutations for t in m.tests))
        code, last = baseline(union, args.timeout)
        if code != 0:
            print(f"mutation_check: error: the tests fail without any mutation ({last}); fix "
                  "them first", file=sys.stderr)
            return 2
        print(f"baseline (no mutation): {last}")
    survived = 0
    width = max((len(m.name) for m in mutations), default=4)
    print(f"{'mutation':<{width}}  {'outcome':<18} {'s':>6}  last line of pytest")
    for m in mutations:
        outcome, seconds, last = run(m, tuple(args.tests) if args.tests else None, args.timeout)
        survived += outcome in ("survived", "not applicable")
        print(f"{m.name:<{width}}  {outcome:<18} {seconds:6.1f}  {last[:100]}", flush=True)
    print(f"\n{len(mutations) - survived} of {len(mutations)} caught")
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
