"""Fixtures shared by the solver and command-line tests."""
from __future__ import annotations

import functools
import re

import pytest

from tests.scenes import BOX_MGF


@pytest.fixture
def box_mgf(tmp_path):
    """``tests.scenes.BOX_MGF`` written as tmp_path/box.mgf; returns its Path."""
    path = tmp_path / "box.mgf"
    path.write_text(BOX_MGF)
    return path


@pytest.fixture
def bar_counts(monkeypatch, capsys):
    """Every count a tqdm bar printed on stderr: a function of its label returning a list of
    (n, total) int pairs, in order (all of stderr so far, which it consumes).

    The bars (``solver.timing.progress_bar`` imports tqdm when it makes one) print every
    update here (no minimum interval, one step at least), so the last pair is the bar's
    final count.
    """
    import tqdm

    monkeypatch.setattr(tqdm, "tqdm", functools.partial(tqdm.tqdm, mininterval=0, miniters=1))

    def counts(label):
        found = re.findall(rf"{re.escape(label)}:[^|]*\|[^|]*\| *(\d+)/(\d+)",
                           capsys.readouterr().err)
        return [(int(n), int(total)) for n, total in found]
    return counts
