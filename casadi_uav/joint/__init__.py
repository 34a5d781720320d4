"""The joint NLP of problem (14): (q, P, X) together, in CasADi, solved by IPOPT (our method).

Modules, one job each (docs/formulation.md, section 2, is the mathematics):

* :mod:`~casadi_uav.joint.formulation` -- one hover slot of every duplex design: the physics
  (9), (11), (13), (14a)-(14d) and the default start;
* :mod:`~casadi_uav.joint.factor` -- the parametrisations X[n] = V V^H;
* :mod:`~casadi_uav.joint.forms` -- the quadratic forms trace(A_k X) of a slot;
* :mod:`~casadi_uav.joint.parameters` -- the named, ordered parameter vector p;
* :mod:`~casadi_uav.joint.structure` -- the stage structure every design shares (slots,
  running states, trajectory terms);
* :mod:`~casadi_uav.joint.derivatives` -- the exact sparse Jacobian and Hessian;
* :mod:`~casadi_uav.joint.solver` -- build once per structure, cache, run IPOPT;
* :mod:`~casadi_uav.joint.run` -- the run flow: :func:`solve_joint`, :func:`solve_joint_hd`,
  :func:`solve_joint_hybrid`, fixed-trajectory and benchmark solves, starts, warm starts.
"""

from .run import (
    JointRun,
    marginal_bit_cost,
    solve_benchmark,
    solve_fixed_trajectory,
    solve_joint,
    solve_joint_hd,
    solve_joint_hybrid,
)
from .solver import JointNLP, casadi_expressions, get_solver

__all__ = ["solve_joint", "solve_joint_hd", "solve_joint_hybrid", "solve_fixed_trajectory",
           "solve_benchmark", "marginal_bit_cost", "JointNLP", "JointRun", "get_solver",
           "casadi_expressions"]
