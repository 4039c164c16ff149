"""Time integrators by their public names (the seed's): see ``INTEGRATORS`` and ``make_integrator``; the
contract a method implements is in [``inertia.integrators.base``][inertia.integrators.base]."""
from . import explicit, implicit  # noqa: F401  (register the methods)
from .base import (ACCELERATION, ALWAYS, H_PREV, INTEGRATORS, NEVER, V_HALF, Integrator, ModelProblemLimits,
                   Parameter, Stepper, StepPath, make_integrator, register)

__all__ = ["Integrator", "Stepper", "StepPath", "Parameter", "ModelProblemLimits", "INTEGRATORS",
           "make_integrator", "register", "ALWAYS", "NEVER", "V_HALF", "ACCELERATION", "H_PREV"]
