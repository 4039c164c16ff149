"""Triangle-mesh colliders (3-D): a closed mesh read by trimesh, its signed distance from the nearest triangle
and the sign from the generalized winding number."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .._checks import finite_vector, per_item
from ..errors import SceneError
from ._kernels import mesh_sdf
from .base import Collider
from .motion import rotation_matrix

#: the error for a mesh asked for in 2-D
NOT_IN_2D = "mesh colliders are 3-D; use line, circle or box colliders in 2-D"


class Mesh(Collider):
    """A closed triangle mesh (OBJ, PLY, STL, ... read by trimesh), scaled, rotated and placed:
    rest-frame vertices = position + R(rotation) (scale * file vertices). Open meshes are refused: inside and
    outside are not defined for them."""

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
        if mesh.volume < 0:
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
        return self.size

    def geometry(self):
        return {"path": self.path, "scale": self.scale.tolist(), "position": self.position.tolist(),
                "rotation": self.rotation.tolist()}

    def tessellate(self, lo, hi):
        """The mesh's own triangles."""
        return self.vertices, self.faces

