"""The documentation site (MkDocs with mkdocstrings, mkdocs.yml) builds in strict mode: a link
to a page or an anchor that does not exist, a page left out of the site, or an API reference
to a name that does not exist fails the build, and so this test."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_the_site_builds_strictly(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                           str(tmp_path / "site")], cwd=ROOT, capture_output=True, text=True,
                          timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-4000:]
    api = (tmp_path / "site" / "api" / "experiments" / "index.html").read_text()
    assert "otshare.experiments.report.judge.judge" in api  # the API pages are generated


def test_every_guide_is_in_the_site():
    """A page under docs/ (not the dated reports) that the navigation leaves out is not found
    by a reader of the site."""
    nav = (ROOT / "mkdocs.yml").read_text()
    pages = sorted(p.name for p in (ROOT / "docs").glob("*.md"))
    missing = [p for p in pages if f" {p}" not in nav]
    assert not missing, f"add these pages to mkdocs.yml's nav: {missing}"
