"""inertia: particle-based physics animation with exact integrators, the seed's forces, scene files and a CLI.

    import inertia
    traj = inertia.run("cloth")            # a built-in scene, a TOML path, or a dict
    traj.t, traj.x, traj.v                 # (F,), (F, N, dim), (F, N, dim)
"""
from ._version import __version__
from .errors import DivergenceError, InertiaError, SceneError
from .forces import AeroDrag, Anchor, Drag, Force, Gravity, MutualGravity, PointGravity, Springs, critical_damping
from .integrators import INTEGRATORS, Integrator, Stepper, make_integrator, register
from .system import State, System
from .bodies import add_chain, add_cloud, add_grid
from .keyframes import Keyframes
from .simulation import Simulation
from .trajectory import Trajectory, read_trajectory
from .scene import Scene, builtin_scenes, load_scene
from .api import branch, resume, run, simulate
from .sweeps import sweep
from .live import live

__all__ = ["run", "simulate", "resume", "branch", "sweep", "live", "load_scene", "builtin_scenes", "Scene", "System", "State",
           "Simulation", "Trajectory", "read_trajectory", "Force", "Gravity", "PointGravity", "MutualGravity",
           "Drag", "AeroDrag", "Springs", "Anchor", "critical_damping", "Keyframes", "Integrator", "Stepper",
           "INTEGRATORS", "make_integrator", "register", "add_grid", "add_chain", "add_cloud", "InertiaError",
           "SceneError", "DivergenceError"]
