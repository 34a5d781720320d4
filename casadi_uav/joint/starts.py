"""Solving with the joint NLP: starts, multi-start, warm starts and the fixed-trajectory mode.

* :func:`solve_joint` -- problem (14) in (q, P, X): the default start (straight line,
  X[n] = (START_TRACE_X / M) I, P = START_POWER), a fixed-trajectory first stage only as a
  fallback, optional random extra starts, or a warm start from a previous result;
* :func:`solve_joint_hd` -- the same for the half-duplex baseline (docs/formulation.md,
  section 7.1), method ``"joint-hd"``;
* :func:`solve_fixed_trajectory` -- optimal P and X at a given trajectory;
* :func:`solve_benchmark` -- the benchmark trajectories of Section V at optimal P and X.

A scenario the certified bounds prove infeasible (:mod:`casadi_uav.bounds`) is not solved at
all, by any of these functions: the result is status ``"infeasible"`` with the certified
diagnosis.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..bounds import certified_infeasible
from ..options import JointOptions
from ..scenario import Scenario
from ..solution import Solution
from ..trajectories import TRAJECTORIES, random_trajectory, straight_line
from .formulation import FullDuplex, start_power_scale
from .half_duplex import HalfDuplex
from .solver import DEFAULT_IPOPT_OPTIONS, JointNLP, get_solver
from .structure import Layout

__all__ = ["solve_joint", "solve_joint_hd", "solve_fixed_trajectory", "solve_benchmark",
           "marginal_bit_cost", "BENCHMARKS"]

#: Trace of X[n] given to slots with X[n] = 0 when a joint solve starts from a fixed-trajectory
#: optimum, W, at the default noise power (scaled by ``start_power_scale``).
START_JITTER = 1e-4
#: Jitter of a warm start from a decision only (no NLP vectors), W, at the default noise power
#: (scaled by ``start_power_scale``).
_WARM_JITTER = 1e-6
#: Benchmark trajectories of Section V.
BENCHMARKS = ("benchmark1", "benchmark2")
#: A rank-1 result is certified when the smallest eigenvalue of every slot's X-gradient of
#: the Lagrangian is >= -RANK1_CERTIFICATE_TOL relative (FullDuplex.rank1_certificate);
#: otherwise the triangular factor continues from it (docs/formulation.md, section 2.2).
#: Converged rank-1 points measured between -1.1e-6 and 0 (round-off of the multipliers) on
#: (K, M, N) = (3, 8, 6) seeds 0-5, (8, 8, 32) seeds 0-9 and (16, 16, 32) seed 7.
RANK1_CERTIFICATE_TOL = 1e-5


def _options(options: JointOptions | dict | None, overrides: dict) -> JointOptions:
    if options is None:
        options = JointOptions()
    elif isinstance(options, dict):
        options = JointOptions.from_dict(options)
    elif not isinstance(options, JointOptions):
        raise TypeError(f"options must be JointOptions, a dict or None, got "
                        f"{type(options).__name__}")
    if overrides:
        options = JointOptions.from_dict({**options.to_dict(), **overrides})
    return options


def _nlp(scenario: Scenario, fixed: bool, options: JointOptions,
         formulation: str = FullDuplex.name) -> JointNLP:
    return get_solver(scenario.K, scenario.M, scenario.N, fixed,
                      ipopt_options=options.ipopt_options, factor=options.factor,
                      formulation=formulation, harvester=scenario.harvester.model,
                      reseed=options.reseed)


def marginal_bit_cost(solution: Solution) -> np.ndarray:
    """dE*/dR_k, J/bit: minus the multiplier of (14a) (scaled by 1/R_k) divided by R_k.

    Parameters
    ----------
    solution : Solution
        A joint-NLP result (``info["marginal_bit_cost"]``).

    Returns
    -------
    ndarray, shape (K,), J/bit
    """
    return np.asarray(solution.info["marginal_bit_cost"], float)


# --------------------------------------------------------------------------- warm starts
def _warm_vectors(nlp: JointNLP, scenario: Scenario, warm: Solution,
                  q_fixed: np.ndarray | None):
    """(x0, lam_x0, lam_g0) for ``nlp`` from a previous solution (same or other mode)."""
    K, M, N = nlp.K, nlp.M, nlp.N
    if np.shape(warm.P) != (N, K) or np.shape(warm.X) != (N, M, M):
        raise ValueError(f"warm start has P {np.shape(warm.P)} and X {np.shape(warm.X)}, but "
                         f"the problem has (K, M, N) = {(K, M, N)}: P must be {(N, K)}, "
                         f"X {(N, M, M)}")
    info = warm.info or {}
    x = info.get("nlp_x")
    lam_x = info.get("nlp_lam_x")
    lam_g = info.get("nlp_lam_g")
    src_fixed = bool(info.get("fixed_trajectory", False))
    q_start = warm.q if q_fixed is None else q_fixed
    same_design = (warm.alpha is not None) == (nlp.formulation.name == HalfDuplex.name)
    jitter = _WARM_JITTER * start_power_scale(scenario)
    if x is None or lam_x is None or lam_g is None or not same_design:
        return nlp.encode(scenario, q_start, warm.P, warm.X, jitter=jitter,
                          alpha=warm.alpha), None, None
    x, lam_x, lam_g = (np.asarray(v, float) for v in (x, lam_x, lam_g))
    form = nlp.formulation
    src = Layout(N, src_fixed, form.blocks, form.states, form.outputs)
    if x.size != src.nx or lam_g.size != src.ng:
        # e.g. a result saved by a solver with another factor of X: keep its decision only
        return nlp.encode(scenario, q_start, warm.P, warm.X, jitter=jitter,
                          alpha=warm.alpha), None, None
    if src_fixed == nlp.fixed_trajectory:
        return x, lam_x, lam_g
    nq = 2 * N
    if src_fixed:  # fixed -> joint: insert q, zero multipliers of q and of the speed rows
        q = np.asarray(warm.q, float).T.reshape(-1, order="F")
        return (np.concatenate([q, x]), np.concatenate([np.zeros(nq), lam_x]),
                np.concatenate([lam_g, np.zeros(N + 1)]))
    # joint -> fixed: drop q and the speed rows
    return x[nq:], lam_x[nq:], lam_g[: lam_g.size - (N + 1)]


# --------------------------------------------------------------------------- starts
def _better(a: Solution | None, b: Solution) -> Solution:
    """The better of two results: feasible beats infeasible, then lower energy."""
    if a is None:
        return b
    if b.ok != a.ok:
        return b if b.ok else a
    if not b.ok:
        return b if b.max_violation < a.max_violation else a
    return b if b.energy < a.energy else a


def _combined(best: Solution, parts: list[Solution], **info: Any) -> Solution:
    """``best`` with the iterations and solve times of all ``parts`` added up."""
    return best.replace(iterations=sum(s.iterations for s in parts),
                        solve_time=sum(s.solve_time for s in parts),
                        info={**best.info, **info})


def _certified(sol: Solution, scenario: Scenario, options: JointOptions, formulation: str,
               method: str, q_fixed: np.ndarray | None = None) -> Solution:
    """``sol``, or, when it is a rank-1 result whose certificate fails, the better of it and a
    solve with the triangular factor started from it (iterations and times add up)."""
    certificate = sol.info.get("rank1_certificate")
    if certificate is None or certificate >= -RANK1_CERTIFICATE_TOL:
        return sol
    fixed = q_fixed is not None
    nlp = get_solver(scenario.K, scenario.M, scenario.N, fixed,
                     ipopt_options=options.ipopt_options, factor="triangular",
                     formulation=formulation, harvester=scenario.harvester.model,
                     reseed=options.reseed)
    x0 = nlp.encode(scenario, sol.q, sol.P, sol.X,
                    jitter=START_JITTER * start_power_scale(scenario), alpha=sol.alpha)
    full = nlp.run(scenario, x0, q_fixed=q_fixed, method=method,
                   info={**{k: v for k, v in sol.info.items() if not k.startswith("nlp_")},
                         "factor_fallback": "triangular"})
    return _combined(_better(sol, full), [sol, full], rank1_certificate=certificate)


def _fixed_stage_pipeline(scenario: Scenario, q0: np.ndarray, options: JointOptions,
                          start_name: str, formulation: str = FullDuplex.name,
                          method: str = "joint") -> Solution:
    """Fallback start: fixed-trajectory solve on q0, then the joint NLP from its primal point.

    The joint solve is a cold IPOPT start (no multipliers) from the fixed-trajectory optimum,
    with slots where X[n] = 0 given a small full-rank factor (trace X = START_JITTER W times
    ``start_power_scale``), since
    V = 0 is a degenerate point of X = V V^H. If the fixed stage fails, the joint NLP starts
    from :meth:`JointNLP.default_x0` on q0.
    """
    fixed = solve_fixed_trajectory(scenario, q0, options, formulation=formulation)
    nlp = _nlp(scenario, False, options, formulation)
    info = {"start": start_name, "start_strategy": "fixed_stage",
            "fixed_stage_status": fixed.solver_status,
            "fixed_stage_iterations": fixed.iterations}
    if fixed.ok:
        x0 = nlp.encode(scenario, q0, fixed.P, fixed.X,
                        jitter=START_JITTER * start_power_scale(scenario),
                        alpha=fixed.alpha)
    else:
        x0 = nlp.default_x0(scenario, q0)
    sol = _certified(nlp.run(scenario, x0, info=info, method=method), scenario, options,
                     formulation, method)
    return _combined(sol, [sol, fixed])


def _pipeline(scenario: Scenario, q0: np.ndarray, options: JointOptions,
              start_name: str, formulation: str = FullDuplex.name,
              method: str = "joint") -> Solution:
    """One start: the joint NLP directly from :meth:`JointNLP.default_x0` on q0; only if
    IPOPT does not succeed, the fixed-stage pipeline (:func:`_fixed_stage_pipeline`) too, and
    the better of the two is returned (iterations and solve times add up).

    Measured on seeds 0-49 of the paper scenario (docs/performance.md, "Default start"): the
    direct start needs a median 33 IPOPT iterations, succeeds on 50/50, and its energy is
    never above the pipeline's by more than 3e-9 (relative).
    """
    nlp = _nlp(scenario, False, options, formulation)
    cap = nlp.formulation.direct_max_iter
    limit = options.ipopt_options.get("max_iter", DEFAULT_IPOPT_OPTIONS["max_iter"])
    if cap is not None and cap < limit:  # a shorter first try (see the formulation)
        nlp = _nlp(scenario, False, dataclasses.replace(
            options, ipopt_options={**options.ipopt_options, "max_iter": cap}), formulation)
    sol = nlp.run(scenario, nlp.default_x0(scenario, q0), method=method,
                  info={"start": start_name, "start_strategy": "direct"})
    sol = _certified(sol, scenario, options, formulation, method)
    if sol.status == "success":
        return sol
    fallback = _fixed_stage_pipeline(scenario, q0, options, start_name, formulation, method)
    return _combined(_better(sol, fallback), [sol, fallback], direct_status=sol.solver_status)


def _not_started(scenario: Scenario, method: str, half_duplex: bool = False,
                 q: np.ndarray | None = None) -> Solution:
    """A certified-infeasible scenario: IPOPT is not run (status "infeasible"); the decision
    is q (default the straight line) with P = 0 and X = 0."""
    N, K, M = scenario.N, scenario.K, scenario.M
    q = straight_line(scenario) if q is None else q
    return Solution(scenario=scenario, method=method, q=q,
                    P=np.zeros((N, K)), X=np.zeros((N, M, M), complex),
                    alpha=np.zeros(N) if half_duplex else None,
                    solver_status="not started: certified infeasible")


def _solve(scenario: Scenario, options: JointOptions, warm_start: Solution | None,
           q0: np.ndarray | None, formulation: str, method: str) -> Solution:
    """The joint NLP of one formulation: certified gate, warm or default start, multi-start."""
    if certified_infeasible(scenario):
        return _not_started(scenario, method, formulation == HalfDuplex.name)
    nlp = _nlp(scenario, False, options, formulation)
    if warm_start is not None:
        x0, lam_x0, lam_g0 = _warm_vectors(nlp, scenario, warm_start, None)
        warm = _certified(nlp.run(scenario, x0, lam_x0=lam_x0, lam_g0=lam_g0, method=method,
                                  info={"start": "warm_start"}),
                          scenario, options, formulation, method)
        if warm.status == "success":
            return warm
        # A failed warm start (e.g. a far neighbour in a sweep) must not lose the point: fall
        # back to the default cold start and keep the better result.
        cold = _pipeline(scenario, straight_line(scenario), options, "default", formulation,
                         method)
        cold = cold.replace(info={**cold.info, "warm_start_status": warm.solver_status})
        return _combined(_better(warm, cold), [warm, cold])
    q_default = straight_line(scenario) if q0 is None else np.asarray(q0, float)
    best = _pipeline(scenario, q_default, options, "default" if q0 is None else "q0",
                     formulation, method)
    if options.starts == 1:
        return best
    rng = np.random.default_rng(options.seed)
    runs = [best]
    for i in range(1, options.starts):
        cand = _pipeline(scenario, random_trajectory(scenario, rng), options, f"random_{i}",
                         formulation, method)
        runs.append(cand)
        best = _better(best, cand)
    total_iterations = sum(s.iterations for s in runs)
    total_time = sum(s.solve_time for s in runs)
    return best.replace(info={**best.info, "starts": options.starts,
                              "total_iterations": total_iterations,
                              "total_solve_time": total_time})


# --------------------------------------------------------------------------- public API
def solve_joint(scenario: Scenario, options: JointOptions | dict | None = None, *,
                warm_start: Solution | None = None, q0: np.ndarray | None = None,
                **option_fields: Any) -> Solution:
    """Solve problem (14) jointly in (q, P, X) with IPOPT.

    Parameters
    ----------
    scenario : Scenario
    options : JointOptions or dict, optional
        Solver settings (:class:`casadi_uav.options.JointOptions`; default: its defaults).
    warm_start : Solution, optional
        Previous result (any mode, possibly loaded from JSON): its primal and dual vectors
        start IPOPT in warm-start mode. Ignores ``starts`` and ``q0``. If the warm start does
        not succeed, the default cold start runs too and the better result is returned.
    q0 : ndarray, shape (N, 2), optional
        Initial trajectory of the default start, m (default: the straight line q_ui -> q_uf).
    **option_fields
        Fields of :class:`~casadi_uav.options.JointOptions` overriding ``options``
        (e.g. ``starts=4``, ``ipopt_options={"max_iter": 100}``).

    Returns
    -------
    Solution
        Method ``"joint"``; ``info["start"]`` names the start that won.
    """
    options = _options(options, option_fields)
    return _solve(scenario, options, warm_start, q0, FullDuplex.name, "joint")


def solve_joint_hd(scenario: Scenario, options: JointOptions | dict | None = None, *,
                   warm_start: Solution | None = None, q0: np.ndarray | None = None,
                   **option_fields: Any) -> Solution:
    """Solve the half-duplex baseline jointly in (q, alpha, P, X) with IPOPT.

    Each slot is split into a WPT part alpha[n] T/N (beam X[n], no uploads) and an upload
    part (1 - alpha[n]) T/N (powers P[n], the UAV silent); docs/formulation.md, section 7.1.
    Same starts, multi-start and warm starts as :func:`solve_joint`.

    Parameters
    ----------
    scenario : Scenario
    options : JointOptions or dict, optional
    warm_start : Solution, optional
        A previous result; a full-duplex one is used as a start with alpha = 0.5.
    q0 : ndarray, shape (N, 2), optional
        Initial trajectory of the default start, m.
    **option_fields
        Fields of :class:`~casadi_uav.options.JointOptions` overriding ``options``.

    Returns
    -------
    Solution
        Method ``"joint-hd"``, with ``alpha`` (N,).
    """
    options = _options(options, option_fields)
    return _solve(scenario, options, warm_start, q0, HalfDuplex.name, "joint-hd")


def solve_fixed_trajectory(scenario: Scenario, q: np.ndarray,
                           options: JointOptions | dict | None = None, *,
                           warm_start: Solution | None = None, method: str = "fixed_trajectory",
                           formulation: str = FullDuplex.name,
                           **option_fields: Any) -> Solution:
    """Optimal P and X of problem (14) for a given trajectory q (fixed-trajectory mode).

    Parameters
    ----------
    scenario : Scenario
    q : ndarray, shape (N, 2)
        Hover points, m (must satisfy the speed limit (14d) for a feasible result).
    options : JointOptions or dict, optional
        Only ``ipopt_options`` and ``factor`` apply.
    warm_start : Solution, optional
        Previous result (same trajectory preferred) for a warm start.
    method : str
        Name stored in the returned :class:`Solution`.
    formulation : {"full-duplex", "half-duplex"}
        The design (:data:`casadi_uav.joint.solver.FORMULATIONS`).
    **option_fields
        Fields of :class:`~casadi_uav.options.JointOptions` overriding ``options``.

    Returns
    -------
    Solution
    """
    options = _options(options, option_fields)
    q = np.asarray(q, float)
    if certified_infeasible(scenario):
        return _not_started(scenario, method, formulation == HalfDuplex.name, q)
    nlp = _nlp(scenario, True, options, formulation)
    if warm_start is not None:
        x0, lam_x0, lam_g0 = _warm_vectors(nlp, scenario, warm_start, q)
        sol = nlp.run(scenario, x0, q_fixed=q, lam_x0=lam_x0, lam_g0=lam_g0, method=method,
                      info={"start": "warm_start"})
    else:
        sol = nlp.run(scenario, nlp.default_x0(scenario, q), q_fixed=q, method=method,
                      info={"start": "default"})
    return _certified(sol, scenario, options, formulation, method, q_fixed=q)


def solve_benchmark(scenario: Scenario, name: str, options: JointOptions | dict | None = None,
                    **option_fields: Any) -> Solution:
    """Energy of a benchmark trajectory of Section V with optimal P and X.

    Parameters
    ----------
    scenario : Scenario
    name : {"benchmark1", "benchmark2"}
        Benchmark 1 hovers at the centre [0, 0]; benchmark 2 visits N evenly spaced points
        from [-0.7778, 0] to [0.7778, 0] (:mod:`casadi_uav.trajectories`).
    options : JointOptions or dict, optional
        Only ``ipopt_options`` and ``factor`` apply.
    **option_fields
        Fields of :class:`~casadi_uav.options.JointOptions` overriding ``options``.

    Returns
    -------
    Solution
        Method ``name``; the fixed-trajectory optimum on that trajectory.
    """
    if name not in BENCHMARKS:
        raise ValueError(f"unknown benchmark {name!r}; use one of {BENCHMARKS}")
    return solve_fixed_trajectory(scenario, TRAJECTORIES[name](scenario), options,
                                  method=name, **option_fields)
