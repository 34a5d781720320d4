"""Propulsion as a model: the paper's quadratic (12) and the rotary-wing power of Zeng, Xu and
Zhang (IEEE TWC 2019): the evaluator against the published formula, the NLP's expressions and
exact derivatives against the evaluator and CasADi's AD, solves of every joint design."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from problems import paper_key

from casadi_uav import METHODS, Scenario, evaluate, load_scenario, save_scenario
from casadi_uav.joint import JointNLP, casadi_expressions
from casadi_uav.model import hover_energy, rotary_wing_power

#: The evaluator and the NLP's CasADi expressions compute the same numbers in another order.
REL_TOL_EXPRESSIONS = 1e-12
#: Exact derivatives against CasADi's AD.
ABS_TOL_DERIVATIVE = 1e-10
ROTARY = {"model": "rotary-wing"}


def _published_power(V: float) -> float:
    """Zeng, Xu, Zhang (2019), eq. (12), with their Table I, written from the paper's symbols:
    P0 = delta/8 rho s A Omega^3 R^3, Pi = (1 + k) W^1.5 / sqrt(2 rho A)."""
    W, rho, R, A, Omega, U_tip, s, d0, delta, k, v0 = (20.0, 1.225, 0.4, 0.503, 300.0, 120.0,
                                                      0.05, 0.6, 0.012, 0.1, 4.03)
    P0 = delta / 8 * rho * s * A * Omega**3 * R**3
    Pi = (1 + k) * W**1.5 / math.sqrt(2 * rho * A)
    return (P0 * (1 + 3 * V**2 / U_tip**2)
            + Pi * math.sqrt(math.sqrt(1 + V**4 / (4 * v0**4)) - V**2 / (2 * v0**2))
            + 0.5 * d0 * rho * s * A * V**3)


def test_rotary_wing_power_is_the_published_formula():
    sc = Scenario.generate(0, propulsion=ROTARY)
    for V in (0.0, 1.0, 4.03, 10.0, 18.0, 30.0):
        # Table I's P0, Pi rounded to 79.86 W and 88.63 W: 0.005 W of 168.49 W
        assert float(rotary_wing_power(sc.propulsion, V)) == pytest.approx(
            _published_power(V), rel=1e-4)
    assert float(rotary_wing_power(sc.propulsion, 0.0)) == pytest.approx(168.49, abs=1e-9)


def test_evaluator_energy_equals_a_hand_computation():
    """Flights P(d / t) t for each of the N + 1 flights plus hover P(0) T, on a test
    trajectory; the WPT part is the paper's (13)."""
    sc = Scenario.generate(0, propulsion=ROTARY, t_move=2.0)
    rng = np.random.default_rng(3)
    q = rng.uniform(-1, 1, (sc.N, 2))
    P = np.full((sc.N, sc.K), 1e-3)
    X = np.repeat(0.01 * np.eye(sc.M)[None], sc.N, axis=0).astype(complex)
    rep = evaluate(sc, q, P, X)
    path = np.vstack([sc.q_start, q, sc.q_end])
    flights = sum(_published_power(float(np.linalg.norm(b - a)) / sc.t_move) * sc.t_move
                  for a, b in zip(path[:-1], path[1:], strict=True))
    hover = _published_power(0.0) * sc.T
    wpt = sc.slot_time * sc.N * (1 + sc.kappa) * 0.01 * sc.M
    assert rep.hover_energy == pytest.approx(hover, rel=1e-4)
    assert rep.propulsion_energy == pytest.approx(flights + hover, rel=1e-4)
    assert rep.energy == pytest.approx(flights + hover + wpt, rel=1e-4)
    # the quadratic model charges no hover, and its flights are (12)
    quad = evaluate(sc.replace(propulsion=None), q, P, X)
    assert quad.hover_energy == 0.0 == hover_energy(sc.replace(propulsion=None))
    assert quad.propulsion_energy == pytest.approx(
        sc.tau * np.sum(np.diff(path, axis=0) ** 2) / sc.t_move**2, rel=1e-13)


@pytest.mark.parametrize("design", ["full-duplex", "half-duplex", "hybrid"])
def test_nlp_expressions_and_derivatives_of_the_rotary_wing(design, rng):
    sc = Scenario.generate(101, K=3, M=3, N=5, propulsion=ROTARY)
    q = rng.uniform(-1, 1, (sc.N, 2))
    P = rng.uniform(0, 0.1, (sc.N, sc.K))
    V = rng.normal(size=(sc.N, 3, 3)) + 1j * rng.normal(size=(sc.N, 3, 3))
    X = 0.05 * V @ np.conj(np.swapaxes(V, 1, 2))
    extra = {}
    if design == "half-duplex":
        extra = {"alpha": rng.uniform(0.1, 0.9, sc.N)}
    elif design == "hybrid":
        extra = {"fractions": rng.dirichlet(np.ones(3), sc.N)}
    expr, rep = casadi_expressions(sc, q, P, X, **extra), evaluate(sc, q, P, X, **extra)
    assert expr["energy"] == pytest.approx(rep.energy, rel=REL_TOL_EXPRESSIONS)
    assert expr["propulsion_energy"] == pytest.approx(rep.propulsion_energy,
                                                      rel=REL_TOL_EXPRESSIONS)
    nlp = JointNLP(paper_key(3, 3, 5, design=design, propulsion="rotary-wing", factor="full"))
    x = rng.uniform(0.1, 0.9, nlp.layout.nx)
    x[nlp.layout.x_slices["q"]] = rng.uniform(-1, 1, 2 * sc.N)  # flights of both signs
    p = nlp.parameters(sc)
    lam_f, lam_g = 0.7, rng.normal(size=nlp.layout.ng)
    sym = nlp.nlp
    lagrangian = lam_f * sym.f + ca.dot(ca.MX(lam_g), sym.g)
    ref = ca.Function("h", [sym.x, sym.p], [ca.triu(ca.hessian(lagrangian, sym.x)[0])])
    np.testing.assert_allclose(np.array(ca.densify(nlp._hess_lag(x, p, lam_f, lam_g))),
                               np.array(ca.densify(ref(x, p))), rtol=0,
                               atol=ABS_TOL_DERIVATIVE)
    # a flight of length 0 (two equal hover points): gradient and Hessian stay finite
    same = x.copy()
    same[nlp.layout.x_slices["q"]] = 0.0
    grad = ca.Function("g", [sym.x, sym.p], [ca.gradient(sym.f, sym.x)])(same, p)
    assert np.all(np.isfinite(np.array(grad)))
    assert np.all(np.isfinite(np.array(ca.densify(nlp._hess_lag(same, p, lam_f, lam_g)))))


@pytest.fixture(scope="module")
def rotary_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("rotary") / "scenario.json"
    save_scenario(Scenario.generate(0, propulsion=ROTARY), path)
    return path


@pytest.mark.parametrize("method", ["joint", "joint-hd", "joint-hybrid", "benchmark1"])
def test_every_joint_design_solves_a_rotary_wing_scenario_file(rotary_file, method):
    sc = load_scenario(rotary_file)
    assert sc.propulsion.model == "rotary-wing"
    sol = METHODS[method].run(sc)
    assert sol.status == "success"
    rep = evaluate(sc, sol.q, sol.P, sol.X, sol.alpha, sol.fractions)
    assert rep.energy == sol.energy and rep.feasible()
    assert rep.hover_energy == pytest.approx(168.49 * sc.T, rel=1e-12)


def test_the_rotary_wing_optimum_is_no_higher_than_the_benchmarks(rotary_file):
    sc = load_scenario(rotary_file)
    joint = METHODS["joint"].run(sc)
    for name in ("benchmark1", "benchmark2"):
        assert joint.energy <= METHODS[name].run(sc).energy


@pytest.mark.parametrize("method", ["sca-paper", "sca-conservative"])
def test_the_sca_refuses_the_rotary_wing(rotary_file, method):
    with pytest.raises(ValueError, match="rotary-wing"):
        METHODS[method].run(load_scenario(rotary_file))
