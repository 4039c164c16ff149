"""Row-wise vector helpers on (k, dim) arrays, shared by the colliders, the contact stage and the forces."""
from __future__ import annotations

import numpy as np


def dot(a, b):
    """Row-wise dot products of two (k, dim) arrays: (k,)."""
    return np.einsum("ij,ij->i", a, b)


def norm(a):
    """Row-wise Euclidean norms of a (k, dim) array: (k,)."""
    return np.sqrt(dot(a, a))
