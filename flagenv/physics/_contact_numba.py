"""Compiled twins of the contact model's sweeps (``contact.ContactModel``),
each with the numpy form's formulas in their order, so the same numbers
(``tests/physics/test_contact.py``, ``tests/physics/test_fsi_numba.py``):

* ``pair_distances_numba`` (every pair: a rebuild of the neighbour list)
  and ``listed_distances_numba`` (the listed pairs): the distance [λ] from
  each pair's node p to its segment [a, b], d = |p − a − τ (b − a)| with
  τ = clamp((p − a)·(b − a) / |b − a|², 0, 1);
* ``first_contact_numba``: the continuous collision test along an update;
* ``max_displacement_numba``, ``max_norm_numba``, ``pairs_below_numba``:
  the neighbour list's bound (the largest node displacement) and filter.

They make no (n_pairs, 2) temporaries: in numpy a rebuild of the list cost
about as much as a Newton iteration on the environments' swimmer, and the
per-call cost of the small sweeps was a tenth of an FSI step."""
from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def _pair_distance(pos, P, A, B, Ashift, Bshift, k):
    """Distance [λ] of node P[k] from the segment A[k]–B[k] (ends shifted)."""
    px, py = pos[P[k], 0], pos[P[k], 1]
    ax, ay = pos[A[k], 0] + Ashift[k, 0], pos[A[k], 1] + Ashift[k, 1]
    ex, ey = pos[B[k], 0] + Bshift[k, 0] - ax, pos[B[k], 1] + Bshift[k, 1] - ay
    rx, ry = px - ax, py - ay
    tau = (rx * ex + ry * ey) / (ex * ex + ey * ey)
    tau = min(1.0, max(0.0, tau))
    return math.hypot(rx - tau * ex, ry - tau * ey)


@nb.njit(cache=True)
def pair_distances_numba(pos, P, A, B, Ashift, Bshift):
    n = P.size
    out = np.empty(n)
    for k in range(n):
        out[k] = _pair_distance(pos, P, A, B, Ashift, Bshift, k)
    return out


@nb.njit(cache=True, error_model="numpy")
def first_contact_numba(pos, dpos, P, A, B, Ashift, Bshift, k):
    """Compiled twin of ``contact.ContactModel.first_contact`` over the
    listed pairs k: the smallest α in [0, 1] at which node P reaches
    segment [A, B] on the path pos + α dpos (a root of the quadratic
    (p − a) × (b − a) = 0 whose projection τ lies in [0, 1]), or inf.  The
    same formulas, in the same order, as the numpy form (its reference)."""
    best = np.inf
    for kk in range(k.size):
        i = k[kk]
        p, a, b = P[i], A[i], B[i]
        ax, ay = pos[a, 0] + Ashift[i, 0], pos[a, 1] + Ashift[i, 1]
        r0x, r0y = pos[p, 0] - ax, pos[p, 1] - ay
        e0x, e0y = pos[b, 0] + Bshift[i, 0] - ax, pos[b, 1] + Bshift[i, 1] - ay
        drx, dry = dpos[p, 0] - dpos[a, 0], dpos[p, 1] - dpos[a, 1]
        dex, dey = dpos[b, 0] - dpos[a, 0], dpos[b, 1] - dpos[a, 1]
        c0 = r0x * e0y - r0y * e0x
        c1 = (r0x * dey - r0y * dex) + (drx * e0y - dry * e0x)
        c2 = drx * dey - dry * dex
        disc = c1 * c1 - 4.0 * c2 * c0
        scale = abs(c0) + abs(c1) + abs(c2) + 1e-300
        quad = abs(c2) > 1e-12 * scale
        sq = math.sqrt(max(disc, 0.0))
        qq = -0.5 * (c1 + math.copysign(sq, c1))
        ok_disc = (not quad) or disc >= 0
        for root in range(2):
            if root == 0:
                al = qq / c2 if quad else -c0 / c1
            else:
                al = c0 / qq if quad else np.inf
            if not (ok_disc and math.isfinite(al)):
                continue
            if not (al >= 0.0 and al <= 1.0):
                continue
            rx, ry = r0x + al * drx, r0y + al * dry
            ex, ey = e0x + al * dex, e0y + al * dey
            tau = (rx * ex + ry * ey) / (ex * ex + ey * ey)
            if tau >= 0.0 and tau <= 1.0 and al < best:
                best = al
    return best


@nb.njit(cache=True)
def _max_row_norm(pos, ref, has_ref):
    """max_i |pos_i − ref_i| over the rows (ref taken as 0 without
    ``has_ref``), NaN if any row is NaN."""
    best = 0.0
    for i in range(pos.shape[0]):
        dx, dy = pos[i, 0], pos[i, 1]
        if has_ref:
            dx, dy = dx - ref[i, 0], dy - ref[i, 1]
        v = dx * dx + dy * dy
        if v != v:
            return np.nan
        if v > best:
            best = v
    return math.sqrt(best)


@nb.njit(cache=True)
def max_displacement_numba(pos, ref):
    """max_i |pos_i − ref_i| [λ] over the rows (NaN if any row is NaN):
    the neighbour list's largest node displacement (``ContactModel.near``)."""
    return _max_row_norm(pos, ref, True)


@nb.njit(cache=True)
def max_norm_numba(d):
    """max_i |d_i| over the rows (NaN if any row is NaN)."""
    return _max_row_norm(d, d, False)


@nb.njit(cache=True)
def pairs_below_numba(ref_d, shift, bound):
    """Indices k with ref_d[k] − shift < bound (``np.nonzero`` of it)."""
    out = np.empty(ref_d.size, dtype=np.intp)
    n = 0
    for k in range(ref_d.size):
        if ref_d[k] - shift < bound:
            out[n] = k
            n += 1
    return out[:n].copy()


@nb.njit(cache=True)
def listed_distances_numba(pos, P, A, B, Ashift, Bshift, idx):
    """``pair_distances_numba`` for the listed pairs idx only."""
    n = idx.size
    out = np.empty(n)
    for kk in range(n):
        out[kk] = _pair_distance(pos, P, A, B, Ashift, Bshift, idx[kk])
    return out
