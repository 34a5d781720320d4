"""Re-seeding collapsed beams (casadi_uav.joint.reseed)."""

from __future__ import annotations

import numpy as np
import pytest
from problems import paper_key

from casadi_uav import JointOptions, Scenario, joint
from casadi_uav.joint import reseed as reseeding
from casadi_uav.joint.formulation import start_scales
from casadi_uav.joint.parameters import NlpScales, nlp_scales
from casadi_uav.joint.solver import JointNLP, last_progress, stop_reason
from casadi_uav.trajectories import straight_line

#: Residual of the lifting and state rows after a re-seed (they are kept exact; round-off).
ABS_TOL_ROWS = 1e-12
#: Energies of two paths to the same local optimum, relative (IPOPT's tol is 1e-9).
REL_TOL_SAME_OPTIMUM = 1e-8
#: A converged point is a KKT point in X >= 0 when Z[n] >= -this relative in every slot
#: (the rank-1 certificate's tolerance).
CERTIFICATE_TOL = 1e-5
#: N = 64, seed 9: the only draw of N in {32, 64}, seeds 0-11, whose forced-on monitor
#: re-seeds (slot 4 at iteration 56; both paths 79 iterations, energies equal to 1e-12).
RESEEDED_CASE = (64, 9)


@pytest.fixture(scope="module")
def small():
    scenario = Scenario.generate(0, K=4, M=4, N=16)
    nlp = JointNLP(paper_key(4, 4, 16, factor="triangular"))
    return scenario, nlp


def _rows(nlp, scenario, x):
    out = nlp._expr(x=x, p=nlp.parameters(scenario))
    g = np.array(out["g"]).ravel()
    gs = nlp.layout.g_slices
    return {name: g[gs[name]] for name in ("interference", "harvest", "energy")}


def test_default_follows_size_and_design():
    default = reseeding.reseed_default
    assert not default(joint.get_solver(paper_key(4, 4, 8)), None)
    assert not default(joint.get_solver(paper_key(4, 4, 64)), None)
    large = joint.get_solver(paper_key(4, 4, reseeding.RESEED_MIN_SLOTS))
    assert default(large, None) and default(large, True) and not default(large, False)
    assert default(joint.get_solver(paper_key(4, 4, 8)), True)
    # the designs with slot fractions and sampled futures are never watched
    for design in ("half-duplex", "hybrid"):
        assert not default(joint.get_solver(paper_key(4, 4, 8, design=design)), True)
    assert not default(joint.get_solver(paper_key(4, 4, 8, samples=2, shared=1)), True)
    with pytest.raises(ValueError, match="reseed"):
        JointOptions(reseed="yes")


@pytest.mark.parametrize("sigma2", [0.01, 1e-6])
def test_reseeded_point_keeps_lifting_and_state_rows(small, sigma2):
    """Also in a scaled NLP (sigma^2 = 1e-6 W: powers and beams in units of 2^-13 W)."""
    scenario, nlp = small
    scenario = scenario.replace(sigma2=sigma2)
    scales = nlp_scales(scenario)
    assert scales.unit == (sigma2 == 0.01)
    power_scale = start_scales(scenario)[1]
    q = straight_line(scenario)
    start = nlp.formulation.default_decision()
    X = power_scale * start["X"]
    slots = np.array([3, 7])
    X[slots] = 0.0
    x = nlp.encode(scenario, q, power_scale * start["P"], X)
    rng = np.random.default_rng(1)
    lam_g = rng.normal(size=nlp.layout.ng)
    x1 = reseeding.reseeded_x(nlp, scenario, x, lam_g, slots, power_scale, scales=scales)
    before, after = _rows(nlp, scenario, x), _rows(nlp, scenario, x1)
    for name in before:
        assert np.max(np.abs(after[name] - before[name])) <= ABS_TOL_ROWS, name
    X1 = nlp.decision(scenario, x1)["X"]
    Z, _ = nlp.formulation.x_gradient(scenario, lam_g, nlp.layout.g_slices, scales,
                                      slots=slots)
    tau = reseeding.RESEED_TRACE * power_scale  # W
    for i, n in enumerate(slots):
        assert np.trace(X1[n]).real == pytest.approx(tau, rel=1e-12)
        # rank one along the eigenvector of the smallest eigenvalue of Z[n]
        w, U = np.linalg.eigh(Z[i])
        assert np.real(U[:, 0].conj() @ X1[n] @ U[:, 0]) == pytest.approx(tau, rel=1e-9)
    untouched = np.setdiff1d(np.arange(scenario.N), slots)
    np.testing.assert_allclose(X1[untouched], nlp.decision(scenario, x)["X"][untouched],
                               atol=1e-15)
    # the stored energy grew by the extra harvest from the first re-seeded slot on
    E0, E1 = nlp.layout.x_blocks(x)["E"], nlp.layout.x_blocks(x1)["E"]
    assert np.all(E1[:, :slots[0]] == E0[:, :slots[0]])
    assert np.all(E1[:, slots[0]:] >= E0[:, slots[0]:])
    # the monitor's threshold is in the NLP's units: the zeroed slots are off, the others not
    monitor = reseeding.CollapseMonitor(nlp.formulation, nlp.layout, scenario, scales,
                                        power_scale)
    S = nlp.layout.x_blocks(x)["S"]
    off = np.flatnonzero(np.sum(S**2, axis=0) < monitor.off)
    assert off.tolist() == slots.tolist()


def test_monitor_needs_a_collapsed_slot_that_should_charge(small):
    scenario, nlp = small
    q = straight_line(scenario)
    start = nlp.formulation.default_decision()
    X = start["X"].copy()
    X[5] = 0.0
    x = nlp.encode(scenario, q, start["P"], X)
    gs = nlp.layout.g_slices
    lam_g = np.zeros(nlp.layout.ng)
    monitor = reseeding.CollapseMonitor(nlp.formulation, nlp.layout, scenario, NlpScales(), 1.0)
    assert not monitor.check(x, lam_g)  # Z = c0 I: charging would not pay
    # a large multiplier of slot 5's harvest rows (and of slot 6's, whose beam is on) makes
    # Z negative along the channels
    K = scenario.K
    harvest = np.arange(gs["harvest"].start, gs["harvest"].stop).reshape(K, scenario.N,
                                                                         order="F")
    lam_g[harvest[:, 5]] = 1e3
    lam_g[harvest[:, 6]] = 1e3
    assert not monitor.check(x, lam_g)  # once is not enough (RESEED_PERSIST = 2)
    assert monitor.check(x, lam_g)
    assert monitor.flagged.tolist() == [5]
    monitor.reset(active=False)
    assert not monitor.check(x, lam_g) and monitor.flagged is None


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_screened_check_equals_the_eigenvalues_of_the_x_gradient(small, seed):
    """CollapseMonitor.should_charge (Gershgorin screen, then eigenvalues) decides exactly as
    the smallest eigenvalue of FullDuplex.x_gradient would, on multipliers that make about
    half of the slots want a beam."""
    scenario, nlp = small
    monitor = reseeding.CollapseMonitor(nlp.formulation, nlp.layout, scenario, NlpScales(), 1.0)
    rng = np.random.default_rng(seed)
    lam_g = rng.normal(scale=1.0, size=nlp.layout.ng)
    slots = np.arange(scenario.N)
    Z, c0 = nlp.formulation.x_gradient(scenario, lam_g, nlp.layout.g_slices, NlpScales())
    expected = np.linalg.eigvalsh(Z)[:, 0] / c0 < -reseeding.RESEED_CERTIFICATE
    assert 0 < expected.sum() < scenario.N  # both answers occur
    np.testing.assert_array_equal(monitor.should_charge(lam_g, slots), expected)


def test_reseeded_solve_reaches_the_same_kkt_point():
    N, seed = RESEEDED_CASE
    scenario = Scenario.generate(seed, K=4, M=4, N=N)
    watched = joint.solve_joint(scenario, reseed=True)
    plain = joint.solve_joint(scenario, reseed=False)
    assert watched.info["reseeds"] and "reseeds" not in plain.info
    first = watched.info["reseeds"][0]
    assert 0 < first["iteration"] < watched.iterations and first["slots"]
    assert watched.status == plain.status == "success"
    assert watched.info["stopped_by"] == "converged"
    assert watched.energy == pytest.approx(plain.energy, rel=REL_TOL_SAME_OPTIMUM)
    nlp = joint.get_solver(paper_key(4, 4, N))
    Z, c0 = nlp.formulation.x_gradient(scenario, watched.info["nlp_lam_g"],
                                       nlp.layout.g_slices)
    assert np.min(np.linalg.eigvalsh(Z)[:, 0] / c0) >= -CERTIFICATE_TOL


def test_stop_reason_and_last_progress():
    assert stop_reason("Solve_Succeeded") == "converged"
    assert stop_reason("Maximum_Iterations_Exceeded") == "iteration cap"
    assert stop_reason("Restoration_Failed") == "Restoration_Failed"
    progress = last_progress([4.0, 2.0, 1.0, 1.0], 5)
    assert progress == {"iterations_per_entry": 5, "relative_decrease": [1.0, 1.0, 0.0]}
    assert len(last_progress(list(np.linspace(2.0, 1.0, 50)))["relative_decrease"]) == 10


def test_capped_solve_reports_how_it_stopped():
    scenario = Scenario.generate(0)
    nlp = joint.get_solver(paper_key(4, 4, 8))
    capped = nlp.run(scenario, nlp.default_x0(scenario, straight_line(scenario)),
                     ipopt_options={"max_iter": 12})
    assert capped.info["stopped_by"] == "iteration cap" and capped.iterations == 12
    # the objective is recorded at iterations 0, 5, 10 (the callback's step)
    progress = capped.info["last_progress"]
    assert progress["iterations_per_entry"] == 5 and len(progress["relative_decrease"]) == 2
    assert "last_progress" not in joint.solve_joint(scenario).info
