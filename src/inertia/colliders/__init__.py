"""Colliders: signed-distance objects with an outward normal and a surface velocity, moving over time.

Each collider is defined in world coordinates at t = 0 (its *rest frame*) by a signed distance phi (> 0
outside, gradient = outward unit normal) and moved by a rigid [``Motion``][inertia.colliders.motion.Motion]
(``.motion``).

``.base`` holds what every shape shares ([``Collider``][inertia.colliders.base.Collider]: projection, the broad phase
and the time of impact by conservative advancement, which never steps past a surface); ``.shapes`` the analytic shapes
``Plane`` (a line in 2-D), ``Sphere`` (a circle in 2-D), ``Box`` (oriented) and ``Capsule``, with an exact time
of impact for planes and (zero-thickness, non-spinning) boxes moving at constant velocity; ``.mesh`` the
closed triangle ``Mesh`` (3-D, OBJ / PLY / STL through trimesh; a file with inconsistent winding is repaired
with a ``MeshWarning``, or refused); ``._kernels`` the compiled loops. Each shape
gives phi, its gradient and its Hessian (the derivative of the normal, for the repulsion forces' Jacobians),
and its tessellation for drawing.

The material (``restitution``, ``friction``, ``friction_static``, ``thickness``) has one meaning for every
integrator; see ``inertia.contact``.
"""
from __future__ import annotations

from pathlib import Path

from ..errors import SceneError
from .base import DETECTIONS, HIT_TOLERANCE, MAX_ADVANCE, Collider
from .mesh import NOT_IN_2D, Mesh, MeshWarning
from .motion import Motion
from .shapes import Box, Capsule, Plane, Sphere

__all__ = ["COLLIDER_ALIASES", "COLLIDER_TYPES", "DETECTIONS", "HIT_TOLERANCE", "MAX_ADVANCE", "Box", "Capsule",
           "Collider", "Mesh", "MeshWarning", "Motion", "Plane", "Sphere", "build_collider"]

COLLIDER_TYPES = {cls.type_name: cls for cls in (Plane, Sphere, Box, Capsule, Mesh)}
#: the 2-D names of the same shapes
COLLIDER_ALIASES = {"ground": "plane", "line": "plane", "circle": "sphere"}


def build_collider(spec: dict, dim: int, base_dir: Path | None = None) -> Collider:
    """A collider from a scene table.

    Args:
        spec: The table: ``type`` (plane/ground/line, sphere/circle, box, capsule, mesh), the shape's keys, the
            material (restitution, friction, friction_static, thickness), ``detection`` and the motion
            (velocity, angular_velocity, keyframes).
        dim: The scene's dimension, 2 or 3.
        base_dir: The scene file's folder (a mesh's path is relative to it), or None.

    Returns:
        The ``Collider``.
    """
    spec = dict(spec)
    kind = spec.pop("type")
    kind = COLLIDER_ALIASES.get(kind, kind)
    if kind == "plane" and "point" not in spec:
        spec["point"] = [0.0] * dim
    if kind == "plane" and "normal" not in spec:
        spec["normal"] = [0.0, 1.0] + [0.0] * (dim - 2)
    if kind == "mesh":
        if dim != 3:
            raise SceneError(NOT_IN_2D, key="type")
        path = Path(spec.get("path", ""))
        if base_dir is not None and not path.is_absolute():
            path = base_dir / path
        spec["path"] = str(path)
    cls = COLLIDER_TYPES.get(kind)
    if cls is None:
        raise SceneError(f"unknown collider type {kind!r}; known: "
                         f"{', '.join(list(COLLIDER_TYPES) + list(COLLIDER_ALIASES))}", key="type")
    return cls(dim=dim, **spec)
