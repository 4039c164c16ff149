"""The Jacobian dR/du = M - c dF/dv - c alpha dF/dx of the implicit problem, assembled block-sparse."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import SceneError


class Assembler:
    """Builds dR/du = M - c dF/dv - c alpha dF/dx on the free particles as a block-sparse (BSR) matrix.

    Its pattern (the union of every force's block positions and the diagonal) is computed once. Forces that are
    ``treated_explicitly`` are constant in the solve and add nothing.

    Args:
        system: The particle system; its forces give the block pattern (a SceneError names one without
            ``jacobian_blocks``).
        forces: The forces assembled, default the system's.
    """

    def __init__(self, system, forces=None):
        self.system = system
        self.forces = list(system.forces if forces is None else forces)
        n, dim = system.n, system.dim
        self.dim = dim
        self.free = np.flatnonzero(system.free)
        self.nf = len(self.free)
        fidx = np.full(n, -1, dtype=np.int64)
        fidx[self.free] = np.arange(self.nf)
        x, v = system.x0, system.v0
        keys, per_force = [np.arange(self.nf) * (self.nf + 1)], []
        for f in self.forces:
            if f.treated_explicitly:  # held fixed in the solve (Residual.held): no blocks
                per_force.append(np.zeros(0, dtype=np.int64))
                continue
            try:
                rows, cols, _, _ = f.jacobian_blocks(x, v, 0.0)
            except NotImplementedError:
                raise SceneError(f"force {type(f).__name__} gives no analytic Jacobian (jacobian_blocks), which "
                                 f"implicit and mixed integrators need; use an explicit integrator or add it",
                                 key=system.key_of(f)) from None
            r, c = fidx[np.asarray(rows, dtype=np.int64)], fidx[np.asarray(cols, dtype=np.int64)]
            ok = (r >= 0) & (c >= 0)
            key = np.where(ok, r * self.nf + c, -1)
            per_force.append(key)
            keys.append(key[ok])
        unique = np.unique(np.concatenate(keys))
        self.indices = (unique % self.nf).astype(np.int32)
        row_of = unique // self.nf
        self.indptr = np.zeros(self.nf + 1, dtype=np.int32)
        np.cumsum(np.bincount(row_of, minlength=self.nf), out=self.indptr[1:])
        self.pos = [np.where(k >= 0, np.searchsorted(unique, k), -1).astype(np.int64) for k in per_force]
        self.diag_pos = np.searchsorted(unique, np.arange(self.nf) * (self.nf + 1))
        self.mass_blocks = system.mass[self.free][:, None, None] * np.eye(dim)[None]
        self.nnzb = len(unique)
        #: the solve's friction term (inertia.solve.friction.SolveFriction), None without friction_in_solve
        self.friction = None

    def jacobian(self, x, v, t, c, alpha, mode) -> sp.bsr_matrix:
        """The Jacobian dR/du (kg) at one state, on the free particles.

        Args:
            x: Positions (m), shape (N, dim).
            v: Velocities (m/s), shape (N, dim).
            t: Time (s).
            c: The problem's force weight (s).
            alpha: The problem's position weight (s); 0 takes each force's velocity Jacobian alone.
            mode: The Jacobian: ``"exact"``, ``"symmetric"`` or ``"definite"``.

        Returns:
            The BSR matrix of (dim, dim) blocks, (free * dim) square.
        """
        data = np.zeros((self.nnzb, self.dim, self.dim))
        data[self.diag_pos] += self.mass_blocks
        for f, pos in zip(self.forces, self.pos):
            if f.treated_explicitly:
                continue
            f.scatter_jacobian(data, pos, x, v, t, -c * alpha, -c, "velocity" if alpha == 0.0 else mode)
        if self.friction is not None:
            self.friction.add_jacobian(data, self.diag_pos, v, c)
        return sp.bsr_matrix((data, self.indices, self.indptr), shape=(self.nf * self.dim,) * 2)
