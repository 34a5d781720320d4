"""Timings of the joint NLP (pytest-benchmark): build, cold solve, warm sweep step, scaling.

Each benchmark stores what it measured next to the timing (``benchmark.extra_info``): IPOPT
iterations, status and energy, so ``make_performance_doc.py`` can report them. Assertions
here check correctness only (success, feasibility); targets are compared in the doc, never
asserted (timings are not unit tests).
"""

from __future__ import annotations

import time

import pytest
from conftest import LARGE_SHAPES, N_VALUES, ROUNDS, SCALING_SEEDS

from casadi_uav import Scenario
from casadi_uav.joint import JointNLP, get_solver, solve_joint
from casadi_uav.joint.key import NlpKey


def _scenario(seed: int = 0, **overrides) -> Scenario:
    return Scenario.generate(seed, **overrides)


def _profile(sol) -> dict:
    """Where the last solve's time went (s): IPOPT call, of which NLP callbacks."""
    return {"solve_time": sol.solve_time,
            "ipopt_wall_time": sol.info.get("ipopt_wall_time"),
            "callback_wall_time": sol.info.get("callback_wall_time"),
            "start_strategy": sol.info.get("start_strategy")}


def _first_build(K: int, M: int, N: int) -> float:
    """Wall time of the first build of a shape in this process, s."""
    t0 = time.perf_counter()
    JointNLP(NlpKey.paper(K, M, N))
    return time.perf_counter() - t0


@pytest.mark.parametrize("N", N_VALUES)
def test_build(benchmark, N):
    """Build time of the joint NLP (problem (14)) for K = M = 4."""
    first = _first_build(4, 4, N)
    nlp = benchmark.pedantic(lambda: JointNLP(NlpKey.paper(4, 4, N)), rounds=3, iterations=1)
    benchmark.extra_info.update(K=4, M=4, N=N, kind="build", nx=nlp.layout.nx,
                                first_build_time=first, factor=nlp.factor)


@pytest.mark.parametrize("shape", LARGE_SHAPES, ids=lambda s: "K{}-M{}-N{}".format(*s))
def test_build_large(benchmark, shape):
    """Build time for larger arrays."""
    K, M, N = shape
    first = _first_build(K, M, N)
    nlp = benchmark.pedantic(lambda: JointNLP(NlpKey.paper(K, M, N)), rounds=3, iterations=1)
    benchmark.extra_info.update(K=K, M=M, N=N, kind="build", first_build_time=first,
                                factor=nlp.factor)


def test_cold_solve_paper(benchmark):
    """Cold solve at paper size (solver already built), seed 0, t = 1 s."""
    scenario = _scenario(0)
    get_solver(NlpKey.paper(4, 4, 8))
    get_solver(NlpKey.paper(4, 4, 8, fixed_trajectory=True))
    sol = benchmark.pedantic(lambda: solve_joint(scenario), rounds=ROUNDS, iterations=1,
                             warmup_rounds=1)
    assert sol.status == "success"
    benchmark.extra_info.update(K=4, M=4, N=8, kind="cold_solve", iterations=sol.iterations,
                                energy=sol.energy, status=sol.status,
                                **_profile(sol))


def test_warm_sweep_step(benchmark):
    """One warm-started step of a t_move sweep (t = 1.0 s from the optimum at t = 0.9 s)."""
    base = _scenario(0, t_move=0.9)
    previous = solve_joint(base)
    target = base.replace(t_move=1.0)
    solve_joint(target, warm_start=previous)  # build the warm-start solver outside timing
    sol = benchmark.pedantic(lambda: solve_joint(target, warm_start=previous), rounds=ROUNDS,
                             iterations=1)
    assert sol.ok
    benchmark.extra_info.update(K=4, M=4, N=8, kind="warm_step", iterations=sol.iterations,
                                energy=sol.energy, status=sol.status, **_profile(sol))


@pytest.mark.scaling
@pytest.mark.parametrize("seed", SCALING_SEEDS)
@pytest.mark.parametrize("N", N_VALUES)
def test_solve_scaling_N(benchmark, N, seed):
    """Cold solve for N slots (K = M = 4, T = 60 s), solver built beforehand."""
    scenario = _scenario(seed, N=N)
    get_solver(NlpKey.paper(4, 4, N))
    get_solver(NlpKey.paper(4, 4, N, fixed_trajectory=True))
    sol = benchmark.pedantic(lambda: solve_joint(scenario), rounds=1, iterations=1)
    benchmark.extra_info.update(K=4, M=4, N=N, seed=seed, kind="solve_N",
                                iterations=sol.iterations, energy=sol.energy,
                                status=sol.status, solver_status=sol.solver_status,
                                **_profile(sol))
    assert sol.ok, sol.solver_status


@pytest.mark.parametrize("shape", LARGE_SHAPES, ids=lambda s: "K{}-M{}-N{}".format(*s))
def test_solve_large(benchmark, shape):
    """Cold solve for larger arrays (seed 0)."""
    K, M, N = shape
    scenario = _scenario(0, K=K, M=M, N=N)
    get_solver(NlpKey.paper(K, M, N))
    get_solver(NlpKey.paper(K, M, N, fixed_trajectory=True))
    sol = benchmark.pedantic(lambda: solve_joint(scenario), rounds=1, iterations=1)
    benchmark.extra_info.update(K=K, M=M, N=N, kind="solve_large", iterations=sol.iterations,
                                energy=sol.energy, status=sol.status, **_profile(sol))
    assert sol.ok, sol.solver_status
