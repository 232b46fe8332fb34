"""Compiled single-layer assembly: the same rules as ``quadrature.py``
(closed-form touching integrals, composite Gauss for near pairs, N_FAR-point
Gauss for far pairs), fused with the scatter into G so that no (T × M × q)
temporaries are made.  ``tests/physics/test_quadrature.py`` checks it against
the numpy reference to round-off; ``scripts/bench_core.py`` measures both.

The loop runs in parallel over targets (each target owns its two rows of G,
so there are no write races).  The factorisation that follows runs LAPACK on
one thread (``bem.blas_threads``): two thread pools, numba's and OpenBLAS's,
alternating on the same cores made one phase 3-10x slower on this 2-core
machine (measured with NUMBA_NUM_THREADS / OPENBLAS_NUM_THREADS).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

_INV_4PI = 1.0 / (4.0 * math.pi)


@nb.njit(cache=True, inline="always")
def _kernel(dx, dy, period, kper, regular_only):
    """4πμ G at (dx, dy); period <= 0 means free space (see kernels.py)."""
    gxx = 0.0
    gxy = 0.0
    gyy = 0.0
    if period <= 0.0 or regular_only:
        r2 = dx * dx + dy * dy
        lr = 0.5 * math.log(r2)
        gxx = -lr + dx * dx / r2
        gxy = dx * dy / r2
        gyy = -lr + dy * dy / r2
        if period <= 0.0:
            return gxx, gxy, gyy
    ay = abs(kper * dy)
    q = math.exp(-ay)
    omq = -math.expm1(-ay)
    sh = math.sin(0.5 * kper * dx)
    den = omq * omq + 4.0 * q * sh * sh
    phi = 0.5 * ay + 0.5 * math.log(den)
    phx = kper * q * math.sin(kper * dx) / den
    sgn = 1.0 if dy > 0 else (-1.0 if dy < 0 else 0.0)
    phy = 0.5 * kper * sgn * (1.0 - q * q) / den
    kxx = -phi - dy * phy + 1.0
    kxy = dy * phx
    kyy = -phi + dy * phy
    if regular_only:
        return kxx - gxx, kxy - gxy, kyy - gyy
    return kxx, kxy, kyy


@nb.njit(cache=True, inline="always")
def _gauss_sum(tx, ty, ax, ay, bx, by, le, xs, ws, panels, period, kper, regular_only, out):
    """Add ∫ K N_a L_e dξ and ∫ K N_b L_e dξ (composite rule) into out[0:6]."""
    nq = xs.size
    ex = bx - ax
    ey = by - ay
    for m in range(panels):
        for qi in range(nq):
            xi = (m + xs[qi]) / panels
            w = ws[qi] / panels * le
            kxx, kxy, kyy = _kernel(tx - ax - xi * ex, ty - ay - xi * ey, period, kper, regular_only)
            wa = w * (1.0 - xi)
            wb = w * xi
            out[0] += wa * kxx
            out[1] += wa * kxy
            out[2] += wa * kyy
            out[3] += wb * kxx
            out[4] += wb * kxy
            out[5] += wb * kyy


@nb.njit(cache=True, inline="always")
def _pair(i, e, targets, target_nodes, a, b, elems, period, kper, x_far, w_far, x_near, w_near, x_touch, w_touch,
          far_ratio, panel_ratio, min_ratio, buf, counts, worst, worst_e):
    """The integrals of target i against element e into buf[0:6] (4πμ G times
    N_a, N_b; the rules of ``quadrature.py``), the pair counted in counts[i]
    and the near pair's distance ratio kept in worst[i].  False when the pair
    lies below min_ratio (not integrated: the caller raises)."""
    ax = a[e, 0]
    ay = a[e, 1]
    bx = b[e, 0]
    by = b[e, 1]
    ex = bx - ax
    ey = by - ay
    le = math.sqrt(ex * ex + ey * ey)
    tx = targets[i, 0]
    ty = targets[i, 1]
    if period > 0:
        mid = 0.5 * (ax + bx)
        d = tx - mid
        tx = mid + d - period * np.round(d / period)
    na = elems[e, 0]
    nbn = elems[e, 1]
    tn = target_nodes[i]
    for c in range(6):
        buf[c] = 0.0
    if tn == na or tn == nbn:
        counts[i, 0] += 1
        lg = math.log(le)
        near_int = le * (-0.5 * lg + 0.75)
        far_int = le * (-0.5 * lg + 0.25)
        la = near_int if tn == na else far_int
        lb = far_int if tn == na else near_int
        tx_ = ex / le
        ty_ = ey / le
        half = 0.5 * le
        buf[0] = la + half * tx_ * tx_
        buf[1] = half * tx_ * ty_
        buf[2] = la + half * ty_ * ty_
        buf[3] = lb + half * tx_ * tx_
        buf[4] = half * tx_ * ty_
        buf[5] = lb + half * ty_ * ty_
        if period > 0:
            _gauss_sum(tx, ty, ax, ay, bx, by, le, x_touch, w_touch, 1, period, kper, True, buf)
        return True
    l2 = le * le
    tau = ((tx - ax) * ex + (ty - ay) * ey) / l2
    tau = min(1.0, max(0.0, tau))
    qx = tx - ax - tau * ex
    qy = ty - ay - tau * ey
    ratio = math.sqrt(qx * qx + qy * qy) / le
    if ratio >= far_ratio:
        counts[i, 2] += 1
        _gauss_sum(tx, ty, ax, ay, bx, by, le, x_far, w_far, 1, period, kper, False, buf)
        return True
    counts[i, 1] += 1
    if ratio < worst[i]:
        worst[i] = ratio
        worst_e[i] = e
    if ratio < min_ratio:
        return False
    panels = 1
    if ratio < panel_ratio:
        panels = 1 << int(math.ceil(math.log2(panel_ratio / ratio)))
    _gauss_sum(tx, ty, ax, ay, bx, by, le, x_near, w_near, panels, period, kper, False, buf)
    return True


@nb.njit(cache=True, parallel=True)
def assemble_numba(targets, target_nodes, a, b, elems, n_nodes, period,
                   x_far, w_far, x_near, w_near, x_touch, w_touch,
                   far_ratio, panel_ratio, min_ratio, log_shift, w_nodes):
    """Dense G (2T × 2N) and the smallest distance ratio of any near pair
    (or the offending pair when it falls below min_ratio: returned as
    (ratio, i, e) for the caller to raise)."""
    T = targets.shape[0]
    M = a.shape[0]
    G = np.zeros((2 * T, 2 * n_nodes))
    kper = 2.0 * math.pi / period if period > 0 else 0.0
    worst = np.full(T, np.inf)
    worst_e = np.full(T, -1)
    counts = np.zeros((T, 3), dtype=np.int64)
    for i in nb.prange(T):
        buf = np.zeros(6)
        for e in range(M):
            if not _pair(i, e, targets, target_nodes, a, b, elems, period, kper, x_far, w_far, x_near, w_near,
                         x_touch, w_touch, far_ratio, panel_ratio, min_ratio, buf, counts, worst, worst_e):
                continue
            na = elems[e, 0]
            nbn = elems[e, 1]
            r0 = 2 * i
            G[r0, 2 * na] += buf[0]
            G[r0, 2 * na + 1] += buf[1]
            G[r0 + 1, 2 * na] += buf[1]
            G[r0 + 1, 2 * na + 1] += buf[2]
            G[r0, 2 * nbn] += buf[3]
            G[r0, 2 * nbn + 1] += buf[4]
            G[r0 + 1, 2 * nbn] += buf[4]
            G[r0 + 1, 2 * nbn + 1] += buf[5]
        if log_shift != 0.0:  # -ln R -> -ln(R/ℓ): + ln(ℓ) ∫N_j ds on the diagonal blocks
            for j in range(n_nodes):
                G[2 * i, 2 * j] += log_shift * w_nodes[j]
                G[2 * i + 1, 2 * j + 1] += log_shift * w_nodes[j]
    G *= _INV_4PI
    return G, worst, worst_e, counts


@nb.njit(cache=True, parallel=True)
def assemble_numba_update(targets, target_nodes, a, b, elems, n_nodes, period,
                          x_far, w_far, x_near, w_near, x_touch, w_touch,
                          far_ratio, panel_ratio, min_ratio, log_shift, w_nodes,
                          Gof, ldo, row_src, col_src, dirty_elems, Gf, ld):
    """``assemble_numba`` for a geometry of which most is an earlier one
    translated (``assembly_reuse``): the entry (target i, node j) is copied
    from G_old[row_src[i], col_src[j]] when both are >= 0, and integrated
    otherwise.  A column with col_src[j] < 0 gets the integrals of the
    elements in ``dirty_elems`` (which must hold every element touching such
    a node); a row with row_src[i] < 0 is integrated in full.  Integrated
    entries are summed in the same order as ``assemble_numba`` (the skipped
    elements add exact zeros), so they equal its entries bit for bit.
    G_old and the output G (2T × 2N each, in separate memory) are given as
    flat buffers with their row strides: G[r, c] = Gf[r * ld + c] (one
    compiled signature whether G is a matrix of its own or the block of a
    larger system).  Every entry of G is written, so it needs no clearing: resident
    buffers reused from phase to phase save the page faults of a fresh
    array (≈ 0.1 s per 134 MB).  Returns (worst, worst_e, counts) as ``assemble_numba``
    (G filled in place); the counts cover the integrated pairs only."""
    T = targets.shape[0]
    M = a.shape[0]
    kper = 2.0 * math.pi / period if period > 0 else 0.0
    worst = np.full(T, np.inf)
    worst_e = np.full(T, -1)
    counts = np.zeros((T, 3), dtype=np.int64)
    nd = dirty_elems.size
    for i in nb.prange(T):
        buf = np.zeros(6)
        r0 = 2 * i
        ri = row_src[i]
        full = ri < 0
        s0 = 2 * ri
        for j in range(n_nodes):
            cj = col_src[j]
            if full or cj < 0:
                Gf[(r0) * ld + 2 * j] = 0.0
                Gf[(r0) * ld + 2 * j + 1] = 0.0
                Gf[(r0 + 1) * ld + 2 * j] = 0.0
                Gf[(r0 + 1) * ld + 2 * j + 1] = 0.0
            else:
                Gf[(r0) * ld + 2 * j] = Gof[(s0) * ldo + 2 * cj]
                Gf[(r0) * ld + 2 * j + 1] = Gof[(s0) * ldo + 2 * cj + 1]
                Gf[(r0 + 1) * ld + 2 * j] = Gof[(s0 + 1) * ldo + 2 * cj]
                Gf[(r0 + 1) * ld + 2 * j + 1] = Gof[(s0 + 1) * ldo + 2 * cj + 1]
        n_e = M if full else nd
        for k in range(n_e):
            e = k if full else dirty_elems[k]
            if not _pair(i, e, targets, target_nodes, a, b, elems, period, kper, x_far, w_far, x_near, w_near,
                         x_touch, w_touch, far_ratio, panel_ratio, min_ratio, buf, counts, worst, worst_e):
                continue
            na = elems[e, 0]
            nbn = elems[e, 1]
            if full or col_src[na] < 0:
                Gf[(r0) * ld + 2 * na] += buf[0]
                Gf[(r0) * ld + 2 * na + 1] += buf[1]
                Gf[(r0 + 1) * ld + 2 * na] += buf[1]
                Gf[(r0 + 1) * ld + 2 * na + 1] += buf[2]
            if full or col_src[nbn] < 0:
                Gf[(r0) * ld + 2 * nbn] += buf[3]
                Gf[(r0) * ld + 2 * nbn + 1] += buf[4]
                Gf[(r0 + 1) * ld + 2 * nbn] += buf[4]
                Gf[(r0 + 1) * ld + 2 * nbn + 1] += buf[5]
        for j in range(n_nodes):
            if full or col_src[j] < 0:
                if log_shift != 0.0:
                    Gf[(r0) * ld + 2 * j] += log_shift * w_nodes[j]
                    Gf[(r0 + 1) * ld + 2 * j + 1] += log_shift * w_nodes[j]
                Gf[(r0) * ld + 2 * j] *= _INV_4PI
                Gf[(r0) * ld + 2 * j + 1] *= _INV_4PI
                Gf[(r0 + 1) * ld + 2 * j] *= _INV_4PI
                Gf[(r0 + 1) * ld + 2 * j + 1] *= _INV_4PI
    return worst, worst_e, counts


@nb.njit(cache=True)
def first_crossing_numba(a, b, elems, period):
    """Compiled twin of ``geometry.find_crossing``: (i, j) of the first two
    elements that share no node and intersect, or (-1, -1)."""
    M = a.shape[0]
    for i in range(M):
        px, py = a[i, 0], a[i, 1]
        rx, ry = b[i, 0] - px, b[i, 1] - py
        for j in range(i + 1, M):
            if (elems[i, 0] == elems[j, 0] or elems[i, 0] == elems[j, 1]
                    or elems[i, 1] == elems[j, 0] or elems[i, 1] == elems[j, 1]):
                continue
            sh = 0.0
            if period > 0:
                sh = period * np.round((0.5 * (a[i, 0] + b[i, 0]) - 0.5 * (a[j, 0] + b[j, 0])) / period)
            qx, qy = a[j, 0] + sh, a[j, 1]
            sx, sy = b[j, 0] - a[j, 0], b[j, 1] - a[j, 1]
            den = rx * sy - ry * sx
            # (nearly) parallel segments, e.g. two elements of one straight
            # hair, are never counted as crossing
            if abs(den) <= 1e-9 * math.sqrt((rx * rx + ry * ry) * (sx * sx + sy * sy)):
                continue
            t = ((qx - px) * sy - (qy - py) * sx) / den
            u = ((qx - px) * ry - (qy - py) * rx) / den
            if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
                return i, j
    return -1, -1


@nb.njit(cache=True)
def first_pair_crossing_numba(P, Q, I, J, period):
    """Compiled twin of ``FlexibleFSI.find_crossing``: the index k of the
    first listed element pair (I[k], J[k]) that properly cross (strict
    orientation tests on both segments), or -1.  P, Q: (n_elems, 2) element
    end points; period > 0: compare against the nearest periodic image."""
    for k in range(I.size):
        i, j = I[k], J[k]
        px, py = P[i, 0], P[i, 1]
        rx, ry = Q[i, 0] - px, Q[i, 1] - py
        qx, qy = P[j, 0], P[j, 1]
        sx, sy = Q[j, 0] - qx, Q[j, 1] - qy
        if period > 0:
            mid = 0.5 * (px + Q[i, 0]) - 0.5 * (qx + Q[j, 0])
            qx += period * np.round(mid / period)
        o1 = rx * (qy - py) - ry * (qx - px)
        o2 = rx * (qy + sy - py) - ry * (qx + sx - px)
        o3 = sx * (py - qy) - sy * (px - qx)
        o4 = sx * (py + ry - qy) - sy * (px + rx - qx)
        if o1 * o2 < 0.0 and o3 * o4 < 0.0:
            return k
    return -1
