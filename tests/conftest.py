"""Fixtures shared by the tests."""

from pathlib import Path

import pytest

from .helpers import com_offset_m


@pytest.fixture(scope="session")
def a_m() -> float:
    """System COM offset a (m), from the model's own masses."""
    return com_offset_m()


@pytest.fixture(scope="session")
def fault_figures_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder the fault tests (tests/test_fault_*.py) write their figures to, as JSON: one
    per session under pytest's temporary folder, never inside the repository."""
    return tmp_path_factory.mktemp("faults")
