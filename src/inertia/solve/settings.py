"""How the implicit and mixed methods solve: the settings value, its names and the solver's errors."""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

from ..errors import InertiaError, SceneError

LINEAR_SOLVERS = ("auto", "lu", "pardiso", "cholesky", "cg", "cg_jacobi", "cg_block_jacobi", "cg_amg")
JACOBIANS = ("auto", "exact", "symmetric", "definite")
NONLINEAR_SOLVERS = ("newton", "local_global")
LINE_SEARCHES = ("potential", "residual")


class SolverError(InertiaError):
    """Newton or the linear solver failed; the message says where and what to change."""


class NotPositiveDefinite(ArithmeticError):
    """Cholesky or conjugate gradients met a non-positive pivot or curvature."""


def _scene(schema: dict, default):
    """A SolveSettings field that a scene's [run] table may set, with its JSON Schema."""
    return field(default=default, metadata={"schema": schema})


_COUNT = {"type": "integer", "minimum": 1}


@dataclass(frozen=True)
class SolveSettings:
    """How the implicit and mixed methods solve; the fields made with _scene are the scene's [run] keys."""

    linear_solver: str = _scene({"enum": list(LINEAR_SOLVERS)}, "auto")
    jacobian: str = _scene({"enum": list(JACOBIANS)}, "auto")
    newton_rtol: float = _scene({"type": "number", "exclusiveMinimum": 0}, 1e-8)
    newton_max_iterations: int = _scene(_COUNT, 25)
    #: None: Newton iterates until the relative residual is below newton_rtol. k: at most k iterations per
    #: step, the last one accepted without that test (k = 1: the linearly implicit method). A non-finite
    #: residual or a stall still fails the step.
    newton_fixed_iterations: int | None = _scene(_COUNT, None)
    #: "newton", or "local_global": local_global_iterations iterations u <- u - A^-1 R(u) with the constant
    #: bound A (inertia.solve.local_global), fewer once the relative residual is below newton_rtol
    nonlinear_solver: str = _scene({"enum": list(NONLINEAR_SOLVERS)}, "newton")
    local_global_iterations: int = _scene(_COUNT, 10)
    #: steps L-BFGS remembers in local/global iterations; 0: the plain (projective dynamics) step
    local_global_history: int = _scene({"type": "integer", "minimum": 0}, 5)
    #: block-Jacobi sweeps after each local/global step (inertia.solve.local_global), each kept only where it
    #: lowers |R|; 0: none
    local_global_smoothing: int = _scene({"type": "integer", "minimum": 0}, 0)
    #: particles touching a collider at the step's start solved on its tangent plane, released where the
    #: contact force would pull (inertia.solve.hold); the contact stage still runs after the solve
    contact_in_solve: bool = _scene({"type": "boolean"}, False)
    #: the Coulomb friction of the last step's contacts as a term of the solve (inertia.solve.friction), not
    #: applied again by the contact stage
    friction_in_solve: bool = _scene({"type": "boolean"}, False)
    cg_rtol: float = 1e-12
    cg_max_iterations: int = 2000
    #: a stored factorisation preconditions GMRES on later Jacobians while GMRES needs at most this many
    #: iterations; past it the current Jacobian is factorised afresh. None: 8 with SuperLU, 0 (off) with
    #: PARDISO, whose refactorisation (symbolic analysis kept) is cheaper than the GMRES tries
    reuse_max_iterations: int | None = None
    #: "potential": bisect for the minimum of the incremental potential along the Newton direction;
    #: "residual": Armijo backtracking on |R|
    line_search: str = "potential"

    def __post_init__(self):
        if self.linear_solver not in LINEAR_SOLVERS:
            raise SceneError(f"unknown linear solver {self.linear_solver!r}; choose one of "
                             f"{', '.join(LINEAR_SOLVERS)}", key="run.linear_solver")
        for key, least in (("newton_fixed_iterations", 1), ("local_global_iterations", 1),
                           ("local_global_history", 0), ("local_global_smoothing", 0)):
            k = getattr(self, key)
            if k is None and key == "newton_fixed_iterations":  # unset: Newton converges to newton_rtol
                continue
            if isinstance(k, bool) or not isinstance(k, int) or k < least:
                what = "a positive integer" if least == 1 else f"an integer >= {least}"
                raise SceneError(f"{key} must be {what}, got {k!r}", key=f"run.{key}")
        for key in ("contact_in_solve", "friction_in_solve"):
            if not isinstance(getattr(self, key), bool):
                raise SceneError(f"{key} must be true or false, got {getattr(self, key)!r}", key=f"run.{key}")
        if self.nonlinear_solver not in NONLINEAR_SOLVERS:
            raise SceneError(f"unknown nonlinear solver {self.nonlinear_solver!r}; choose one of "
                             f"{', '.join(NONLINEAR_SOLVERS)}", key="run.nonlinear_solver")
        if self.line_search not in LINE_SEARCHES:
            raise SceneError("line_search must be \"potential\" or \"residual\"", key="run.line_search")
        if self.jacobian not in JACOBIANS:
            raise SceneError(f"jacobian must be one of {', '.join(JACOBIANS)}", key="run.jacobian")
        if self.jacobian == "exact" and self.linear_solver not in ("auto", "lu", "pardiso"):
            raise SceneError("the exact Jacobian is not symmetric: use linear_solver = \"lu\" or \"pardiso\"",
                             key="run.jacobian")

    def updated(self, run: dict) -> "SolveSettings":
        """These settings with those a scene's [run] table (or Simulation's ``solve``) gives; unknown keys are
        errors."""
        for key in run:
            if key not in SOLVE_KEYS:
                raise SceneError(f"unknown solver setting; known: {', '.join(SOLVE_KEYS)}", key=f"run.{key}")
        return replace(self, **run)


#: the solver settings a scene's [run] table (and Simulation's ``solve``) may set
SOLVE_KEYS = tuple(f.name for f in fields(SolveSettings) if "schema" in f.metadata)
SOLVE_SCHEMA = {f.name: f.metadata["schema"] for f in fields(SolveSettings) if "schema" in f.metadata}
