"""Shared pytest configuration and fixtures (in the style of Sionna's ``test/conftest.py``).

* ``--seed`` sets the seed of every random test (default :data:`DEFAULT_TEST_SEED`);
* an autouse fixture re-seeds Python's and NumPy's global generators before every test, so a
  test that (wrongly) uses global randomness is still deterministic;
* ``rng`` is a fresh ``numpy.random.Generator`` from the fixed seed, per test;
* ``paper_scenario`` is the Section IV scenario ``Scenario.generate(0)`` (read-only, shared);
* ``small_scenario`` is a quick K = 2, M = 3, N = 3 scenario for cheap checks.
"""

from __future__ import annotations

import random

import numpy as np
import pytest

from casadi_uav import Scenario

#: Default seed of the ``rng`` fixture and of the global generators.
DEFAULT_TEST_SEED = 42
#: Seed of the paper scenario fixture (Section IV parameters, our own channel draw).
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
def rng(seed: int) -> np.random.Generator:
    """A fresh generator from the fixed test seed (same draws in every run)."""
    return np.random.default_rng(seed)


@pytest.fixture(scope="session")
def paper_scenario() -> Scenario:
    """Section IV scenario ``Scenario.generate(0)`` (K = M = 4, N = 8); arrays are read-only."""
    return Scenario.generate(PAPER_SCENARIO_SEED)


@pytest.fixture(scope="session")
def small_scenario() -> Scenario:
    """A small scenario (K = 2, M = 3, N = 3, seed 1) for cheap checks."""
    return Scenario.generate(1, K=2, M=3, N=3)


#: Fraction of P_max used by the charging slot of the hand-made feasible point.
FEASIBLE_CHARGE_FRACTION = 0.9
#: Fraction of the harvested energy the devices spend in the hand-made feasible point.
FEASIBLE_SPEND_FRACTION = 0.5


def hand_feasible_point(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A feasible decision (q, P, X) of (14) built by hand, without any solver.

    Hover points evenly spaced on y = 0 between x = -0.75 m and 0.75 m. Slot 1 only charges:
    X[1] = p I with P_wpt = (1 + kappa) M p = 0.9 P_max (13), P[1] = 0. Slots 2..N only
    upload (X = 0): device k spends half of what it harvested in slot 1, evenly,
    P_k = 0.5 E_k / ((N - 1) T / N), with E_k = (T/N) eta r_k[1] (1 + kappa) p ||h_k[1]||^2 the
    harvested energy (11) for X = p I. Needs N >= 2; whether the bits (14a) suffice depends on
    the scenario (it does, with margin, for the paper scenario).
    """
    N, K, M = scenario.N, scenario.K, scenario.M
    q = np.column_stack([np.linspace(-0.75, 0.75, N), np.zeros(N)])
    p = FEASIBLE_CHARGE_FRACTION * scenario.p_max / ((1.0 + scenario.kappa) * M)
    X = np.zeros((N, M, M), dtype=complex)
    X[0] = p * np.eye(M)
    d2 = np.sum((q[0][None, :] - scenario.devices) ** 2, axis=1)
    r_first = 1.0 / (scenario.L**2 + d2)  # eq. (1)
    harvested = (scenario.slot_time * scenario.eta * r_first * (1.0 + scenario.kappa) * p
                 * np.sum(np.abs(scenario.h[0]) ** 2, axis=1))
    P = np.zeros((N, K))
    P[1:] = FEASIBLE_SPEND_FRACTION * harvested / ((N - 1) * scenario.slot_time)
    return q, P, X


@pytest.fixture
def paper_feasible_point(paper_scenario: Scenario):
    """:func:`hand_feasible_point` of the paper scenario (fresh, writable arrays)."""
    return hand_feasible_point(paper_scenario)
