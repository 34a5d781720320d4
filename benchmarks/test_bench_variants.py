"""Timings of the variants (pytest-benchmark): the half-duplex baseline and the logistic
harvester, at paper size and at N = 64.

Cold solves with the solver built beforehand, one scenario per case (seed 0, t = 1 s); the
method's energy, status and iterations go to ``extra_info`` for ``make_performance_doc.py``
(section "Variants"). Only correctness is asserted.
"""

from __future__ import annotations

import pytest
from conftest import QUICK

from casadi_uav import METHODS, Scenario
from casadi_uav.scenario import BOSHKOVSKA_LOGISTIC

#: (method, harvester) pairs: the half-duplex baseline and both designs with the logistic
#: harvester (the FD joint NLP with the linear harvester is in test_bench_joint.py).
VARIANTS = [("joint-hd", "linear"), ("joint", "logistic"), ("joint-hd", "logistic")]
#: Slot counts: paper size and N = 64.
VARIANT_N = [8] if QUICK else [8, 64]


@pytest.mark.parametrize("N", VARIANT_N)
@pytest.mark.parametrize("method, harvester", VARIANTS, ids=lambda v: str(v))
def test_variant_solve(benchmark, method, harvester, N):
    """Cold solve of a variant (its NLP built by a first, untimed solve)."""
    scenario = Scenario.generate(
        0, N=N, harvester=BOSHKOVSKA_LOGISTIC if harvester == "logistic" else None)
    run = METHODS[method]
    run.run(scenario)  # builds the NLP(s) of this shape outside the timing
    sol = benchmark.pedantic(lambda: run.run(scenario), rounds=1 if N > 8 else 3,
                             iterations=1)
    benchmark.extra_info.update(K=4, M=4, N=N, kind="variant", method=method,
                                harvester=harvester, energy=sol.energy, status=sol.status,
                                iterations=sol.iterations)
    # an honest status, never a false success: "feasible" is a verified point at which the
    # solver did not converge (e.g. its iteration cap)
    assert sol.status in ("success", "feasible", "failed")
    if sol.status in ("success", "feasible"):
        assert sol.feasible
