"""Air drag F = -D c_i (v - v_wind(t)), c_i a per-particle cross-section factor."""
from __future__ import annotations

import numpy as np

from .._checks import number, per_item
from ..errors import SceneError, under_key
from ..keyframes import Keyframes, constant_or_keyframes
from . import _kernels
from .base import Force


def scene_wind(spec: dict, dim: int):
    """The ``wind`` of a scene table: None, a vector, or keyframe rows ``[[t, wx, wy(, wz)], ...]``.

    Args:
        spec: the schema-checked force table (its ``wind`` key read, m/s; keyframe times in s).
        dim: the scene's dimension, 2 or 3.

    Returns:
        None (still air), the vector as given, or a [Keyframes][inertia.keyframes.Keyframes] path.
    """
    wind = spec.get("wind")
    if wind is not None and wind and isinstance(wind[0], list):
        with under_key("wind"):
            wind = Keyframes.from_rows(wind, dim)
    return wind


def bind_wind(wind, dim: int) -> Keyframes:
    """The wind as a path (None: still air), checked against the scene's dimension."""
    path = constant_or_keyframes(np.zeros(dim) if wind is None else wind, dim)
    if path.dim != dim:
        raise SceneError(f"wind must have {dim} components", key="wind")
    return path


class Drag(Force):
    """Air drag F_i = -D c_i (v_i - w(t)) with D in N s/m, c_i a dimensionless cross-section factor per
    particle (paper and leaves catch more air), w a constant or keyframed wind. ``mass_proportional``
    multiplies c_i by the particle's mass, so D is a rate in 1/s (F = -D m v, as in the benchmark scenes).

    It is linear in v (``linear_in_v``) and has no potential energy.

    Args:
        D: the drag coefficient, N s/m (1/s with ``mass_proportional``).
        wind: the wind velocity w, m/s: None (still air), a dim-vector, or a
            [Keyframes][inertia.keyframes.Keyframes] path of it over time.
        cross_section: c_i, dimensionless: one number for all or one per particle of ``group``.
        group: the particles it acts on: a group name, global particle indices, or None for every particle.
        mass_proportional: multiply c_i by each particle's mass, kg.

    Example:
        ```python
        system.add_force(inertia.Drag(0.05, wind=[1.0, 0.0, 0.0]))       # 1 m/s breeze along x
        ```
    """

    type_name = "drag"
    linear_in_v = True

    def __init__(self, D, wind=None, cross_section=1.0, group=None, mass_proportional=False):
        self.D = number(D, "D")
        self._wind = wind
        self._cross = cross_section
        self.group = group
        self.mass_proportional = bool(mass_proportional)

    @classmethod
    def from_scene(cls, spec, system, base_dir=None):
        """A ``type = "drag"`` table: ``D``, ``wind``, ``cross_section``, ``group``, ``mass_proportional``
        (see Force.from_scene)."""
        return cls(spec["D"], scene_wind(spec, system.dim), spec.get("cross_section", 1.0), spec.get("group"),
                   spec.get("mass_proportional", False))

    def bind(self, system):
        """Resolve the group, check the wind and cross-sections, set each particle's D c_i (see Force.bind)."""
        super().bind(system)
        dim = system.dim
        self.idx = np.ascontiguousarray(self._indices(system, self.group), dtype=np.int64)
        self.wind = bind_wind(self._wind, dim)
        c = per_item(self._cross, len(self.idx), "cross_section", what="particle")
        if self.mass_proportional:
            c = c * system.mass[self.idx]
        self.coeff = self.D * c

    def add_forces(self, x, v, t, out):
        """Add -D c_i (v_i - w(t)) to every particle of the group (see Force.add_forces)."""
        _kernels.drag_add(v, self.idx, self.coeff, self.wind.value(t), out)

    def jacobian_blocks(self, x, v, t, mode="exact"):
        """dF/dv = -D c_i I on each particle's diagonal block; dF/dx is zero (see Force.jacobian_blocks)."""
        blocks = -self.coeff[:, None, None] * np.eye(x.shape[1])[None]
        return self.idx, self.idx, None, blocks

    def hessian_bound(self):
        """W_v = D c_i per particle, W_x zero: the bound is exact (see Force.hessian_bound)."""
        return self.idx, self.idx, None, self.coeff

    def per_particle_rates(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """No stiffness; the damping D c_i, N s/m, of each particle (see Force.per_particle_rates)."""
        c = np.zeros(n)
        np.add.at(c, self.idx, self.coeff)
        return np.zeros(n), c

    def describe(self):
        """``{"type": "drag", "D": ..., "mass_proportional": ...}``, as the run's summary lists the forces."""
        return {"type": self.type_name, "D": self.D, "mass_proportional": self.mass_proportional}
