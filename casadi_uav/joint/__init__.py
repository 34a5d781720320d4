"""The joint NLP of problem (14): (q, P, X) together, in CasADi, solved by IPOPT (our method).

Modules, one job each (docs/formulation.md, section 2, is the mathematics):

* :mod:`~casadi_uav.joint.formulation` -- the physics of one hover slot, (9), (11), (13),
  (14a)-(14d), and the default start (the paper's full-duplex design);
* :mod:`~casadi_uav.joint.half_duplex` -- the half-duplex baseline's slot (section 7.1);
* :mod:`~casadi_uav.joint.factor` -- the parametrisations X[n] = V V^H;
* :mod:`~casadi_uav.joint.parameters` -- the named, ordered parameter vector p;
* :mod:`~casadi_uav.joint.structure` -- the stage structure every formulation shares (slots,
  running states, trajectory terms);
* :mod:`~casadi_uav.joint.derivatives` -- the exact sparse Jacobian and Hessian;
* :mod:`~casadi_uav.joint.solver` -- build once per shape, cache, run IPOPT;
* :mod:`~casadi_uav.joint.starts` -- :func:`solve_joint`, fixed-trajectory and benchmark
  solves, multi-start and warm starts.
"""

from .solver import JointNLP, casadi_expressions, get_solver
from .starts import (
    marginal_bit_cost,
    solve_benchmark,
    solve_fixed_trajectory,
    solve_joint,
    solve_joint_hd,
)

__all__ = ["solve_joint", "solve_joint_hd", "solve_fixed_trajectory", "solve_benchmark",
           "marginal_bit_cost", "JointNLP", "get_solver", "casadi_expressions"]
