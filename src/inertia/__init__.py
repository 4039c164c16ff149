"""inertia: particle-based physics animation with exact integrators, the seed's forces, scene files and a CLI.

    import inertia
    traj = inertia.run("cloth")            # a built-in scene, a TOML path, or a dict
    traj.t, traj.x, traj.v                 # (F,), (F, N, dim), (F, N, dim)
"""
__version__ = "0.1.0"

from .errors import DivergenceError, InertiaError, SceneError  # noqa: E402
from .forces import (Anchor, Drag, Force, Gravity, MutualGravity, PointGravity, Springs,  # noqa: E402
                     critical_damping)
from .integrators import INTEGRATORS, Integrator, make_integrator, register  # noqa: E402
from .system import State, System  # noqa: E402
from .bodies import add_chain, add_cloud, add_grid  # noqa: E402
from .keyframes import Keyframes  # noqa: E402
from .simulation import Simulation  # noqa: E402
from .trajectory import Trajectory, read_trajectory  # noqa: E402
from .scene import Scene, builtin_scenes, load_scene  # noqa: E402
from .api import run, simulate  # noqa: E402

__all__ = ["run", "simulate", "load_scene", "builtin_scenes", "Scene", "System", "State", "Simulation",
           "Trajectory", "read_trajectory", "Force", "Gravity", "PointGravity", "MutualGravity", "Drag",
           "Springs", "Anchor", "critical_damping", "Keyframes", "Integrator", "INTEGRATORS", "make_integrator",
           "register", "add_grid", "add_chain", "add_cloud", "InertiaError", "SceneError", "DivergenceError"]
