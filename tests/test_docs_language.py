"""The reference docs and the docstrings describe the product as it is: they speak of no work
sessions and no issue numbers (that history is in docs/results/ and CHANGELOG.md)."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HISTORY = re.compile(r"\bsessions?\b(?!-scoped)|\bissues?\s*#?\d+|#\d{2,}\b", re.IGNORECASE)
"""A work session ("the eleventh session"), an issue number ("issue 18", "#17"); pytest's
"session-scoped" fixtures are a term, not history."""


def _pages():
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _docstrings(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            text = ast.get_docstring(node, clean=False)
            if text:
                yield getattr(node, "lineno", 1), text


def test_the_pattern_finds_history_and_spares_the_pytest_term():
    assert HISTORY.search("as the eleventh session found") and HISTORY.search("(issue 18)")
    assert HISTORY.search("issue #17") and HISTORY.search("Issues 17")
    assert not HISTORY.search("fixtures are session-scoped") and not HISTORY.search("an issue")


@pytest.mark.parametrize("page", _pages(), ids=lambda p: p.name)
def test_reference_pages_speak_of_no_sessions_or_issues(page):
    hits = [f"{page.name}:{k}: {line.strip()[:80]}" for k, line in
            enumerate(page.read_text().splitlines(), 1) if HISTORY.search(line)]
    assert not hits, "history belongs in docs/results/ or CHANGELOG.md:\n" + "\n".join(hits)


def test_docstrings_speak_of_no_sessions_or_issues():
    hits = []
    for path in sorted((ROOT / "src").rglob("*.py")):
        for line, text in _docstrings(path):
            for match in HISTORY.finditer(text):
                hits.append(f"{path.relative_to(ROOT)}:{line}: {match.group(0)!r}")
    assert not hits, "docstrings describe the code:\n" + "\n".join(hits)
