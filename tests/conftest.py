"""Fixtures shared by the solver and command-line tests."""
from __future__ import annotations

import pytest

from tests.scenes import BOX_MGF


@pytest.fixture
def box_mgf(tmp_path):
    """``tests.scenes.BOX_MGF`` written as tmp_path/box.mgf; returns its Path."""
    path = tmp_path / "box.mgf"
    path.write_text(BOX_MGF)
    return path
