"""The Force interface every physical law implements (users subclass it for their own forces)."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from ..errors import SceneError
from ._kernels import scatter_blocks

if TYPE_CHECKING:  # pragma: no cover
    from ..system import System


class Force:
    """One physical law acting on particles.

    Subclasses implement [``add_forces``][inertia.forces.base.Force.add_forces] and, where they can,
    [``energy``][inertia.forces.base.Force.energy] and [``jacobian_blocks``][inertia.forces.base.Force.jacobian_blocks]
    (which the implicit and mixed methods need). ``linear_in_v = True`` declares F = F0(x, t) + C(x, t) v, which lets
    the mixed implicit/explicit methods do a single linear solve instead of Newton; it is False unless a force says so,
    since a wrong True silently gives another method. A user force is a subclass: no change to the core is needed.
    """

    #: type name used in scene files (``[[forces]] type = ...``)
    type_name: str = "force"
    #: F = F0(x, t) + C(x, t) v (declared by each force; the safe default is Newton)
    linear_in_v: bool = False
    #: True: the implicit and mixed methods hold this force at its value at the step's predictor
    #: x_b + alpha u_b (``inertia.solve.ImplicitProblem``) instead of differentiating it, and it needs no
    #: Jacobian or Hessian bound (a force may set it in ``bind``, as tree gravity does)
    treated_explicitly: bool = False

    @classmethod
    def from_scene(cls, spec: dict, system: "System", base_dir: Path | None = None) -> "Force":
        """The force of a schema-checked ``[[forces]]`` table (``spec``, without its ``type``), with the
        particles and colliders of ``system`` built so far and the scene file's folder ``base_dir``. The
        classes of ``FORCE_TYPES`` implement it; a ``type = "python"`` force is built from its ``params``."""
        raise NotImplementedError(f"{cls.__name__} cannot be built from a scene table")

    def bind(self, system: "System") -> None:
        """Called once by ``System.finalize``: resolve groups and precompute index arrays. Keeps ``system``
        as ``self.system``, which user forces may read (masses, groups) in
        [``add_forces``][inertia.forces.base.Force.add_forces]."""
        self.system = system

    def add_forces(self, x: np.ndarray, v: np.ndarray, t: float, out: np.ndarray) -> None:
        """Add this force into ``out`` (N, dim), N.

        Args:
            x: positions (N, dim), m.
            v: velocities (N, dim), m/s.
            t: time, s.
            out: the (N, dim) buffer to add into.
        """
        raise NotImplementedError

    def energy(self, x: np.ndarray, t: float) -> float | None:
        """Potential energy, J, whose negative gradient is the conservative part of the force; None if none.

        Args:
            x: positions (N, dim), m.
            t: time, s.
        """
        return None

    def jacobian_blocks(self, x: np.ndarray, v: np.ndarray, t: float, mode: str = "exact"):
        """Analytic Jacobians as (dim x dim) blocks: ``(rows, cols, dFdx, dFdv)``, where block k is the
        derivative of F[rows[k]] with respect to x[cols[k]] (resp. v[cols[k]]); either may be None (zero).
        ``rows`` and ``cols`` must be the same on every call (the solvers reuse the sparsity pattern).

        ``mode`` = "exact"; "symmetric" (the non-symmetric part, the position derivative of damping, left
        out, so Cholesky and CG apply); "definite" (symmetric, and -dF/dx positive semi-definite: the
        definiteness fix, e.g. a compressed spring drops the negative part of its block); "velocity" (only
        dF/dv is used: dF/dx may be None, so a force can skip computing it)."""
        raise NotImplementedError(f"{type(self).__name__} gives no analytic Jacobian")

    def hessian_bound(self):
        """A constant bound on this force's stiffness and damping for local/global iterations
        (``inertia.solve.ImplicitSolver`` with ``nonlinear_solver = "local_global"``): ``(rows, cols,
        wx, wv)``, scalar entries of particle matrices W_x, W_v (wx or wv None: zero) such that at every state
        -dF/dx <= W_x (x) I and -dF/dv <= W_v (x) I in the Loewner order, one weight for every coordinate,
        for the Jacobian of jacobian_blocks' "symmetric" mode (damping's position derivative left out). A
        force without one (its stiffness is unbounded, like gravity near its centre) raises
        NotImplementedError."""
        raise NotImplementedError(f"{type(self).__name__} gives no constant Hessian bound")

    def acting_always(self) -> "Force":
        """This force as it acts whenever it does, for step limits that hold over the whole run: itself (an
        Anchor with a ``between`` window gives a copy without it)."""
        return self

    def per_particle_rates(self, n: int) -> tuple[np.ndarray, np.ndarray] | None:
        """For the cheap stability estimate (inertia.stability.stiffness_rates): the sums over each of the
        n particles of this force's linear stiffness (N/m) and damping coefficient (N s/m), or None when it
        has none to offer (the estimate then leaves it out)."""
        return None

    def scatter_jacobian(self, data, pos, x, v, t, cx: float, cv: float, mode: str = "exact") -> None:
        """Add cx dF/dx + cv dF/dv into BSR block data at the positions ``pos`` of the blocks of
        [``jacobian_blocks``][inertia.forces.base.Force.jacobian_blocks] (-1: left out). Forces may override it with a
        compiled loop; this one is the definition.

        Args:
            data: the BSR matrix's block data (nblocks, dim, dim), added into.
            pos: for each block of jacobian_blocks, its index in ``data`` (-1: not stored).
            x: positions (N, dim), m.
            v: velocities (N, dim), m/s.
            t: time, s.
            cx: the weight of dF/dx (its blocks in N/m); 0: dF/dx is not computed.
            cv: the weight of dF/dv (its blocks in N s/m).
            mode: the Jacobian's mode, as in jacobian_blocks.
        """
        _, _, bx, bv = self.jacobian_blocks(x, v, t, mode if cx != 0.0 else "velocity")
        if bv is not None and cv != 0.0:
            scatter_blocks(data, pos, np.ascontiguousarray(bv, dtype=float), cv)
        if bx is not None and cx != 0.0:
            scatter_blocks(data, pos, np.ascontiguousarray(bx, dtype=float), cx)

    def jacobians(self, x: np.ndarray, v: np.ndarray, t: float):
        """(dF/dx, dF/dv) as sparse (N dim, N dim) CSR matrices; None stands for zero. The reference
        (slow) assembly, a new matrix per call: only the tests use it, to check jacobian_blocks against finite
        differences; the solvers use [``scatter_jacobian``][inertia.forces.base.Force.scatter_jacobian]."""
        rows, cols, bx, bv = self.jacobian_blocks(x, v, t)
        n, dim = x.shape
        return (None if bx is None else blocks_to_csr(rows, cols, bx, n, dim),
                None if bv is None else blocks_to_csr(rows, cols, bv, n, dim))

    def describe(self) -> dict:
        """A JSON-ready summary of the force for the run's summary; the base gives ``{"type": type_name}``,
        built-in forces add their parameters."""
        return {"type": self.type_name}

    # ---- helpers shared by the built-in forces ----------------------------------------------------------
    def _indices(self, system: "System", group) -> np.ndarray:
        """None -> every particle; a group name; or explicit global indices."""
        if group is None:
            return np.arange(system.n)
        if isinstance(group, str):
            return system.group(group)
        idx = np.asarray(group, dtype=int).ravel()
        if idx.size and (idx.min() < 0 or idx.max() >= system.n):
            raise SceneError(f"particle index out of range for {system.n} particles")
        return idx

    @staticmethod
    def _selector(idx: np.ndarray, n: int):
        """A plain slice when ``idx`` is every particle in order (no fancy-index copies in hot paths)."""
        return slice(None) if len(idx) == n and np.array_equal(idx, np.arange(n)) else idx


def blocks_to_csr(rows, cols, blocks, n: int, dim: int) -> sp.csr_matrix:
    """Assemble (m, dim, dim) blocks at particle (row, col) positions into an (n dim, n dim) CSR matrix;
    duplicate positions are summed. The reference (slow) assembly behind
    [``Force.jacobians``][inertia.forces.base.Force.jacobians] and the tests; the solvers fill a fixed BSR pattern
    instead.

    Args:
        rows: the particle row of each block (m,).
        cols: the particle column of each block (m,).
        blocks: the (m, dim, dim) blocks.
        n: the number of particles.
        dim: the dimension, 2 or 3.
    """
    rows = np.asarray(rows, dtype=np.int64)
    cols = np.asarray(cols, dtype=np.int64)
    blocks = np.asarray(blocks, dtype=float)
    if blocks.size == 0:
        return sp.csr_matrix((n * dim, n * dim))
    a = np.arange(dim)
    r = (rows[:, None, None] * dim + a[None, :, None]) + 0 * a[None, None, :]
    c = (cols[:, None, None] * dim + a[None, None, :]) + 0 * a[None, :, None]
    return sp.coo_matrix((blocks.ravel(), (r.ravel(), c.ravel())), shape=(n * dim, n * dim)).tocsr()


def clip_eigenvalues(blocks, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """Each symmetric (dim, dim) block with its eigenvalues clipped to [lo, hi] (None: no bound), eigenvectors
    kept: the definiteness fix of jacobian_blocks' "definite" mode."""
    w, q = np.linalg.eigh(blocks)
    if lo is not None:
        w = np.maximum(w, lo)
    if hi is not None:
        w = np.minimum(w, hi)
    return np.einsum("mab,mb,mcb->mac", q, w, q)


def pair_structure(i, j):
    """Block positions of a pair law F_i = f(x_i - x_j, v_i - v_j), F_j = -F_i: (i,i), (i,j), (j,j), (j,i)."""
    return np.concatenate([i, i, j, j]), np.concatenate([i, j, j, i])


def pair_blocks(block_ii):
    """The four blocks at ``pair_structure`` positions from dF_i/dd: B, -B, B, -B.

    Args:
        block_ii: dF_i/dd per pair (m, dim, dim), or per-pair scalars (m,); None (zero) gives None.
    """
    return None if block_ii is None else np.concatenate([block_ii, -block_ii, block_ii, -block_ii])
