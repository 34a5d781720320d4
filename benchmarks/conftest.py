"""Benchmark configuration: problem sizes, and a quick mode for the smoke test.

Run the full suite (documented in README.md, section "Benchmarks")::

    python -m pytest benchmarks --benchmark-json=results/benchmarks.json
    python benchmarks/make_performance_doc.py results/benchmarks.json

``CASADI_UAV_BENCH_QUICK=1`` keeps only the smallest size of every benchmark (used by
``tests/test_benchmarks_smoke.py`` in the default test run, so the benchmarks cannot rot).
"""

from __future__ import annotations

import os

QUICK = os.environ.get("CASADI_UAV_BENCH_QUICK", "") not in ("", "0")

#: Slot counts of the N-scaling benchmarks (K = M = 4, T = 60 s).
N_VALUES = [8] if QUICK else [8, 16, 32, 64, 128, 256, 512, 1024]
#: (K, M, N) shapes of the larger-array benchmark (the whole-process timings of the same
#: shapes are in benchmarks/scale.py).
LARGE_SHAPES = [(4, 4, 8)] if QUICK else [(8, 8, 32), (16, 16, 32), (8, 8, 128)]
#: Seeds of the scaling benchmarks.
SCALING_SEEDS = [0] if QUICK else [0, 1, 2, 3, 4]
#: Rounds of the repeated (fast, paper-size) timings.
ROUNDS = 2 if QUICK else 20
#: Seeds of the SCA vs joint NLP comparison at paper size.
SCA_SEEDS = [0] if QUICK else [0, 1, 2]


def pytest_configure(config):
    config.addinivalue_line("markers", "scaling: N-scaling benchmark")
