"""Compiled twin of the contact neighbour list's full sweep
(``contact.ContactModel._distances`` over every pair): the distance [λ] from
each pair's node p to its segment [a, b], d = |p − a − τ (b − a)| with
τ = clamp((p − a)·(b − a) / |b − a|², 0, 1).  The numpy form is the
reference (``tests/physics/test_contact.py`` compares the two); this one
makes no (n_pairs, 2) temporaries, which made a rebuild of the list cost
about as much as a Newton iteration on the environments' swimmer."""
from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def pair_distances_numba(pos, P, A, B, Ashift, Bshift):
    n = P.size
    out = np.empty(n)
    for k in range(n):
        px, py = pos[P[k], 0], pos[P[k], 1]
        ax, ay = pos[A[k], 0] + Ashift[k, 0], pos[A[k], 1] + Ashift[k, 1]
        ex, ey = pos[B[k], 0] + Bshift[k, 0] - ax, pos[B[k], 1] + Bshift[k, 1] - ay
        rx, ry = px - ax, py - ay
        tau = (rx * ex + ry * ey) / (ex * ex + ey * ey)
        tau = min(1.0, max(0.0, tau))
        out[k] = math.hypot(rx - tau * ex, ry - tau * ey)
    return out
