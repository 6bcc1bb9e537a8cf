"""The code passes its linters: ruff with the rule set in pyproject.toml, and pylint's checks
for a statement whose value is discarded (``assert_allclose(a, b) and c`` asserts nothing of c).
"""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TREES = ["solver", "hradviz", "tests", "benchmarks", "docs"]
DISCARDED = ["--disable=all", "--enable=expression-not-assigned,pointless-statement",
             "--score=n", "--persistent=n"]


def run(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """Run ``python -m ARGS`` in cwd, capturing its output."""
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, capture_output=True,
                          text=True, check=False)


def present(trees: list[str]) -> list[str]:
    """The trees of TREES that exist in this checkout."""
    return [tree for tree in trees if (ROOT / tree).exists()]


def test_ruff_passes():
    result = run("ruff", "check", "--no-cache", *present(TREES))
    assert result.returncode == 0, result.stdout + result.stderr


def test_no_statement_discards_its_value():
    result = run("pylint", *DISCARDED, *present(TREES))
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.parametrize("line", [
    "assert_allclose(x, 0) and flag",
    "x == 1",
])
def test_a_discarded_value_is_caught(tmp_path, line):
    """The pylint check fails on the kind of statement it exists for."""
    (tmp_path / "bad.py").write_text(textwrap.dedent(f"""\
        from numpy.testing import assert_allclose
        x, flag = 0, True
        {line}
        """))
    result = run("pylint", *DISCARDED, "bad.py", cwd=tmp_path)
    assert result.returncode != 0 and "bad.py:3" in result.stdout, result.stdout
