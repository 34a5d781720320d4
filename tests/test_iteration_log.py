"""benchmarks/iteration_log.py: IPOPT's iteration table parsed, progress counted over calls."""

from __future__ import annotations

import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                "benchmarks"))

from iteration_log import parse_ipopt_log, progress  # noqa: E402

#: Two IPOPT calls (a restart after iteration 2), as written with print_level 5.
LOG = """\
This is Ipopt version 3.14.19, running with linear solver MUMPS 5.8.2.

iter    objective    inf_pr   inf_du lg(mu)  ||d||  lg(rg) alpha_du alpha_pr  ls
   0  6.0534146e-01 6.34e-01 1.00e+00   0.0 0.00e+00    -  0.00e+00 0.00e+00   0
   1  1.2000000e+00 1.00e-08 2.00e+00  -1.0 1.07e-01   2.0 1.00e+00 9.28e-02f  1
   2  1.0010000e+00 1.00e-07 2.00e-03 -11.0 1.07e-01  -2.5 1.00e+00 1.00e+00h  1

Number of Iterations....: 2
iter    objective    inf_pr   inf_du lg(mu)  ||d||  lg(rg) alpha_du alpha_pr  ls
   0  1.0010000e+00 1.00e-07 2.00e-03  -8.0 0.00e+00    -  0.00e+00 0.00e+00   0
   1  1.0000500e+00 5.00e-02 1.00e-05  -9.0 1.00e-02    -  1.00e+00 1.00e+00h  1
   2r 1.0000500e+00 1.00e-09 1.00e-05  -9.0 1.00e-02    -  1.00e+00 1.00e+00h  1
   3  1.0000000e+00 1.00e-12 1.00e-12 -11.0 1.00e-05    -  1.00e+00 1.00e+00h  1
"""


def test_parse_counts_iterations_over_calls():
    rows = parse_ipopt_log(LOG)
    assert [r["call"] for r in rows] == [0, 0, 0, 1, 1, 1, 1]
    assert [r["total"] for r in rows] == [0, 1, 2, 2, 3, 4, 5]
    assert rows[1]["lg_rg"] == 2.0 and rows[0]["lg_rg"] is None
    assert rows[1]["step"] == "f" and rows[1]["alpha_pr"] == pytest.approx(0.0928)
    assert rows[5]["restoration"] and not rows[4]["restoration"]


def test_progress_counts_only_feasible_iterates():
    out = progress(parse_ipopt_log(LOG), final=1.0)
    assert out["iterations"] == 5 and out["calls"] == 2 and out["regularised"] == 2
    # 1.001 (2e-7 infeasible) is within 1e-3 at total iteration 2; the iterate at 1.00005
    # is within 1e-4 but infeasible (5e-2), so 1e-4 is first reached by the restoration row
    assert out["first_within_0.001"] == 2
    assert out["first_within_0.0001"] == 4
    assert out["stays_within_0.0001"] == 4
    assert out["stays_within_0.001"] == 4  # the infeasible row at total 3 breaks the run
    # the objective alone: within 1e-3 from total 2 on, within 1e-4 from total 3 on
    assert out["objective_within_0.001"] == 2
    assert out["objective_within_0.0001"] == 3
