"""Run examples/solve_sca.py and examples/compare.py with --quick through subprocess."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Wall-clock cap of one example run, s (a hang guard, not a timing assertion).
SUBPROCESS_TIMEOUT = 300


def run(script: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "examples" / script), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT,
                          check=False)


@pytest.mark.slow
def test_solve_sca_quick_writes_a_feasible_solution(tmp_path):
    out = tmp_path / "sol.json"
    result = run("solve_sca.py", "--seed", "0", "--quick", "--no-plot", "--variant",
                 "conservative", "--out", str(out))
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert data["method"] == "sca-conservative" and data["feasible"] is True
    assert "energy [J]" in result.stdout


@pytest.mark.slow
def test_solve_sca_bad_input_exits_2(tmp_path):
    result = run("solve_sca.py", "--scenario-file", str(tmp_path / "missing.json"), "--no-plot")
    assert result.returncode == 2
    assert "error:" in result.stderr and "missing.json" in result.stderr


@pytest.mark.slow
def test_compare_quick_writes_the_table(tmp_path):
    out = tmp_path / "table.json"
    result = run("compare.py", "--seed", "0", "--quick", "--out", str(out))
    assert result.returncode in (0, 1), result.stderr
    rows = json.loads(out.read_text())["rows"]
    methods = [row["method"] for row in rows]
    assert "sca-paper" in methods and "sca-conservative" in methods
    assert all(row["feasible"] for row in rows if row["method"].startswith("sca"))


@pytest.mark.slow
def test_solve_sca_starts_flag(tmp_path):
    out = tmp_path / "sol.json"
    result = run("solve_sca.py", "--seed", "0", "--quick", "--no-plot", "--starts", "2",
                 "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "start 0:" in result.stdout and "start 1:    random1" in result.stdout
    assert json.loads(out.read_text())["feasible"] is True
    bad = run("solve_sca.py", "--starts", "0", "--no-plot")
    assert bad.returncode == 2 and "--starts" in bad.stderr
