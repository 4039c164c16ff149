"""inertia: particle-based physics animation with exact integrators, the seed's forces, scene files and a CLI.

    import inertia
    traj = inertia.run("cloth")            # a built-in scene, a TOML path, or a dict
    traj.t, traj.x, traj.v                 # (F,), (F, N, dim), (F, N, dim)

The public names are loaded on first use (PEP 562), so ``import inertia`` and ``inertia --help`` do not pay
for SciPy, Numba, matplotlib or h5py; a submodule (``inertia.trajectory``) is loaded on first use as well.
"""
from __future__ import annotations

from . import _lazy

#: every public name and the submodule that defines it (one line each)
_LAZY = {
    "__version__": "_version",
    "run": "api", "simulate": "api", "resume": "api", "branch": "api",
    "sweep": "sweeps", "live": "liveapp",
    "load_scene": "scene", "builtin_scenes": "scene", "Scene": "scene",
    "System": "system", "State": "system",
    "Simulation": "simulation",
    "Trajectory": "trajectory", "read_trajectory": "trajectory", "MemoryRecorder": "trajectory",
    "Force": "forces", "Gravity": "forces", "PointGravity": "forces", "MutualGravity": "forces",
    "Drag": "forces", "AeroDrag": "forces", "Springs": "forces", "Anchor": "forces", "critical_damping": "forces",
    "Repulsion": "forces",
    "Keyframes": "keyframes",
    "Integrator": "integrators", "Stepper": "integrators", "INTEGRATORS": "integrators",
    "make_integrator": "integrators", "register": "integrators",
    "add_grid": "bodies", "add_chain": "bodies", "add_cloud": "bodies",
    "InertiaError": "errors", "SceneError": "errors", "DivergenceError": "errors",
}

__all__ = [name for name in _LAZY if not name.startswith("_")]


__getattr__, __dir__ = _lazy.lazy(__name__, globals(), _LAZY)
