"""The one implicit solve shared by every implicit and mixed integrator.

Each method reduces its implicit update to an ``ImplicitProblem``, R(u) = M (u - u_b) - c F(x_b +
alpha u, u, t) = 0 (``problem``), which ``ImplicitSolver`` solves by Newton (``newton``) or by
local/global iterations (``local_global``), with the linear solver a strategy chosen once (``linear``)."""
from .linear.pardiso import PardisoFactor, has_pardiso, serial_openblas
from .problem import ImplicitProblem
from .settings import (JACOBIANS, LINEAR_SOLVERS, NONLINEAR_SOLVERS, SOLVE_KEYS, SOLVE_SCHEMA, NotPositiveDefinite,
                       SolverError, SolveSettings)
from .solver import ImplicitSolver

__all__ = ["ImplicitProblem", "ImplicitSolver", "SolveSettings", "SolverError", "NotPositiveDefinite",
           "SOLVE_KEYS", "SOLVE_SCHEMA", "LINEAR_SOLVERS", "JACOBIANS", "NONLINEAR_SOLVERS", "PardisoFactor",
           "has_pardiso", "serial_openblas"]
