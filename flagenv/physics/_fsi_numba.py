"""Compiled helpers of the FSI's Newton iteration (``fsi_problem``,
``fsi_newton``): exact twins of a few numpy one-liners that a step calls
tens of times on small arrays, where numpy's per-call cost was most of
their time.  Each returns the numpy form's number bit for bit (max, abs and
comparisons are exact), tested in ``tests/physics/test_fsi_numba.py``."""
from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def all_finite(x):
    """``np.all(np.isfinite(x))`` for a 1-D array."""
    for i in range(x.size):
        if not math.isfinite(x[i]):
            return False
    return True


@nb.njit(cache=True)
def update_size(dw, nd, H):
    """The largest hair update of dw[:nd] (hair dofs (x, y, θ) per node):
    max(max |Δx|, |Δy| / H, max |Δθ|), positions in H and angles in rad
    (``StepSystem.update_size``'s numpy form: the same maxima, then the
    larger of the two as Python's ``max`` picks it)."""
    mp = 0.0
    mr = 0.0
    for i in range(nd // 3):
        v = abs(dw[3 * i])
        if v > mp:
            mp = v
        v = abs(dw[3 * i + 1])
        if v > mp:
            mp = v
        v = abs(dw[3 * i + 2])
        if v > mr:
            mr = v
    a = mp / H
    return mr if mr > a else a


@nb.njit(cache=True)
def max_abs(x):
    """``np.abs(x).max(initial=0.0)`` for a 1-D array (NaN if x holds one)."""
    best = 0.0
    for i in range(x.size):
        v = abs(x[i])
        if v != v:
            return np.nan
        if v > best:
            best = v
    return best
