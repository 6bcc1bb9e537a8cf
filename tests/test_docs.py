"""The repository carries its own account: docs/design.md exists, nothing cites a design file
outside the tree, and every relative link in the README and docs/ names a file that exists."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Written in two parts so that this file does not cite it either.
OUTSIDE_DESIGN = "DESIGN" + ".md"
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def tracked_files() -> list[Path]:
    """Files of the checkout (git's list where there is one, else every file under ROOT)."""
    try:
        names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                               check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        return [p for p in ROOT.rglob("*") if p.is_file() and ".git" not in p.parts]
    return [ROOT / name for name in names if (ROOT / name).is_file()]


def markdown_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_design_document_exists():
    text = (ROOT / "docs" / "design.md").read_text()
    for concept in ("importance", "duality", "cluster", "normalis", "final gather", "path trac"):
        assert concept in text.lower(), concept


def test_nothing_cites_a_design_file_outside_the_repository():
    citing = [str(p.relative_to(ROOT)) for p in tracked_files()
              if p.suffix in {".py", ".md", ".toml", ".txt", ".cfg"}
              and OUTSIDE_DESIGN in p.read_text(errors="replace")]
    assert citing == []


@pytest.mark.parametrize("page", markdown_files(), ids=lambda p: p.name)
def test_relative_links_resolve_inside_the_repository(page):
    links = [m for m in LINK.findall(page.read_text()) if "://" not in m]
    missing = [m for m in links if not (page.parent / m).resolve().is_relative_to(ROOT)
               or not (page.parent / m).exists()]
    assert missing == []
