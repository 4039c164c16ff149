"""Compiled updates of the explicit methods (serial or parallel by the one rule of inertia._parallel)."""
from __future__ import annotations

from numba import prange

from .._parallel import builds, variant


def _symplectic_euler_update(x, v, f, inv_mass, h, x_out, v_out):
    """Symplectic Euler's update, fused: v1 = v + h M^-1 f; x1 = x + h v1."""
    n, dim = x.shape
    for i in prange(n):
        w = h * inv_mass[i]
        for k in range(dim):
            vk = v[i, k] + w * f[i, k]
            v_out[i, k] = vk
            x_out[i, k] = x[i, k] + h * vk


_se_serial, _se_parallel = builds(_symplectic_euler_update, cache=True)


def symplectic_euler_update(x, v, f, inv_mass, h, x_out, v_out):
    variant(x.shape[0], _se_serial, _se_parallel)(x, v, f, inv_mass, h, x_out, v_out)
