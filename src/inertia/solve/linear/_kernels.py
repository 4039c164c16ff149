"""Compiled kernels of the iterative linear solvers: BSR products and Jacobi-preconditioned CG."""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def bsr_matvec(indptr, indices, data, x, y):
    """y = A x for a BSR matrix of 3x3 (or 2x2) blocks, unrolled over the block."""
    if data.shape[1] == 3:
        for i in range(indptr.shape[0] - 1):
            y0 = y1 = y2 = 0.0
            for k in range(indptr[i], indptr[i + 1]):
                j = 3 * indices[k]
                x0, x1, x2 = x[j], x[j + 1], x[j + 2]
                y0 += data[k, 0, 0] * x0 + data[k, 0, 1] * x1 + data[k, 0, 2] * x2
                y1 += data[k, 1, 0] * x0 + data[k, 1, 1] * x1 + data[k, 1, 2] * x2
                y2 += data[k, 2, 0] * x0 + data[k, 2, 1] * x1 + data[k, 2, 2] * x2
            y[3 * i], y[3 * i + 1], y[3 * i + 2] = y0, y1, y2
    else:
        for i in range(indptr.shape[0] - 1):
            y0 = y1 = 0.0
            for k in range(indptr[i], indptr[i + 1]):
                j = 2 * indices[k]
                x0, x1 = x[j], x[j + 1]
                y0 += data[k, 0, 0] * x0 + data[k, 0, 1] * x1
                y1 += data[k, 1, 0] * x0 + data[k, 1, 1] * x1
            y[2 * i], y[2 * i + 1] = y0, y1


@njit(cache=True)
def jacobi_cg(indptr, indices, data, b, rtol, maxiter):
    """Conjugate gradients on the BSR matrix (indptr, indices, data) with the Jacobi (diagonal)
    preconditioner, from x = 0, until |r| <= rtol |b|. Returns (x, iterations, status): 0 converged, 1 not
    within maxiter, 2 the matrix is not positive definite (a direction of non-positive curvature)."""
    n = b.shape[0]
    dim = data.shape[1]
    dinv = np.ones(n)
    for i in range(indptr.shape[0] - 1):
        for k in range(indptr[i], indptr[i + 1]):
            if indices[k] == i:
                for a in range(dim):
                    dinv[i * dim + a] = 1.0 / data[k, a, a]
    x = np.zeros(n)
    r = b.copy()
    z = r * dinv
    p = z.copy()
    q = np.empty(n)
    rz = r @ z
    target = rtol * np.sqrt(b @ b)
    if np.sqrt(r @ r) <= target:
        return x, 0, 0
    for it in range(1, maxiter + 1):
        bsr_matvec(indptr, indices, data, p, q)
        pq = p @ q
        if pq <= 0.0:
            return x, it, 2
        alpha = rz / pq
        rr = 0.0
        rz_new = 0.0
        for m in range(n):
            x[m] += alpha * p[m]
            r[m] -= alpha * q[m]
            z[m] = r[m] * dinv[m]
            rr += r[m] * r[m]
            rz_new += r[m] * z[m]
        if np.sqrt(rr) <= target:
            return x, it, 0
        beta = rz_new / rz
        for m in range(n):
            p[m] = z[m] + beta * p[m]
        rz = rz_new
    return x, maxiter, 1
