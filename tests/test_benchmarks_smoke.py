"""Run every benchmark once at its smallest size, so the benchmark suite cannot rot.

Timings are not asserted (``--benchmark-disable`` runs each benchmark body once).
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.slow
def test_benchmarks_run_at_smallest_size(tmp_path):
    env = dict(os.environ, CASADI_UAV_BENCH_QUICK="1", MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "benchmarks", "-q", "--benchmark-disable", "-p",
         "no:cacheprovider"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=900,
    )
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert " passed" in proc.stdout
