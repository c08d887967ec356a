"""toldesign: joint-tolerance allocation for robot manipulators."""

from .direct import direct_analysis
from .errors import InfeasibleError, InputError, SolverError, ToldesignError, UnboundedError
from .problem import Problem, load_problem
from .robot import Joint, Robot

__all__ = ["InfeasibleError", "InputError", "Joint", "Problem", "Robot", "SolverError",
           "ToldesignError", "UnboundedError", "direct_analysis", "load_problem"]
