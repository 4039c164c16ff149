"""Air drag F = -D c_i (v - v_wind(t)), c_i a per-particle cross-section factor."""
from __future__ import annotations

import numpy as np

from .._checks import number, per_item
from ..errors import SceneError, under_key
from ..keyframes import Keyframes, constant_or_keyframes
from . import _kernels
from .base import Force


def scene_wind(spec: dict, dim: int):
    """The ``wind`` of a scene table: None, a vector, or keyframe rows ``[[t, wx, wy(, wz)], ...]``."""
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
    """F_i = -D c_i (v_i - w(t)) with D in N s/m, c_i a dimensionless cross-section factor per particle
    (paper and leaves catch more air), w a constant or keyframed wind. ``mass_proportional`` multiplies c_i
    by the particle's mass, so D is a rate in 1/s (F = -D m v, as in the benchmark scenes)."""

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
        return cls(spec["D"], scene_wind(spec, system.dim), spec.get("cross_section", 1.0), spec.get("group"),
                   spec.get("mass_proportional", False))

    def bind(self, system):
        super().bind(system)
        dim = system.dim
        self.idx = np.ascontiguousarray(self._indices(system, self.group), dtype=np.int64)
        self.wind = bind_wind(self._wind, dim)
        c = per_item(self._cross, len(self.idx), "cross_section", what="particle")
        if self.mass_proportional:
            c = c * system.mass[self.idx]
        self.coeff = self.D * c

    def add_forces(self, x, v, t, out):
        _kernels.drag_add(v, self.idx, self.coeff, self.wind.value(t), out)

    def jacobian_blocks(self, x, v, t, mode="exact"):
        blocks = -self.coeff[:, None, None] * np.eye(x.shape[1])[None]
        return self.idx, self.idx, None, blocks

    def hessian_bound(self):
        return self.idx, self.idx, None, self.coeff

    def per_particle_rates(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        c = np.zeros(n)
        np.add.at(c, self.idx, self.coeff)
        return np.zeros(n), c

    def describe(self):
        return {"type": self.type_name, "D": self.D, "mass_proportional": self.mass_proportional}
