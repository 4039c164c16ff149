"""Aerodynamic drag on a surface: per triangle (3-D) or per segment (2-D), proportional to its area.

For an element with area A (length in 2-D), unit normal n and relative velocity w = mean(v of its vertices)
- wind(t), the force is

    F = -A (C_n (w . n) n + C_t (w - (w . n) n)),

shared equally by its k vertices (k = 3 triangles, 2 segments). C_n and C_t are pressures per speed,
N s/m^3 (Pa per m/s); in 2-D a scene is a slice 1 m deep, so F is per metre of depth. Refining a cloth keeps
its total area, so it keeps the total force: the seed's cross-section made exact. F = -dP/dv with the
Rayleigh function P = 1/2 sum_e A w^T (C_t I + (C_n - C_t) n n^T) w >= 0: dissipative, no potential.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._checks import number
from ..errors import SceneError
from .base import Force
from .drag import bind_wind, scene_wind

#: the rotation by +90 degrees that turns a 2-D segment's direction into its normal
_QUARTER = np.array([[0.0, -1.0], [1.0, 0.0]])


def quad_triangles(quads: np.ndarray) -> np.ndarray:
    """(2Q, 3) triangles of quads (Q, 4) with corners in order round each: (q0, q1, q2) and (q0, q2, q3)."""
    quads = np.asarray(quads, dtype=np.int64).reshape(-1, 4)
    return np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def _cross_matrices(e: np.ndarray) -> np.ndarray:
    """[e]_x for each row of e (m, 3): the matrix with [e]_x b = e x b."""
    z = np.zeros(len(e))
    return np.stack([np.stack([z, -e[:, 2], e[:, 1]], -1), np.stack([e[:, 2], z, -e[:, 0]], -1),
                     np.stack([-e[:, 1], e[:, 0], z], -1)], 1)


def area_vectors(x: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """N = A n per element: 1/2 (x1 - x0) x (x2 - x0) for triangles, R90 (x1 - x0) for 2-D segments.

    Args:
        x: Positions (m), shape (N, dim).
        elements: Vertex indices, (m, 3) triangles or (m, 2) segments.

    Returns:
        The area vectors (m^2 in 3-D, m in 2-D), shape (m, dim).
    """
    if elements.shape[1] == 3:
        return 0.5 * np.cross(x[elements[:, 1]] - x[elements[:, 0]], x[elements[:, 2]] - x[elements[:, 0]])
    return (x[elements[:, 1]] - x[elements[:, 0]]) @ _QUARTER.T


def area_vector_derivatives(x: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """dN/dx_j, shape (m, k, dim, dim): 1/2 [e_j]_x with e_j the edge opposite vertex j (x2 - x1, x0 - x2,
    x1 - x0) for triangles; -R90 and R90 for segments. ``x`` (m) and ``elements`` as for ``area_vectors``.
    """
    if elements.shape[1] == 3:
        p = x[elements]
        edges = (p[:, 2] - p[:, 1], p[:, 0] - p[:, 2], p[:, 1] - p[:, 0])
        return np.stack([0.5 * _cross_matrices(e) for e in edges], 1)
    out = np.empty((len(elements), 2, 2, 2))
    out[:, 0], out[:, 1] = -_QUARTER, _QUARTER
    return out


class AeroDrag(Force):
    """Drag on the faces of a cloth (3-D) or the segments of a chain (2-D), per element area.

    F = -A (C_n (w . n) n + C_t (w - (w . n) n)) per element, w its velocity relative to the wind, shared by its
    vertices (the module docstring has the law).

    The elements: explicit ``triangles`` (3-D) or ``segments`` (2-D), particle indices local to ``group``
    (global when there is no group); else, in 3-D, the system's faces (a grid's quads, two triangles each)
    whose corners all lie in ``group`` (every face when there is none), and in 2-D the group's consecutive
    particles (a chain's segments). Linear in v; dF/dx is the area and normal's dependence on positions, the
    position derivative of a damping law, so the symmetric and definite Jacobians leave it out. There is no
    constant Hessian bound (the area grows as the cloth stretches), so local/global iterations refuse it.

    Args:
        normal_drag: C_n, N s/m^3 (Pa per m/s): air pushing on the face.
        tangent_drag: C_t, N s/m^3: air sliding along it.
        wind: the wind velocity, m/s: a vector or a Keyframes path; default still air.
        group: the group whose faces (or, in 2-D, consecutive particles) feel it.
        triangles: explicit (T, 3) particle indices (3-D).
        segments: explicit (S, 2) particle indices (2-D; the force is then per metre of depth).
    """

    type_name = "aerodynamic"
    linear_in_v = True

    def __init__(self, normal_drag, tangent_drag=0.0, wind=None, group=None, triangles=None, segments=None):
        self.normal_drag = number(normal_drag, "normal_drag")
        self.tangent_drag = number(tangent_drag, "tangent_drag")
        self._wind = wind
        self.group = group
        self._triangles = triangles
        self._segments = segments

    @classmethod
    def from_scene(cls, spec, system, base_dir=None):
        """The drag of a ``[[forces]]`` table ``spec`` in ``system`` (see Force.from_scene; ``base_dir`` unused)."""
        return cls(spec["normal_drag"], spec.get("tangent_drag", 0.0), scene_wind(spec, system.dim),
                   spec.get("group"), spec.get("triangles"), spec.get("segments"))

    def bind(self, system):
        """Resolve the wind and the elements on ``system`` (see Force.bind)."""
        super().bind(system)
        dim = system.dim
        self.wind = bind_wind(self._wind, dim)
        self.elements = self._elements(system)
        m, k = self.elements.shape
        self.k = k
        area = np.linalg.norm(area_vectors(system.x0, self.elements), axis=1)
        if np.any(area == 0.0):
            bad = int(np.argmax(area == 0.0))
            raise SceneError(f"element {bad} (particles {self.elements[bad].tolist()}) has zero area at the "
                             f"start", key=self._list_key() if self._given() is not None else "group")
        self.initial_area = area
        # vertex-element incidence with weight 1/k: gathers the mean velocity, spreads F/k to the vertices
        self._share = sp.csr_matrix((np.full(m * k, 1.0 / k), (self.elements.ravel(), np.repeat(np.arange(m), k))),
                                    shape=(system.n, m))
        self._share_t = self._share.T.tocsr()
        self.rows = np.ascontiguousarray(np.repeat(self.elements, k, axis=1).ravel())
        self.cols = np.ascontiguousarray(np.tile(self.elements, (1, k)).ravel())

    def _given(self):
        """The explicit element list for this dimension, or None."""
        return self._triangles if self.system.dim == 3 else self._segments

    def _list_key(self) -> str:
        return "triangles" if self.system.dim == 3 else "segments"

    def _elements(self, system) -> np.ndarray:
        dim, key = system.dim, self._list_key()
        other = self._segments if dim == 3 else self._triangles
        if other is not None:
            raise SceneError(f"{'segments are' if dim == 3 else 'triangles are'} for "
                             f"{'2-D' if dim == 3 else '3-D'} scenes; a {dim}-D scene takes {key}",
                             key="segments" if dim == 3 else "triangles")
        group = None if self.group is None else self._indices(system, self.group)
        given = self._given()
        k = dim
        if given is not None:
            local = np.asarray(given, dtype=np.int64)
            if local.ndim != 2 or local.shape[1] != k or len(local) == 0:
                raise SceneError(f"must be a list of {k} particle indices per element", key=key)
            bound = system.n if group is None else len(group)
            if local.min() < 0 or local.max() >= bound:
                raise SceneError(f"particle index out of range for {bound} particles"
                                 + ("" if group is None else f" of group {self.group!r}"), key=key)
            elements = local if group is None else group[local]
        elif dim == 3:
            quads = system.faces
            if group is not None:
                quads = quads[np.all(np.isin(quads, group), axis=1)]
            elements = quad_triangles(quads)
            if len(elements) == 0:
                where = "the scene has no faces" if group is None else f"group {self.group!r} has no faces"
                raise SceneError(f"{where} (a [[grid]] records its quads); name a grid's group or give "
                                 f"triangles", key="group" if group is not None else key)
        else:
            if group is None:
                raise SceneError("in 2-D, name a chain's group (its consecutive particles are the segments) "
                                 "or give segments", key="group")
            if len(group) < 2:
                raise SceneError(f"group {self.group!r} has one particle: no segment", key="group")
            elements = np.column_stack([group[:-1], group[1:]])
        elements = np.ascontiguousarray(elements, dtype=np.int64)
        for a in range(k):
            for b in range(a + 1, k):
                same = elements[:, a] == elements[:, b]
                if np.any(same):
                    raise SceneError(f"element {int(np.argmax(same))} repeats a particle", key=key)
        return elements

    # ---- the law ------------------------------------------------------------------------------------------
    def _state(self, x, v, t):
        """Per element: area A, unit normal n (zero where A = 0), relative velocity w = mean v - wind."""
        N = area_vectors(x, self.elements)
        A = np.linalg.norm(N, axis=1)
        n = N / np.where(A > 0, A, 1.0)[:, None]
        w = self._share_t @ v - self.wind.value(t)
        return A, n, w

    def element_forces(self, x, v, t) -> np.ndarray:
        """F per element (N), shape (m, dim), before it is shared by the vertices.

        ``x`` (m), ``v`` (m/s), ``t`` (s) as for ``add_forces``.
        """
        A, n, w = self._state(x, v, t)
        wn = np.einsum("md,md->m", w, n)
        return -A[:, None] * (self.tangent_drag * w + (self.normal_drag - self.tangent_drag) * wn[:, None] * n)

    def add_forces(self, x, v, t, out):
        """Add the drag at ``x``, ``v``, ``t`` into ``out``, shared by the vertices (see Force.add_forces)."""
        out += self._share @ self.element_forces(x, v, t)

    def jacobian_blocks(self, x, v, t, mode="exact"):
        """Blocks at (vertex i, vertex j) of each element, k^2 per element, i-major.

        dF_i/dv_j = -(A/k^2) (C_t I + (C_n - C_t) n n^T), the same for every pair of the element.
        dF_i/dx_j = (1/k) dF/dN dN/dx_j with N = A n and
        dF/dN = -(C_t w n^T + (C_n - C_t) (n w^T + (w . n) (I - n n^T))); "exact" mode only."""
        A, n, w = self._state(x, v, t)
        m, k, dim = len(A), self.k, x.shape[1]
        cn, ct = self.normal_drag, self.tangent_drag
        eye = np.eye(dim)[None]
        nn = n[:, :, None] * n[:, None, :]
        bv = -(A / k**2)[:, None, None] * (ct * eye + (cn - ct) * nn)
        bv = np.broadcast_to(bv[:, None], (m, k * k, dim, dim)).reshape(-1, dim, dim)
        bx = None
        if mode == "exact":
            wn = np.einsum("md,md->m", w, n)
            dF_dN = -(ct * w[:, :, None] * n[:, None, :]
                      + (cn - ct) * (n[:, :, None] * w[:, None, :] + wn[:, None, None] * (eye - nn)))
            per_vertex = np.einsum("mab,mjbc->mjac", dF_dN, area_vector_derivatives(x, self.elements)) / k
            bx = np.broadcast_to(per_vertex[:, None], (m, k, k, dim, dim)).reshape(-1, dim, dim)
        return self.rows, self.cols, bx, bv

    def per_particle_rates(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """No stiffness; damping per particle sum_e A_e max(C_n, C_t)/k at the start, the rate of a sheet
        moving as a whole (the element's largest damping eigenvalue, shared by its k vertices)."""
        c = np.zeros(n)
        np.add.at(c, self.elements.ravel(),
                  np.repeat(self.initial_area * max(self.normal_drag, self.tangent_drag) / self.k, self.k))
        return np.zeros(n), c

    def describe(self):
        """The drag coefficients and the number of elements (see Force.describe)."""
        return {"type": self.type_name, "normal_drag": self.normal_drag, "tangent_drag": self.tangent_drag,
                "elements": int(len(self.elements))}
