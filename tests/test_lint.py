"""``ruff check casadi_uav tests examples benchmarks`` must be clean (config in pyproject.toml)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

ruff_main = pytest.importorskip("ruff.__main__", reason="ruff is not installed (test extra)")

#: Project root (the folder holding pyproject.toml).
ROOT = Path(__file__).resolve().parents[1]
#: Folders linted, as in the engineering standards.
LINTED = ("casadi_uav", "tests", "examples", "benchmarks")


def test_ruff_check_is_clean():
    targets = [name for name in LINTED if (ROOT / name).exists()]
    command = [ruff_main.find_ruff_bin(), "check", "--no-cache", "--output-format=concise",
               *targets]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
