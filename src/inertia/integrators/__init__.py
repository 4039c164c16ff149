"""Time integrators by their public names (the seed's): see ``INTEGRATORS`` and ``make_integrator``."""
from . import explicit, implicit  # noqa: F401  (register the methods)
from .base import ALWAYS, INTEGRATORS, NEVER, Integrator, SolverStats, TestProperties, make_integrator, register

__all__ = ["Integrator", "INTEGRATORS", "make_integrator", "register", "TestProperties", "SolverStats",
           "ALWAYS", "NEVER"]
