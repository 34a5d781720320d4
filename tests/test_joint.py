"""Tests of the joint NLP of problem (14) (casadi_uav.joint)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from problems import paper_key

from casadi_uav import (
    JointOptions,
    Scenario,
    Solution,
    evaluate,
    joint,
    load_solution,
    save_solution,
)
from casadi_uav.joint import factor as factors
from casadi_uav.joint import solver as joint_solver
from casadi_uav.joint.formulation import START_NOISE_POWER, start_power_scale
from casadi_uav.joint.run import JointRun
from casadi_uav.trajectories import benchmark2, straight_line

#: Relative agreement of the CasADi expressions with the NumPy evaluator.
REL_TOL_EXPRESSIONS = 1e-9
#: Absolute floor of derivative comparisons (entries that are 0 up to round-off).
ABS_TOL_DERIVATIVE = 1e-12
#: Largest residual of the lifting equalities y = tr(D X)/c, w = tr(G X) at an encoded point.
ABS_TOL_LIFTING = 1e-9
#: Feasibility tolerance of the evaluator (project standard).
FEAS_TOL = 1e-6
#: Relative agreement of the multiplier-based dE/dR_k with a central finite difference.
REL_TOL_MARGINAL = 1e-3
#: Step of the finite difference in R_k, bit.
FD_STEP_BITS = 0.5
#: Energies that must agree "exactly" between two routes to the same point, J.
ABS_TOL_ENERGY = 1e-9
#: Relative optimality slack allowed when comparing local optima of the same NLP.
REL_TOL_OPTIMUM = 1e-7
#: Seeds of the robustness check and the number of IPOPT successes required.
ROBUSTNESS_SEEDS = range(50)
ROBUSTNESS_MIN_SUCCESS = 50
#: IPOPT iterations of the default start on paper seed 0 must stay below this (measured 38;
#: the fixed-stage pipeline it replaced took 77).
MAX_ITERATIONS_PAPER_SEED0 = 60
#: Relative agreement of the direct start and the fixed-stage fallback on the paper seeds
#: where both reach the same optimum (measured <= 3e-9 on seeds 0-49).
REL_TOL_SAME_OPTIMUM = 1e-6


@pytest.fixture(scope="module")
def paper() -> Scenario:
    return Scenario.generate(0)


@pytest.fixture(scope="module")
def paper_joint(paper) -> Solution:
    return joint.solve_joint(paper)


def _random_decision(scenario: Scenario, rng: np.random.Generator):
    K, M, N = scenario.shape
    q = rng.uniform(-1.5, 1.5, (N, 2))
    P = rng.uniform(0.0, 0.1, (N, K))
    V = rng.normal(size=(N, M, M)) + 1j * rng.normal(size=(N, M, M))
    X = 0.05 * V @ np.conj(np.swapaxes(V, 1, 2))
    return q, P, X


# ------------------------------------------------------------------------ expressions
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_casadi_expressions_equal_evaluator(seed):
    scenario = Scenario.generate(seed + 100)
    q, P, X = _random_decision(scenario, np.random.default_rng(seed))
    expr = joint.casadi_expressions(scenario, q, P, X)
    report = evaluate(scenario, q, P, X)
    np.testing.assert_allclose(expr["bits"], report.bits, rtol=REL_TOL_EXPRESSIONS)
    np.testing.assert_allclose(expr["harvested"], report.harvested, rtol=REL_TOL_EXPRESSIONS)
    assert expr["energy"] == pytest.approx(report.energy, rel=REL_TOL_EXPRESSIONS)
    assert expr["propulsion_energy"] == pytest.approx(report.propulsion_energy,
                                                      rel=REL_TOL_EXPRESSIONS)
    # The bits and harvest above use the lifted y, w (filled by encode from NumPy); the
    # lifting equalities tie them to CasADi's own real-arithmetic tr(A V V^H) from S.
    for name, residual in expr["lifting_residual"].items():
        assert np.max(np.abs(residual)) <= ABS_TOL_LIFTING, name


def test_lifting_residual_detects_a_wrong_covariance():
    """The residual check above can fail: encode X but evaluate CasADi's S of another X."""
    scenario = Scenario.generate(101)
    q, P, X = _random_decision(scenario, np.random.default_rng(5))
    nlp = joint.get_solver(paper_key(*scenario.shape))
    x = nlp.encode(scenario, q, P, X)
    x_other = nlp.encode(scenario, q, P, 2.0 * X)
    s = nlp.layout.x_slices["S"]
    x[s] = x_other[s]  # S of 2X, lifted y, w of X
    g = np.array(nlp._expr(x=x, p=nlp.parameters(scenario))["g"]).ravel()
    gs = nlp.layout.g_slices
    assert np.max(np.abs(g[gs["harvest"]])) > 1e3 * ABS_TOL_LIFTING


@pytest.mark.parametrize("factor", factors.FACTORS)
def test_custom_derivatives_match_casadi_ad(factor):
    """The assembled Jacobian and Hessian equal CasADi's own AD of the same NLP."""
    import casadi as ca

    scenario = Scenario.generate(3, N=5)
    rng = np.random.default_rng(7)
    for fixed in (False, True):
        nlp = joint.JointNLP(paper_key(4, 4, 5, fixed_trajectory=fixed, factor=factor))
        x = rng.uniform(0.1, 1.0, nlp.layout.nx)
        p = nlp.parameters(scenario, rng.uniform(-1, 1, (5, 2)) if fixed else None)
        lam_f, lam_g = 0.7, rng.normal(size=nlp.layout.ng)
        sym = nlp.nlp
        jac_ref = ca.Function("j", [sym.x, sym.p], [ca.jacobian(sym.g, sym.x)])(x, p)
        lagrangian = lam_f * sym.f + ca.dot(ca.MX(lam_g), sym.g)
        hess_ref = ca.Function("h", [sym.x, sym.p],
                               [ca.triu(ca.hessian(lagrangian, sym.x)[0])])(x, p)
        jac = nlp._jac_g(x, p)[1]
        hess = nlp._hess_lag(x, p, lam_f, lam_g)
        np.testing.assert_allclose(np.array(ca.densify(jac)), np.array(ca.densify(jac_ref)),
                                   rtol=REL_TOL_EXPRESSIONS, atol=ABS_TOL_DERIVATIVE)
        np.testing.assert_allclose(np.array(ca.densify(hess)),
                                   np.array(ca.densify(hess_ref)),
                                   rtol=REL_TOL_EXPRESSIONS, atol=ABS_TOL_DERIVATIVE)


def test_default_factor_follows_problem_size():
    small = joint.JointNLP(paper_key(4, 4, 8))
    assert small.factor == "full" and small.formulation.n_s == 2 * 4 * 4
    large = joint.JointNLP(paper_key(4, 4, factors.FULL_FACTOR_MAX_SLOTS + 1))
    assert large.factor == "triangular" and large.formulation.n_s == 4 * 4
    wide = joint.JointNLP(paper_key(3, factors.RANK1_MIN_M, 8))
    assert wide.factor == "rank1" and wide.formulation.n_s == 2 * factors.RANK1_MIN_M - 1
    # the half-duplex formulation has no rank-1 certificate: it keeps the factor by N
    for design in ("half-duplex", "hybrid"):
        nlp = joint.JointNLP(paper_key(3, factors.RANK1_MIN_M, 8, design=design))
        assert nlp.factor == "full"
    with pytest.raises(ValueError, match="unknown factor"):
        joint.JointNLP(paper_key(4, 4, 3, factor="cholesky"))
    with pytest.raises(ValueError, match="unknown factor"):
        JointOptions(factor="cholesky")


@pytest.mark.parametrize("rank", [4, 2, 1, 0])
def test_triangular_factor_is_cholesky_and_exact(rank):
    """_factor("triangular") gives a lower-triangular V with a real diagonal >= 0 and
    V V^H = X, also for rank-deficient X (and X = 0)."""
    rng = np.random.default_rng(rank)
    A = rng.normal(size=(3, 4, rank)) + 1j * rng.normal(size=(3, 4, rank))
    X = A @ np.conj(np.swapaxes(A, 1, 2))
    s = factors.factor_of(X, "triangular")
    assert s.shape == (16, 3)
    positions = factors.factor_positions(4, "triangular")
    for n in range(3):
        full = np.zeros(32)
        full[positions] = s[:, n]
        S = full.reshape(8, 4, order="F")
        V = S[:4] + 1j * S[4:]
        assert np.allclose(V, np.tril(V), atol=0) and np.all(np.diag(V).real >= 0)
        assert np.all(np.diag(V).imag == 0)
    np.testing.assert_allclose(factors.covariance(s, 4, "triangular"), X, atol=ABS_TOL_LIFTING)


def test_factors_reach_the_same_optimum(paper, paper_joint):
    """Both parametrisations of X solve the paper scenario, seed 0, to the same energy."""
    nlp = joint.JointNLP(paper_key(4, 4, 8, factor="triangular"))
    sol = nlp.run(paper, nlp.default_x0(paper, straight_line(paper)))
    assert sol.status == "success"
    assert evaluate(paper, sol.q, sol.P, sol.X).max_violation <= FEAS_TOL
    assert sol.energy == pytest.approx(paper_joint.energy, rel=REL_TOL_SAME_OPTIMUM)


# ------------------------------------------------------------------------ paper scenario
def test_default_start_is_direct_and_short(paper, paper_joint):
    assert paper_joint.info["start_strategy"] == "direct"
    assert paper_joint.status == "success"
    assert paper_joint.iterations <= MAX_ITERATIONS_PAPER_SEED0
    assert "fixed_stage_iterations" not in paper_joint.info
    timing = paper_joint.info
    assert 0.0 <= timing["callback_wall_time"] <= timing["ipopt_wall_time"]


@pytest.mark.parametrize("seed", [0, 10])
def test_direct_start_matches_fixed_stage_pipeline(seed):
    """The fixed-stage pipeline (fallback) reaches the direct start's optimum (or worse)."""
    scenario = Scenario.generate(seed)
    direct = joint.solve_joint(scenario)
    run = JointRun(scenario, JointOptions(), "full-duplex", "joint")
    staged = run.finish(run.fixed_stage(straight_line(scenario), "default"))
    assert staged.status == direct.status == "success"
    assert staged.info["start_strategy"] == "fixed_stage"
    assert staged.iterations > staged.info["fixed_stage_iterations"] > 0
    assert direct.energy <= staged.energy * (1 + REL_TOL_SAME_OPTIMUM)


def test_failed_direct_start_falls_back_to_fixed_stage(paper):
    """When the direct start does not succeed, the fallback runs and iterations add up."""
    sol = joint.solve_joint(paper, ipopt_options={"max_iter": 3})
    assert sol.info["direct_status"] == "Maximum_Iterations_Exceeded"
    # direct (3) + fixed stage (3) + joint from the fixed stage (3)
    assert sol.iterations == 9
    assert sol.status != "success"

@pytest.mark.parametrize("t_move", [0.5, 1.0, 2.0])
def test_joint_beats_both_benchmarks(paper, t_move):
    scenario = paper.replace(t_move=t_move)
    sol = joint.solve_joint(scenario)
    assert sol.status == "success"
    assert sol.method == "joint"
    assert sol.max_violation <= FEAS_TOL
    for name in ("benchmark1", "benchmark2"):
        bench = joint.solve_benchmark(scenario, name)
        assert bench.method == name
        assert bench.status == "success"
        assert sol.energy < bench.energy


def test_paper_solution_fields(paper, paper_joint):
    sol = paper_joint
    assert sol.solver_status == "Solve_Succeeded"
    assert sol.iterations > 0 and sol.build_time > 0 and sol.solve_time > 0
    assert np.all(sol.report.bits >= paper.R * (1 - FEAS_TOL))
    ranks = sol.info["x_rank"]
    assert ranks == factors.numerical_rank(sol.X)
    assert len(ranks) == paper.N and all(0 <= r <= paper.M for r in ranks)
    cost = np.asarray(sol.info["marginal_bit_cost"])
    assert cost.shape == (paper.K,) and np.all(cost >= 0)
    nlp = joint.get_solver(paper_key(*paper.shape))
    assert len(sol.info["nlp_x"]) == nlp.layout.nx
    assert len(sol.info["nlp_lam_g"]) == nlp.layout.ng


def test_marginal_bit_cost_matches_finite_difference(paper, paper_joint):
    cost = joint.marginal_bit_cost(paper_joint)
    for k in range(paper.K):
        energies = []
        for sign in (+1, -1):
            R = paper.R.copy()
            R[k] += sign * FD_STEP_BITS
            sol = joint.solve_joint(paper.replace(R=R), warm_start=paper_joint)
            assert sol.status == "success"
            energies.append(sol.energy)
        fd = (energies[0] - energies[1]) / (2 * FD_STEP_BITS)
        assert cost[k] == pytest.approx(fd, rel=REL_TOL_MARGINAL)


def test_fixed_trajectory_feasible_and_not_better_than_joint(paper, paper_joint):
    for q in (straight_line(paper), benchmark2(paper), paper_joint.q):
        fixed = joint.solve_fixed_trajectory(paper, q)
        assert fixed.status == "success"
        assert fixed.max_violation <= FEAS_TOL
        np.testing.assert_array_equal(fixed.q, q)
        assert fixed.energy >= paper_joint.energy * (1 - REL_TOL_OPTIMUM)


def test_benchmark_energy_equals_fixed_trajectory(paper):
    bench = joint.solve_benchmark(paper, "benchmark2")
    fixed = joint.solve_fixed_trajectory(paper, benchmark2(paper))
    assert bench.energy == pytest.approx(fixed.energy, abs=ABS_TOL_ENERGY)
    with pytest.raises(ValueError, match="unknown benchmark"):
        joint.solve_benchmark(paper, "benchmark3")


# ------------------------------------------------------------------------ build once
def test_one_built_solver_reused_across_seeds():
    first = joint.get_solver(paper_key(4, 4, 8))
    joint.solve_joint(Scenario.generate(11))  # builds the fixed-mode solver if needed
    ipopt = first.solver()[0]
    for seed in (12, 13, 14):
        sol = joint.solve_joint(Scenario.generate(seed))
        assert sol.ok
    # other moving times and physical parameters are NLP parameters too: no rebuild
    for changes in ({"t_move": 2.0}, {"t_move": 0.5, "p_max": 5.0, "R": np.full(4, 200.0)}):
        sol = joint.solve_joint(Scenario.generate(12).replace(**changes))
        assert sol.ok
        assert sol.scenario.t_move == changes["t_move"]
    assert joint.get_solver(paper_key(4, 4, 8)) is first
    assert first.solver()[0] is ipopt


def test_solver_rejects_other_shape():
    nlp = joint.get_solver(paper_key(4, 4, 8))
    with pytest.raises(ValueError, match="does not match"):
        nlp.parameters(Scenario.generate(0, N=6))


# ------------------------------------------------------------------------ warm start
def test_warm_start_sweep_saves_iterations(paper):
    t_values = [0.8, 1.0, 1.2, 1.4]
    cold_iters, warm_iters = 0, 0
    previous = None
    for t in t_values:
        scenario = paper.replace(t_move=t)
        cold = joint.solve_joint(scenario)
        assert cold.status == "success"
        if previous is None:
            previous = cold
            continue
        warm = joint.solve_joint(scenario, warm_start=previous)
        assert warm.status == "success"
        assert warm.info["warm_started"]
        assert warm.energy <= cold.energy * (1 + REL_TOL_OPTIMUM)
        cold_iters += cold.iterations
        warm_iters += warm.iterations
        previous = warm
    assert warm_iters < cold_iters


def test_warm_start_from_loaded_json(paper, paper_joint, tmp_path):
    path = tmp_path / "joint.json"
    save_solution(paper_joint, path)
    loaded = load_solution(path)
    warm = joint.solve_joint(paper, warm_start=loaded)
    assert warm.status == "success"
    assert warm.energy == pytest.approx(paper_joint.energy, rel=REL_TOL_OPTIMUM)
    assert warm.iterations < paper_joint.iterations


# ------------------------------------------------------------------------ multi-start
def test_multistart_never_worse_than_single_start():
    for seed in (0, 5):
        scenario = Scenario.generate(seed)
        single = joint.solve_joint(scenario)
        multi = joint.solve_joint(scenario, starts=3, seed=1)
        assert multi.ok
        assert multi.energy <= single.energy
        assert multi.info["starts"] == 3
        # the random starts were really solved (not just the default start returned): the
        # iterations are the totals of every IPOPT run of the call
        assert multi.iterations > single.iterations
        assert len(multi.info["runs"]) >= 3
        assert multi.iterations == sum(r["iterations"] for r in multi.info["runs"])
    with pytest.raises(ValueError, match="starts"):
        joint.solve_joint(scenario, starts=0)


def test_multistart_is_deterministic():
    scenario = Scenario.generate(2)
    a = joint.solve_joint(scenario, starts=2, seed=3)
    b = joint.solve_joint(scenario, starts=2, seed=3)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.energy == b.energy


# ------------------------------------------------------------------------ failures
def test_planted_failure_is_never_success(paper):
    sol = joint.solve_joint(paper, ipopt_options={"max_iter": 1})
    assert sol.status in ("failed", "feasible")
    assert sol.solver_status == "Maximum_Iterations_Exceeded"
    fixed = joint.solve_fixed_trajectory(paper, straight_line(paper),
                                         ipopt_options={"max_iter": 1})
    assert fixed.status in ("failed", "feasible")
    assert fixed.solver_status == "Maximum_Iterations_Exceeded"


def test_speed_infeasible_trajectory_is_not_feasible():
    """A fixed trajectory that breaks (14d) can never be reported feasible."""
    scenario = Scenario.generate(0, v_max=0.3)
    q = benchmark2(scenario)  # first flight is ~1.25 m > 0.3 m/s * 1 s
    sol = joint.solve_fixed_trajectory(scenario, q)
    assert sol.status == "failed"
    assert sol.report.violations["speed"] > FEAS_TOL


# ------------------------------------------------------------------------ robustness
@pytest.mark.slow
def test_default_start_robust_on_seeds_0_to_49():
    successes, worst = 0, 0.0
    for seed in ROBUSTNESS_SEEDS:
        sol = joint.solve_joint(Scenario.generate(seed))
        successes += sol.solver_status == "Solve_Succeeded"
        if sol.ok:
            worst = max(worst, sol.max_violation)
        assert sol.status in ("success", "failed")
    assert successes >= ROBUSTNESS_MIN_SUCCESS
    assert worst <= FEAS_TOL


def test_solves_from_two_threads_equal_serial_solves():
    """One cached solver shared by threads (e.g. a multi-threaded Dask worker) stays correct."""
    import threading

    seeds = [20, 21, 22, 23]
    serial = {s: joint.solve_joint(Scenario.generate(s)) for s in seeds}
    threaded: dict[int, Solution] = {}

    def work(part):
        for s in part:
            threaded[s] = joint.solve_joint(Scenario.generate(s))

    threads = [threading.Thread(target=work, args=(part,)) for part in (seeds[:2], seeds[2:])]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for s in seeds:
        assert threaded[s].iterations == serial[s].iterations
        np.testing.assert_array_equal(threaded[s].q, serial[s].q)
        np.testing.assert_array_equal(threaded[s].X, serial[s].X)


def test_failed_warm_start_falls_back_to_a_cold_start(paper, paper_joint):
    """A warm start that cannot work (NaN primal vector) still returns the optimum."""
    broken = Solution(scenario=paper, method="joint", q=paper_joint.q, P=paper_joint.P,
                      X=paper_joint.X, converged=True,
                      info=dict(paper_joint.info,
                                nlp_x=[float("nan")] * len(paper_joint.info["nlp_x"])))
    sol = joint.solve_joint(paper, warm_start=broken)
    assert sol.status == "success"
    assert sol.info["warm_start_status"]
    assert sol.energy == pytest.approx(paper_joint.energy, rel=REL_TOL_SAME_OPTIMUM)


def test_solver_with_custom_options_is_built_once():
    """Repeated solves with the same IPOPT options (e.g. the diagnosis' bisection) reuse one
    built IPOPT solver; other options get their own, from the same symbolic NLP."""
    options = {"max_iter": 700}
    joint.solve_joint(Scenario.generate(30), ipopt_options=options)
    nlp = joint.get_solver(paper_key(4, 4, 8))
    built = nlp.solver(options)[0]
    for seed in (31, 32):
        assert joint.solve_joint(Scenario.generate(seed), ipopt_options=dict(options)).ok
    assert nlp.solver(dict(options))[0] is built
    joint.solve_joint(Scenario.generate(31), ipopt_options={"max_iter": 701})
    assert joint.get_solver(paper_key(4, 4, 8)) is nlp  # one structure for every option set
    assert nlp.solver({"max_iter": 701})[0] is not built


def test_solver_caches_are_bounded():
    """At most SOLVERS_PER_NLP option sets per structure and MAX_CACHED_NLPS structures."""
    nlp = joint.JointNLP(paper_key(2, 2, 2))
    first = nlp.solver({"max_iter": 10})[0]
    for i in range(joint_solver.SOLVERS_PER_NLP):
        nlp.solver({"max_iter": 11 + i})
    assert len(nlp._solvers) == joint_solver.SOLVERS_PER_NLP
    assert nlp.solver({"max_iter": 10})[0] is not first  # evicted, built again
    shapes = [(1, 1, n) for n in range(1, joint_solver.MAX_CACHED_NLPS + 2)]
    kept = joint.get_solver(paper_key(*shapes[0]))
    for shape in shapes[1:]:
        joint.get_solver(paper_key(*shape))
    assert len(joint_solver._CACHE) <= joint_solver.MAX_CACHED_NLPS
    assert joint.get_solver(paper_key(*shapes[0])) is not kept


def test_warm_start_from_other_factor_keeps_the_decision(paper, paper_joint):
    """A result whose NLP vectors have another layout (another factor of X) warm-starts
    from its decision (q, P, X) instead of raising."""
    nlp = joint.JointNLP(paper_key(4, 4, 8, factor="triangular"))
    other = nlp.run(paper, nlp.default_x0(paper, straight_line(paper)))
    assert len(other.info["nlp_x"]) != joint.get_solver(paper_key(4, 4, 8)).layout.nx
    sol = joint.solve_joint(paper, warm_start=other)
    assert sol.status == "success"
    assert sol.energy == pytest.approx(paper_joint.energy, rel=REL_TOL_SAME_OPTIMUM)


def test_large_nlp_options_follow_size_and_yield_to_user_options():
    assert "mumps_pivot_order" not in joint.JointNLP(paper_key(4, 4, 8)).ipopt_options()
    big = joint.JointNLP(paper_key(4, 4, 256))
    assert big.layout.nx >= joint_solver.LARGE_NLP_VARIABLES
    assert big.ipopt_options()["mumps_pivot_order"] == joint_solver.LARGE_NLP_IPOPT_OPTIONS[
        "mumps_pivot_order"]
    assert big.ipopt_options({"mumps_pivot_order": 7})["mumps_pivot_order"] == 7


def test_warm_start_of_another_shape_is_a_clear_error(paper):
    other = joint.solve_joint(Scenario.generate(0, N=6))
    with pytest.raises(ValueError, match=r"warm start has P \(6, 4\)"):
        joint.solve_joint(paper, warm_start=other)


# ------------------------------------------------------------------ quadratic forms
#: Relative agreement of the structured and the embedded quadratic forms (round-off only).
REL_TOL_FORMS = 1e-12


@pytest.mark.parametrize("interference", [True, False])
def test_structured_forms_equal_embedded_forms(interference):
    """StructuredForms (H_u, h and coefficients) give the forms, the products E_k S and the
    weighted sum sum_k mu_k E_k of EmbeddedForms (every E_k a parameter), at M = 8."""
    import casadi as ca

    from casadi_uav.joint.forms import EmbeddedForms, StructuredForms

    K, M, N, r = 3, 8, 4, 5
    scenario = Scenario.generate(11, K=K, M=M, N=N)
    outputs = {}
    for cls in (EmbeddedForms, StructuredForms):
        forms = cls(K, M, N, interference)
        entries = forms.parameters()
        cache: dict = {}
        values = [np.asarray(e.value(scenario, cache=cache), float) for e in entries]
        symbols = {e.name: ca.MX.sym(e.name, e.rows) for e in entries}
        S, mu = ca.MX.sym("S", 2 * M, r), ca.MX.sym("mu", forms.n_forms)
        quad, products = forms.build(S, symbols, r)
        fn = ca.Function("f", [S, mu, *symbols.values()],
                         [quad, ca.vec(products), forms.weighted(mu, symbols)])
        rng = np.random.default_rng(3)  # the same S, mu for both
        result = []
        for n in range(N):
            S_n, mu_n = rng.normal(size=(2 * M, r)), rng.normal(size=forms.n_forms)
            q, prod, w = fn(S_n, mu_n, *[v[:, n] for v in values])
            k, i, j = np.meshgrid(np.arange(forms.n_forms), np.arange(2 * M), np.arange(r),
                                  indexing="ij")
            by_kij = np.asarray(prod).ravel()[forms.product_index(k, i, j, r)]
            result.append((np.asarray(q).ravel(), by_kij, np.asarray(w).ravel()))
        outputs[cls.name] = result
    for (q_e, p_e, w_e), (q_s, p_s, w_s) in zip(outputs["embedded"], outputs["structured"],
                                                strict=True):
        scale = np.max(np.abs(p_e))
        np.testing.assert_allclose(q_s, q_e, rtol=REL_TOL_FORMS, atol=REL_TOL_FORMS * scale)
        np.testing.assert_allclose(p_s, p_e, rtol=REL_TOL_FORMS, atol=REL_TOL_FORMS * scale)
        np.testing.assert_allclose(w_s, w_e, rtol=REL_TOL_FORMS,
                                   atol=REL_TOL_FORMS * np.max(np.abs(w_e)))


def test_large_arrays_use_structured_forms():
    from casadi_uav.joint.forms import STRUCTURED_MIN_M

    for M, name in ((STRUCTURED_MIN_M - 1, "embedded"), (STRUCTURED_MIN_M, "structured")):
        assert joint.JointNLP(paper_key(2, M, 3)).formulation.forms.name == name


# ------------------------------------------------------------------ rank-1 certificate
#: Stationarity residual |Z[n] v[n]| / c0 at a converged rank-1 point (round-off of the KKT
#: solve; measured <= 1e-13).
ABS_TOL_STATIONARITY = 1e-8


@pytest.mark.parametrize("seed", [0, 2])
def test_rank1_certificate_is_the_x_gradient_of_the_lagrangian(seed):
    """At a converged rank-1 point, Z[n] v[n] = 0 (stationarity in v) holds only if Z is the
    X-gradient of the Lagrangian, so it checks the formula; Z >= 0 then certifies the point."""
    from casadi_uav.channel import channel_coefficients

    scenario = Scenario.generate(seed, K=3, M=8, N=6)
    sol = joint.solve_joint(scenario)
    assert sol.status == "success" and sol.feasible
    nlp = joint.get_solver(paper_key(3, 8, 6))
    assert nlp.factor == "rank1" and "factor_fallback" not in sol.info
    assert sol.info["rank1_certificate"] >= -JointOptions().rank1_certificate_tol
    lam = np.asarray(sol.info["nlp_lam_g"])
    gs = nlp.layout.g_slices
    K, M, N = scenario.shape
    mu_y = lam[gs["interference"]].reshape(K, N, order="F")
    mu_w = lam[gs["harvest"]].reshape(K, N, order="F")
    c0 = scenario.slot_time * (1 + scenario.kappa) * (
        1.0 + lam[gs["p_max"]] / (scenario.slot_time * scenario.p_max))
    coef = channel_coefficients(scenario)
    Z = (c0[:, None, None] * np.eye(M)
         - np.einsum("kn,nkij->nij", mu_y, coef.interference / coef.noise[:, :, None, None])
         - np.einsum("kn,nkij->nij", mu_w, coef.harvest))
    w, V = np.linalg.eigh(sol.X)
    v = V[:, :, -1] * np.sqrt(np.maximum(w[:, -1], 0.0))[:, None]
    assert np.max(np.linalg.norm(np.einsum("nij,nj->ni", Z, v), axis=1) / c0) \
        <= ABS_TOL_STATIONARITY
    np.testing.assert_allclose(np.linalg.eigvalsh(Z)[:, 0] / c0,
                               nlp.formulation.rank1_certificate(scenario, lam, gs),
                               rtol=1e-9, atol=1e-12)
    # a perturbed multiplier vector breaks stationarity: the check above can fail
    bad = lam.copy()
    bad[gs["harvest"]] *= 1.5
    assert np.min(nlp.formulation.rank1_certificate(scenario, bad, gs)) < -1e-3


def test_failed_rank1_certificate_continues_with_the_triangular_factor():
    scenario = Scenario.generate(1, K=3, M=8, N=6)
    rank1 = joint.solve_joint(scenario)
    sol = joint.solve_joint(scenario, rank1_certificate_tol=-1.0)  # nothing certifies
    assert sol.info["rank1_certificate"] == pytest.approx(rank1.info["rank1_certificate"])
    assert sol.iterations > rank1.iterations  # the triangular solve ran too
    assert sol.status == "success" and sol.energy <= rank1.energy * (1 + REL_TOL_OPTIMUM)


#: Noise powers below the default at which the default start is scaled (section 2.7).
SMALL_NOISE_POWERS = (1e-6, 1e-8)


def test_power_scaling_maps_solutions_between_noise_powers(paper, paper_joint):
    """With the linear harvester, (sigma^2, P, X) -> c (sigma^2, P, X) keeps SINR (9) and the
    bits, scales the energy balance (14b) by c, and only loosens (14c): the evaluator finds the
    scaled optimum feasible with the same bits (the premise of ``start_power_scale``)."""
    c = 1e-6
    small = paper.replace(sigma2=c * paper.sigma2)
    scaled = evaluate(small, paper_joint.q, c * paper_joint.P, c * paper_joint.X)
    assert scaled.feasible
    np.testing.assert_allclose(scaled.bits, paper_joint.report.bits, rtol=REL_TOL_EXPRESSIONS)
    assert scaled.wpt_energy == pytest.approx(c * paper_joint.report.wpt_energy,
                                              rel=REL_TOL_EXPRESSIONS)


def test_default_start_scales_with_the_noise_power(paper):
    assert start_power_scale(paper) == 1.0  # the paper's scenario: unchanged start
    assert start_power_scale(paper.replace(sigma2=10 * START_NOISE_POWER)) == 1.0
    assert start_power_scale(paper.replace(sigma2=1e-8)) == pytest.approx(1e-8 / 0.01)
    logistic = paper.replace(sigma2=1e-8, harvester={"model": "logistic", "a": 150.0,
                                                     "b": 0.014, "p_sat": 0.024})
    assert start_power_scale(logistic) == 1.0


def test_small_noise_power_reaches_the_scaled_optimum(paper, paper_joint):
    """A smaller sigma^2 only enlarges the feasible set, and the scaled paper optimum is
    feasible there (test above): the solve at sigma^2 = 1e-8 W must succeed and end no higher
    than that image or than the optimum at 1e-6 W. An unscaled start ended at 0.328 J
    ("feasible", iteration cap) on this seed."""
    energies = {}
    for sigma2 in SMALL_NOISE_POWERS:
        sol = joint.solve_joint(paper.replace(sigma2=sigma2))
        assert sol.status == "success", (sigma2, sol.solver_status)
        energies[sigma2] = sol.energy
    c = SMALL_NOISE_POWERS[-1] / paper.sigma2
    image = paper_joint.report.propulsion_energy + c * paper_joint.report.wpt_energy
    assert energies[1e-8] <= image * (1 + REL_TOL_OPTIMUM)
    assert energies[1e-8] <= energies[1e-6] * (1 + REL_TOL_OPTIMUM)


# ------------------------------------------------------------------------ units of the NLP
def test_paper_scenarios_keep_the_unscaled_nlp():
    """Scenarios near the paper's keep unit scales (their NLP is the one of before, number
    for number); far ones get powers of 2 that follow sigma^2, the channel and eta."""
    from casadi_uav.joint.parameters import SCALE_DEAD_BAND, TYPICAL_BEAM, nlp_scales

    for seed in range(50):
        assert nlp_scales(Scenario.generate(seed)).unit
    paper = Scenario.generate(0)
    tiny = nlp_scales(paper.replace(sigma2=1e-21))
    assert tiny.power == tiny.beam and math.log2(tiny.power) < -SCALE_DEAD_BAND
    assert math.log2(tiny.power).is_integer()
    # 600 times less harvest: larger beams (where P_max allows them: the unit is at most P_max)
    weak = nlp_scales(paper.replace(eta=1e-3, p_max=1e3))
    assert weak.power == 1.0 and weak.beam > 2.0**SCALE_DEAD_BAND
    capped = nlp_scales(paper.replace(eta=1e-3))  # 600 x 0.58 W > P_max = 10 W: capped
    assert capped.beam <= 2.0 ** math.ceil(math.log2(paper.p_max / TYPICAL_BEAM))


def test_scaled_nlp_is_the_same_problem():
    """The CasADi expressions of a scaled NLP agree with the evaluator (the units are carried
    by the parameters, encode and decode)."""
    from casadi_uav.joint.parameters import nlp_scales

    rng = np.random.default_rng(4)
    for changes in ({"sigma2": 1e-18}, {"eta": 1e-3, "p_max": 1e3}):
        sc = Scenario.generate(2).replace(**changes)
        assert not nlp_scales(sc).unit
        q = rng.uniform(-1, 1, (sc.N, 2))
        P = rng.uniform(0, 1e-3, (sc.N, sc.K)) * min(1.0, sc.sigma2 / 0.01)
        X = np.repeat(0.01 * np.eye(sc.M)[None], sc.N, axis=0).astype(complex)
        expr, rep = joint.casadi_expressions(sc, q, P, X), evaluate(sc, q, P, X)
        np.testing.assert_allclose(expr["bits"], rep.bits, rtol=1e-10)
        np.testing.assert_allclose(expr["harvested"], rep.harvested, rtol=1e-10)
        assert expr["energy"] == pytest.approx(rep.energy, rel=1e-12)
        nlp = joint.get_solver(paper_key(*sc.shape))
        d = nlp.decision(sc, nlp.encode(sc, q, P, X))
        np.testing.assert_allclose(d["P"], P, rtol=1e-15)
        np.testing.assert_allclose(d["X"], X, rtol=1e-12, atol=1e-20)


@pytest.mark.slow
def test_tiny_noise_power_solves_quietly(capfd):
    """sigma^2 = 1e-21 W (the bottom of its range): success with no CasADi warning (the
    unscaled NLP printed thousands of 'NaN detected' lines and stopped at 'feasible')."""
    sol = joint.solve_joint(Scenario.generate(0, sigma2=1e-21))
    assert sol.status == "success"
    assert "WARNING" not in capfd.readouterr().err


# --------------------------------------------------------------------------- tour fallback
def test_tour_orders_and_hover_points():
    """The tour orders are sorted by the length q_ui -> devices -> q_uf (all K! for K = 4);
    the layouts put the slots above the devices as documented."""
    from casadi_uav.trajectories import tour_hover_points, tour_orders

    s = Scenario.generate(0)
    orders = tour_orders(s, 100)
    assert len(orders) == math.factorial(s.K) and len(set(orders)) == len(orders)

    def length(order):
        pts = np.vstack([s.q_start, s.devices[list(order)], s.q_end])
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())

    lengths = [length(o) for o in orders]
    assert lengths == sorted(lengths) and tour_orders(s, 3) == orders[:3]
    order = orders[0]
    pairs = tour_hover_points(s, order, "pairs")  # N = 8, K = 4: two slots per device
    np.testing.assert_array_equal(pairs, s.devices[[order[n // 2] for n in range(s.N)]])
    cycle = tour_hover_points(s, order, "cycle")
    np.testing.assert_array_equal(cycle, s.devices[[order[n % 4] for n in range(s.N)]])
    with pytest.raises(ValueError, match="layout"):
        tour_hover_points(s, order, "zigzag")


def _failing_default(monkeypatch, power_factor=0.999):
    """JointRun.start with the default start made to fail: its upload powers scaled by
    ``power_factor`` (0.999: a near miss, measured 0.06 % of some R_k short; 0: a far miss)."""
    real = JointRun.start
    names = []

    def start(self, q0, name):
        sol = real(self, q0, name)
        names.append(name)
        if name == "default":
            failed = sol.replace(P=power_factor * sol.P)
            assert not failed.ok
            return failed
        return sol

    monkeypatch.setattr(JointRun, "start", start)
    return names


def test_tour_starts_follow_a_failed_start_of_a_hovering_uav(monkeypatch):
    """A UAV that pays for hovering (rotary wing): when the default start finds no verified
    point but comes near (worst violation <= TOUR_FALLBACK_NEAR_MISS), fly-hover starts
    follow, and the first that succeeds ends them; after a far miss, none."""
    from casadi_uav.joint.run import TOUR_FALLBACK_NEAR_MISS, solve_joint_hd
    from casadi_uav.scenario import ZENG_ROTARY_WING

    s = Scenario.generate(0, t_move=1.0, propulsion=dict(ZENG_ROTARY_WING))
    names = _failing_default(monkeypatch)
    sol = solve_joint_hd(s)
    assert sol.status == "success" and sol.info["start"].startswith("tour ")
    assert names[0] == "default" and len(names) == 2  # the first tour start succeeded
    assert sol.report.feasible()  # the evaluator's verdict
    monkeypatch.undo()
    names = _failing_default(monkeypatch, power_factor=0.0)
    far = solve_joint_hd(s)
    assert names == ["default"] and far.status == "failed"
    assert far.max_violation > TOUR_FALLBACK_NEAR_MISS


def test_no_tour_starts_without_a_hover_cost(monkeypatch):
    """The paper's propulsion (12) costs nothing to hover: no tour starts after a near miss
    (the result of the default start stands, here failed)."""
    from casadi_uav.joint.run import TOUR_FALLBACK_NEAR_MISS, solve_joint_hd

    names = _failing_default(monkeypatch)
    sol = solve_joint_hd(Scenario.generate(0, t_move=1.0))
    assert names == ["default"] and sol.status == "failed"
    assert 0 < sol.max_violation <= TOUR_FALLBACK_NEAR_MISS
