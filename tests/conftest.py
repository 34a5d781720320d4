"""Shared pytest configuration and fixtures (in the style of Sionna's ``test/conftest.py``).

* ``--seed`` sets the seed of every random test (default :data:`DEFAULT_TEST_SEED`);
* an autouse fixture re-seeds Python's and NumPy's global generators before every test, so a
  test that (wrongly) uses global randomness is still deterministic;
* ``rng`` is a fresh ``numpy.random.Generator`` from the fixed seed, per test;
* ``paper_scenario`` is the Section V scenario ``Scenario.generate(0)`` (read-only, shared);
* ``small_scenario`` is a quick K = 2, M = 3, N = 3 scenario for cheap checks;
* ``paper_feasible_point`` is the hand-made feasible point of ``tests/problems.py``;
* ``interactive_signals`` gives a test the signal dispositions of a process started from a
  terminal (SIGINT raises KeyboardInterrupt, SIGTERM and SIGHUP default) and puts the previous
  ones back after it.

The matplotlib backend is set to Agg before any test runs (no window opens; the package itself
never sets a backend).
"""

from __future__ import annotations

import random
import signal
from collections.abc import Iterator

import matplotlib
import numpy as np
import pytest
from problems import hand_feasible_point

from casadi_uav import Scenario

matplotlib.use("Agg")

#: Default seed of the ``rng`` fixture and of the global generators.
DEFAULT_TEST_SEED = 42
#: Seed of the paper scenario fixture (Section V parameters, our own channel draw).
PAPER_SCENARIO_SEED = 0


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--seed", action="store", default=DEFAULT_TEST_SEED, type=int,
                     help=f"Seed of the rng fixture and the global RNGs (default "
                          f"{DEFAULT_TEST_SEED}).")


@pytest.fixture
def seed(request: pytest.FixtureRequest) -> int:
    """The test seed (``--seed``)."""
    return int(request.config.getoption("seed"))


@pytest.fixture(scope="function", autouse=True)
def set_function_random_seed(request: pytest.FixtureRequest) -> None:
    """Re-seed Python's and NumPy's global generators before every test."""
    test_seed = int(request.config.getoption("seed"))
    random.seed(test_seed)
    np.random.seed(test_seed)  # noqa: NPY002 - legacy global state, seeded on purpose


@pytest.fixture
def interactive_signals() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP as a terminal's process has them, for this test only.

    A process started in the background by a non-interactive shell (``cmd &``, ``nohup``)
    inherits SIGINT ignored, and Python then installs no KeyboardInterrupt handler; the
    package keeps an ignored signal ignored (``casadi_uav.interrupts.HeldSignals``), so a
    test that raises SIGINT in-process and expects an interrupt must set the disposition it
    assumes (3 such tests failed with "DID NOT RAISE" in every ``pytest ... &`` run).
    """
    previous = {signum: signal.getsignal(signum)
                for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


@pytest.fixture
def rng(seed: int) -> np.random.Generator:
    """A fresh generator from the fixed test seed (same draws in every run)."""
    return np.random.default_rng(seed)


@pytest.fixture(scope="session")
def paper_scenario() -> Scenario:
    """Section V scenario ``Scenario.generate(0)`` (K = M = 4, N = 8); arrays are read-only."""
    return Scenario.generate(PAPER_SCENARIO_SEED)


@pytest.fixture(scope="session")
def small_scenario() -> Scenario:
    """A small scenario (K = 2, M = 3, N = 3, seed 1) for cheap checks."""
    return Scenario.generate(1, K=2, M=3, N=3)


@pytest.fixture
def paper_feasible_point(paper_scenario: Scenario):
    """:func:`hand_feasible_point` of the paper scenario (fresh, writable arrays)."""
    return hand_feasible_point(paper_scenario)
