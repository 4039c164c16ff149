"""The work counters of a bound integrator, reported as a value (summary.json, RunResult)."""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace


@dataclass
class StepStats:
    """What stepping cost: force evaluations (each evaluation of the total force, residuals included) and
    the implicit solver's work. ``output_linear_solves`` counts the solves made only to report a state at a
    frame (staggered_implicit_explicit's whole-step velocity), apart from the steps' ``linear_solves``."""

    force_evaluations: int = 0
    newton_iterations: int = 0
    local_global_iterations: int = 0
    linear_solves: int = 0
    linear_iterations: int = 0
    definite_fallbacks: int = 0
    factorizations: int = 0
    output_linear_solves: int = 0

    def count_linear_solve(self, output: bool = False) -> None:
        """Count one linear solve: into ``output_linear_solves`` with ``output``, else ``linear_solves``."""
        if output:
            self.output_linear_solves += 1
        else:
            self.linear_solves += 1

    def copy(self) -> "StepStats":
        """An independent copy of the counters."""
        return replace(self)

    def as_dict(self) -> dict:
        """The counters by name."""
        return asdict(self)
