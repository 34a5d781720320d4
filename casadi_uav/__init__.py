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

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # for type checkers and readers; at run time, __getattr__ below
    from .diagnosis import diagnose
    from .io import load_scenario, load_solution, save_scenario, save_solution
    from .joint import solve_benchmark, solve_joint
    from .methods import METHODS
    from .model import evaluate
    from .options import JointOptions, ScaOptions
    from .sca import solve_sca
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
    """The public API, imported on first use (PEP 562).

    ``import casadi_uav`` imports nothing heavy, so that the command line's entry point
    (:mod:`casadi_uav.launch`) has its interrupt handlers in place before NumPy, CasADi and
    cvxpy are imported; ``from casadi_uav import Scenario`` and ``casadi_uav.Scenario`` work
    as usual.
    """
    if name == "Scenario":
        from .scenario import Scenario as value
    elif name == "Solution":
        from .solution import Solution as value
    elif name == "evaluate":
        from .model import evaluate as value
    elif name in ("load_scenario", "save_scenario", "load_solution", "save_solution"):
        from . import io

        value = getattr(io, name)
    elif name in ("solve_joint", "solve_benchmark"):
        from . import joint

        value = getattr(joint, name)
    elif name == "solve_sca":  # cvxpy takes about 1.4 s to import
        from .sca import solve_sca as value
    elif name == "diagnose":
        from .diagnosis import diagnose as value
    elif name == "METHODS":
        from .methods import METHODS as value
    elif name in ("JointOptions", "ScaOptions"):
        from . import options

        value = getattr(options, name)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
