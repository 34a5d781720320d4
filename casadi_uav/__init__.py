"""casadi_uav: energy-efficient data collection and WPT with a MIMO full-duplex UAV.

Reproduces and extends Hou, Yang, Shikh-Bahaei, "Energy-Efficient Data Collection and Wireless
Power Transfer Using A MIMO Full-Duplex UAV": problem (14) solved jointly with CasADi + IPOPT,
and the paper's two-loop SCA (Algorithm 1) with cvxpy + Clarabel. The mathematics, as
implemented, is in docs/formulation.md.

The public API::

    Scenario, load_scenario, save_scenario          # problem data (Section V defaults)
    solve_joint, solve_sca, solve_benchmark         # the methods; METHODS names them all
    Solution, evaluate, save_solution, load_solution  # results, the independent evaluator
    diagnose                                        # why a demand is out of reach
    JointOptions, ScaOptions                        # solver settings
"""

from .diagnosis import diagnose
from .io import load_scenario, load_solution, save_scenario, save_solution
from .joint import solve_benchmark, solve_joint
from .methods import METHODS
from .model import evaluate
from .options import JointOptions, ScaOptions
from .scenario import Scenario
from .solution import Solution

__all__ = [
    "Scenario",
    "Solution",
    "evaluate",
    "load_scenario",
    "save_scenario",
    "load_solution",
    "save_solution",
    "solve_joint",
    "solve_sca",
    "solve_benchmark",
    "diagnose",
    "METHODS",
    "JointOptions",
    "ScaOptions",
]
__version__ = "0.2.0"


def __getattr__(name: str):
    # solve_sca is imported on first use: cvxpy takes about 1.4 s to import, and a process
    # that only runs the joint NLP (the CLI's default) does not need it.
    if name == "solve_sca":
        from .sca import solve_sca

        return solve_sca
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
