"""casadi_uav: energy-efficient data collection and WPT with a MIMO full-duplex UAV.

Reproduces and extends Hou, Yang, Shikh-Bahaei, "Energy-Efficient Data Collection and Wireless
Power Transfer Using A MIMO Full-Duplex UAV": problem (14) solved jointly with CasADi + IPOPT,
and the paper's two-loop SCA (Algorithm 1) with cvxpy + Clarabel.
"""

from .channel import ChannelCoefficients, channel_coefficients
from .io import load_scenario, save_scenario
from .model import Report, evaluate
from .scenario import Scenario
from .solution import Solution

__all__ = [
    "ChannelCoefficients",
    "Report",
    "Scenario",
    "Solution",
    "channel_coefficients",
    "evaluate",
    "load_scenario",
    "save_scenario",
]
__version__ = "0.1.0"
