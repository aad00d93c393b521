"""The architecture's import rules (pyproject.toml's import-linter contracts, docs/architecture.md)
hold on this tree, and a deliberate violation of each kind fails them: the check would catch a
new one in CI."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PACKAGES = (
    "spherebench", "sim", "bridge", "groundstation", "bus", "estimator", "protocol", "hardware",
    "firmware_tools",
)  # fmt: skip


def _lint(root: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(Path(sys.executable).parent / "lint-imports"), "--no-cache"],
        cwd=root, capture_output=True, text=True, check=False,
        env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"},
    )  # fmt: skip


def _copy(tmp: Path) -> Path:
    for pkg in PACKAGES:
        shutil.copytree(REPO / pkg, tmp / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", tmp / "pyproject.toml")
    return tmp


def test_the_tree_keeps_every_contract():
    out = _lint(REPO)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "BROKEN" not in out.stdout


@pytest.mark.parametrize(
    ("module", "line", "contract"),
    [
        ("groundstation/app.py", "import sim.twin", "Layers"),
        ("bridge/core.py", "from groundstation import station", "Layers"),
        ("estimator/battery.py", "from sim import battery", "Layers"),
        ("protocol/codec.py", "import socket", "Pure logic"),
        (
            "groundstation/input/base.py",
            "from groundstation.input import keyboard",
            "Input devices",
        ),
    ],
)
def test_a_deliberate_violation_breaks_its_contract(tmp_path, module, line, contract):
    root = _copy(tmp_path)
    path = root / module
    path.write_text(path.read_text() + f"\n\ndef _violation() -> None:\n    {line}\n")
    out = _lint(root)
    assert out.returncode != 0
    broken = [ln for ln in out.stdout.splitlines() if ln.endswith("BROKEN")]
    assert any(contract in ln for ln in broken) or contract in out.stdout.split("Broken")[-1], (
        out.stdout[-3000:]
    )
