"""Triangle-mesh colliders (3-D): a closed mesh read by trimesh, its signed distance from the nearest triangle
and the sign from the generalized winding number, which needs every face wound the same way (counter-clockwise
seen from outside): a closed mesh whose winding disagrees is repaired on loading (``rewound``), with a
``MeshWarning``."""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import breadth_first_order, connected_components

from .._checks import finite_vector, per_item
from ..errors import SceneError
from ._kernels import mesh_sdf
from .base import Collider
from .motion import rotation_matrix

#: the error for a mesh asked for in 2-D
NOT_IN_2D = "mesh colliders are 3-D; use line, circle or box colliders in 2-D"


class MeshWarning(UserWarning):
    """A mesh collider's file was repaired on loading: some of its faces were wound the wrong way."""


def rewound(vertices: np.ndarray, faces: np.ndarray, pairs: np.ndarray, shared: np.ndarray):
    """The faces (T, 3) of a closed mesh wound consistently, and how many were flipped.

    ``pairs`` (E, 2): the faces sharing each edge, ``shared`` (E, 2): that edge's vertices (trimesh's
    face_adjacency and face_adjacency_edges). Each body (connected set of faces) keeps the winding of its first
    face through its neighbours (trimesh.repair.fix_winding's traversal, here on scipy's breadth-first search);
    a body that needed it is then turned to face outward (positive volume), as trimesh.repair.fix_inversion
    does with multibody=True. The bodies wound consistently already are turned together where their volume is
    negative (the rule for a mesh without repair), and are not counted. Raises ValueError with
    the reason where no consistent winding exists (a one-sided surface) or a repaired body encloses no volume."""
    n = len(faces)

    def clash(f):
        """Per pair: the shared edge runs the same way in both faces (it must run opposite ways)."""
        def runs(side):
            tri = f[pairs[:, side]]
            return np.any((tri == shared[:, :1]) & (np.roll(tri, -1, axis=1) == shared[:, 1:]), axis=1)
        return runs(0) == runs(1)

    ones = np.ones(len(pairs))
    bodies, body = connected_components(sparse.coo_matrix((ones, (pairs[:, 0], pairs[:, 1])), (n, n)),
                                        directed=False)
    first = np.unique(body, return_index=True)[1]
    # a root node n joined to each body's first face; an edge's weight is 2 where its faces clash, else 1
    rows = np.concatenate([pairs[:, 0], np.full(bodies, n)])
    cols = np.concatenate([pairs[:, 1], first])
    weights = np.concatenate([clash(faces) + 1.0, np.ones(bodies)])
    graph = sparse.csr_matrix((weights, (rows, cols)), (n + 1, n + 1))
    graph = (graph + graph.T).tocsr()
    order, parent = breadth_first_order(graph, n, directed=False, return_predecessors=True)
    # flip[f]: f is wound against its body's first face; the parity of the clashes along the path to the root,
    # summed by pointer jumping
    flip = np.zeros(n + 1, dtype=bool)
    up = np.full(n + 1, n)
    tree = order[1:]
    up[tree] = parent[tree]
    flip[tree] = np.asarray(graph[parent[tree], tree]).ravel() == 2.0
    while np.any(up != n):
        flip ^= flip[up]
        up = up[up]
    flip = flip[:n]
    out = faces.copy()
    out[flip] = out[flip, ::-1]
    if np.any(clash(out)):
        raise ValueError("its faces cannot be wound consistently (the surface is one-sided, like a Moebius "
                         "strip or a Klein bottle): inside and outside are undefined")
    repaired = np.zeros(bodies, dtype=bool)
    repaired[body[flip]] = True
    a, b, c = (vertices[out[:, k]] for k in range(3))
    volume = np.bincount(body, np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0, bodies)
    extent = float(np.ptp(vertices, axis=0).max()) if len(vertices) else 0.0
    if np.any(repaired & (np.abs(volume) <= 1e-12 * extent ** 3)):
        raise ValueError("a body of the mesh encloses no volume: inside and outside are undefined")
    turn = np.where(repaired, volume < 0.0, np.sum(volume[~repaired]) < 0.0)
    out[turn[body]] = out[turn[body], ::-1]
    changed = (flip ^ turn[body]) & repaired[body]
    return out, int(np.sum(changed))


class Mesh(Collider):
    """A closed triangle mesh (OBJ, PLY, STL, ... read by trimesh), scaled, rotated and placed.

    Rest-frame vertices = position + R(rotation) (scale * file vertices). Open meshes are refused: inside and
    outside are not defined for them. A mesh turned inside out (every face wound clockwise) is turned back; one
    whose faces disagree is rewound (``rewound``) with a ``MeshWarning``, or refused where no
    consistent winding exists.

    Args:
        path: the mesh file (OBJ / PLY / STL / ...); or give ``vertices`` and ``faces``.
        scale: a number or one per axis, applied to the file's vertices.
        position: the translation of the scaled, rotated mesh, m.
        rotation: axis-angle vector, rad.
        vertices: (V, 3) vertices, m, instead of ``path``.
        faces: (F, 3) vertex indices of the triangles, with ``vertices``.
        dim: must be 3 (meshes are 3-D only).
        **material: the Collider keywords: ``restitution``, ``friction``, ``friction_static``, ``thickness``
            (m), ``detection``, the motion (``velocity``, ``angular_velocity``, ``keyframes``) and ``name``.
    """

    type_name = "mesh"

    def __init__(self, path=None, scale=1.0, position=None, rotation=None, *, vertices=None, faces=None,
                 dim: int = 3, **material):
        if dim != 3:
            raise SceneError(NOT_IN_2D, key="type")
        import trimesh
        if vertices is None:
            file = Path(path)
            if not file.is_file():
                raise SceneError(f"mesh file not found: {file}", key="path")
            try:
                mesh = trimesh.load(file, force="mesh", process=True)
            except Exception as exc:  # trimesh raises many types for unreadable files
                raise SceneError(f"cannot read mesh {file}: {exc}", key="path") from None
            self.path = str(file)
        else:
            mesh = trimesh.Trimesh(np.asarray(vertices, float), np.asarray(faces, int), process=True)
            self.path = None
        if len(mesh.faces) == 0:
            raise SceneError("the mesh has no triangles", key="path")
        if not mesh.is_watertight:
            raise SceneError("the mesh is open (not watertight): inside and outside are undefined; close it "
                             "or use a box or plane", key="path")
        if not mesh.is_winding_consistent:
            mesh = trimesh.Trimesh(mesh.vertices, self._rewound(mesh), process=False)
        elif mesh.volume < 0:
            mesh.invert()
        self.scale = per_item(scale, 3, "scale", positive=True, what="axis")
        self.position = np.zeros(3) if position is None else finite_vector(position, 3, "position")
        self.rotation = np.zeros(3) if rotation is None else finite_vector(rotation, 3, "rotation")
        R = rotation_matrix(3, self.rotation)
        verts = (np.asarray(mesh.vertices) * self.scale) @ R.T + self.position
        self.vertices, self.faces = verts, np.asarray(mesh.faces, dtype=np.int64)
        self.tris = np.ascontiguousarray(verts[self.faces])
        n = np.cross(self.tris[:, 1] - self.tris[:, 0], self.tris[:, 2] - self.tris[:, 0])
        self.face_normals = n / np.linalg.norm(n, axis=1)[:, None]
        lo, hi = verts.min(0), verts.max(0)
        self.center = 0.5 * (lo + hi)
        self.size = 0.5 * float(np.linalg.norm(hi - lo))
        super().__init__(3, **material)

    def _rewound(self, mesh) -> np.ndarray:
        """The mesh's faces wound consistently (the winding number gives the sign of the distance), with a
        MeshWarning; a SceneError on ``path`` where that cannot be done."""
        where = f"mesh {self.path}" if self.path else "the mesh"
        try:
            faces, flipped = rewound(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64),
                                     np.asarray(mesh.face_adjacency), np.asarray(mesh.face_adjacency_edges))
        except ValueError as exc:
            raise SceneError(f"{where}: {exc}", key="path") from None
        warnings.warn(f"{where}: its triangles were not all wound the same way (inside and outside come from the "
                      f"winding, so particles could pass through it); repaired: {flipped} of {len(faces)} triangles "
                      f"were flipped so that every face points outward. Check the file", MeshWarning, stacklevel=3)
        return faces

    def _sdf(self, X):
        X = np.ascontiguousarray(X, dtype=float)
        phi = np.empty(len(X))
        g = np.empty_like(X)
        mesh_sdf(X, self.tris, self.face_normals, phi, g)
        return phi, g

    def _hessian(self, X, phi, g, eps=1e-6):
        """Central differences of the normal (meshes have no closed-form curvature)."""
        H = np.empty((len(X), 3, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = eps * max(1.0, self.size)
            H[:, :, j] = (self._sdf(X + e)[1] - self._sdf(X - e)[1]) / (2 * e[j])
        return 0.5 * (H + H.transpose(0, 2, 1))

    def bounding_radius(self):
        """The radius about ``center`` that holds the shape, m (see Collider.bounding_radius)."""
        return self.size

    def geometry(self):
        """The shape's own scene keys (see Collider.geometry)."""
        return {"path": self.path, "scale": self.scale.tolist(), "position": self.position.tolist(),
                "rotation": self.rotation.tolist()}

    def tessellate(self, lo, hi):
        """The mesh's own triangles. ``lo``, ``hi``: the drawing's bounds (m), see Collider.tessellate."""
        return self.vertices, self.faces

