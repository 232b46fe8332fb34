"""Compiled helpers of the FSI's Newton iteration (``fsi_problem``,
``fsi_newton``): exact twins of a few numpy one-liners that a step calls
tens of times on small arrays, where numpy's per-call cost was most of
their time.  Each returns the numpy form's number bit for bit (max, abs and
comparisons are exact), tested in ``tests/physics/test_fsi_numba.py``."""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from ._beam_numba import element_state_numba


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


@nb.njit(cache=True)
def hair_velocity(pos, hn, r1, rdot, cs, sn, om, rel_n, prev, wcoef, c, dt, u, Omn, nf):
    """The hair nodes' part of ``FSIStepper.velocity_operator`` (root-frame
    schemes), written into u (n_nodes, 2) [λ/T] and Omn (n_hn,) [rad/T]:
    per hair node x on its root's frame (r1, θ_r: cos cs, sin sn, rate om
    [rad/T], root velocity rdot [λ/T]), with ρ_n = rel_n and, if
    ``wcoef`` ≠ 0, the previous shape prev,

        drho = −c ρ_n − wcoef (ρ_n − ρ_{n−1}),   x_n − r = pos − r1,
        u = (ṙ + Ω S (x_n − r)) + (c (x_n − r) + Q drho) / Δt.

    The numpy form's operations in its order (``velocity_operator``)."""
    nh, ns, nn = hn.shape
    for j in range(nh):
        for s in range(ns):
            for i in range(nn):
                node = hn[j, s, i]
                d0 = -c * rel_n[j, s, i, 0]
                d1 = -c * rel_n[j, s, i, 1]
                if wcoef != 0.0:
                    d0 = d0 - wcoef * (rel_n[j, s, i, 0] - prev[j, s, i, 0])
                    d1 = d1 - wcoef * (rel_n[j, s, i, 1] - prev[j, s, i, 1])
                x0 = pos[node, 0] - r1[j, 0]
                x1 = pos[node, 1] - r1[j, 1]
                q0 = cs[j] * d0 - sn[j] * d1
                q1 = sn[j] * d0 + cs[j] * d1
                o = om[j]
                u[node, 0] = (rdot[j, 0] + o * -x1) + (c * x0 + q0) / dt
                u[node, 1] = (rdot[j, 1] + o * x0) + (c * x1 + q1) / dt
                Omn[node - nf] = o


@nb.njit(cache=True)
def hermite_chain_load(p1, p2, AX, TR, MO, idx, size):
    """The chains' load blocks (raveled, ``size`` long) of the Hermite
    load: each element's (6, 4) load matrix (``beam.element_load_matrix``,
    ends p1, p2 (m_e, 2) [λ]; coefficients AX, TR, MO (2, 2) of
    ``beam.HERMITE_LOAD``) scattered to ``idx`` as ``np.bincount`` does
    (the element's entries in C order, each added in turn), with the
    numpy forms' products in their order (``FSIProblem.element_loads``)."""
    out = np.zeros(size)
    m = p1.shape[0]
    for k in range(m):
        d0, d1 = p2[k, 0] - p1[k, 0], p2[k, 1] - p1[k, 1]
        l = math.hypot(d0, d1)
        e0, e1 = d0 / l, d1 / l
        n0, n1 = -e1, e0
        base = 24 * k
        for i in range(2):
            for comp in range(3):
                for j in range(2):
                    for b in range(2):
                        if comp < 2:
                            ea = e0 if comp == 0 else e1
                            na = n0 if comp == 0 else n1
                            eb = e0 if b == 0 else e1
                            nb_ = n0 if b == 0 else n1
                            v = l * (AX[i, j] * (ea * eb) + TR[i, j] * (na * nb_))
                        else:
                            v = MO[i, j] * l * l * (n0 if b == 0 else n1)
                        out[idx[base + (3 * i + comp) * 4 + 2 * j + b]] += v
    return out


@nb.njit(cache=True)
def beam_iterate(pos0, xh, nf, theta, clamp, he_a, he_b, he_first, he_clamp, he_theta_a, he_theta_b, l0, z, EA, EI,
                 force_idx, nd, pos, p1, p2, th_a, th_b, f):
    """The beams' part of ``StepSystem.evaluate`` in one pass: the node
    positions pos = pos0 with the hair nodes at xh (2 n_hn,) [λ]; the
    element ends p1, p2, angles th_a (the clamp angle at a clamped root),
    th_b [rad] and forces f (m_e, 6) (``_beam_numba.element_state_numba``);
    and the internal force F_int (nd,) scattered from f as ``np.bincount``
    does (each entry added in turn, a clamped dof to the dropped slot nd).
    The numpy forms' operations in their order (``FSIProblem.beam``).
    Returns (F_int, the index of a collapsed element or −1)."""
    nn = pos0.shape[0]
    for i in range(nf):
        pos[i, 0] = pos0[i, 0]
        pos[i, 1] = pos0[i, 1]
    for i in range(nf, nn):
        pos[i, 0] = xh[2 * (i - nf)]
        pos[i, 1] = xh[2 * (i - nf) + 1]
    m = he_a.size
    for e in range(m):
        a, b = he_a[e], he_b[e]
        p1[e, 0], p1[e, 1] = pos[a, 0], pos[a, 1]
        p2[e, 0], p2[e, 1] = pos[b, 0], pos[b, 1]
        th_b[e] = theta[he_theta_b[e]]
        th_a[e] = clamp[he_clamp[e]] if he_first[e] else theta[he_theta_a[e]]
    K = np.empty((0, 6, 6))
    bad = element_state_numba(p1, p2, th_a, th_b, l0, z, z, z, EA, EI, False, f, K, np.empty(m))
    F = np.zeros(nd + 1)
    if bad >= 0:
        return F[:nd], bad
    fr = f.ravel()
    for k in range(fr.size):
        F[force_idx[k]] += fr[k]
    return F[:nd], -1


@nb.njit(cache=True)
def step_residual(F, fluid_h, force):
    """The residual [F_int + L t; force] of ``StepSystem.evaluate`` (force
    = MRᵀ t, numpy's product: numba's BLAS call for it differs in the last
    bit) and whether it is finite."""
    nd, nr = F.size, force.size
    res = np.empty(nd + nr)
    for i in range(nd):
        res[i] = F[i] + fluid_h[i]
    for i in range(nr):
        res[nd + i] = force[i]
    ok = True
    for i in range(res.size):
        if not math.isfinite(res[i]):
            ok = False
            break
    return res, ok


@nb.njit(cache=True)
def _chain_solve(Kinv, r, out, sign):
    """out = sign · K⁻¹ r chain by chain (``Kinv @ r.reshape(nc, m, 1)``:
    numba's ``np.dot`` calls the same BLAS product as numpy's ``@``)."""
    nc, m = Kinv.shape[0], Kinv.shape[1]
    for c in range(nc):
        y = np.dot(Kinv[c], r[c * m:(c + 1) * m])
        for i in range(m):
            out[c * m + i] = sign * y[i]


@nb.njit(cache=True)
def newton_rhs(Kinv, res, nd, dpos, hp, c_dt, Om, N, res_fluid, has_fluid):
    """The right-hand side of the condensed Newton system
    (``FSIProblem.newton_matrix``'s ``solve``): −P_h B E K⁻¹ r_q on the hair
    rows, less the no-slip residual if given, and −r_ξ; B the hair-velocity
    operator (``fsi_integrator.NodeRate``: c_dt [1/T], Om (n_hn,) [rad/T]).
    The numpy form's operations in its order."""
    nr = res.size - nd
    z = np.empty(nd)
    _chain_solve(Kinv, res[:nd], z, 1.0)
    rhs = np.zeros(N + nr)
    for j in range(Om.size):
        x = z[dpos[2 * j]]
        y = z[dpos[2 * j + 1]]
        rhs[hp[2 * j]] = -(c_dt * x - Om[j] * y)
        rhs[hp[2 * j + 1]] = -(Om[j] * x + c_dt * y)
    if has_fluid:
        for i in range(N):
            rhs[i] = rhs[i] - res_fluid[i]
    for i in range(nr):
        rhs[N + i] = -res[nd + i]
    return rhs


@nb.njit(cache=True)
def newton_update(Kinv, res, nd, fl, s, N):
    """[−K⁻¹ (r_q + L δt); δξ] from the condensed solution s = [δt; δξ] and
    fl = L δt (``FSIProblem.newton_matrix``'s ``solve``)."""
    nr = res.size - nd
    w = np.empty(nd)
    for i in range(nd):
        w[i] = res[i] + fl[i]
    out = np.empty(nd + nr)
    _chain_solve(Kinv, w, out, -1.0)
    for i in range(nr):
        out[nd + i] = s[N + i]
    return out


@nb.njit(cache=True)
def add_newton_blocks(Kinv, Lc, nh, c_dt, Om, Cflat, idx):
    """Add each chain's block P_h B E K⁻¹ L to the Newton matrix (raveled,
    Cflat) at the flat indices idx (``FSIProblem._newton_block_index``);
    Kinv (n_chain, 3 nh, 3 nh), Lc (n_chain, 3 nh, q) the chains' load
    blocks, B the hair-velocity operator (c_dt [1/T], Om (n_hn,) [rad/T]).
    K⁻¹ L by numba's ``np.dot`` per chain (the BLAS product of numpy's
    stacked ``Kinv @ Lc``), then numpy's ``newton_matrix`` operations in
    their order.  Returns whether every added entry is finite."""
    nc, q = Kinv.shape[0], Lc.shape[2]
    ok = True
    for c in range(nc):
        Y = np.dot(Kinv[c], np.ascontiguousarray(Lc[c]))
        for i in range(nh):
            j = c * nh + i
            o = Om[j]
            base = (c * 2 * nh + 2 * i) * q
            for k in range(q):
                x, y = Y[3 * i, k], Y[3 * i + 1, k]
                d0 = c_dt * x - o * y
                d1 = o * x + c_dt * y
                if not (math.isfinite(d0) and math.isfinite(d1)):
                    ok = False
                Cflat[idx[base + k]] += d0
                Cflat[idx[base + q + k]] += d1
    return ok


@nb.njit(cache=True)
def merit_norm(res, rot, H):
    """‖r‖₂ with the entries at rot divided by H (``StepSystem.merit``'s
    numpy form: the same quotients, and ``np.linalg.norm``'s √(r·r) with
    the BLAS dot product, which numba's ``np.dot`` calls too)."""
    r = res.copy()
    for i in rot:
        r[i] = r[i] / H
    return math.sqrt(np.dot(r, r))


@nb.njit(cache=True)
def trial_iterate(dxh, theta, xi, trac, dw, dtr, alpha, dpos, drot, nd):
    """The iterate (Δx_h + α dw[dpos], θ + α dw[drot], ξ + α dw[nd:], t + α
    dtr) of the line search (elementwise: numpy's numbers)."""
    a = np.empty(dxh.size)
    for i in range(dxh.size):
        a[i] = dxh[i] + alpha * dw[dpos[i]]
    b = np.empty(theta.size)
    for i in range(theta.size):
        b[i] = theta[i] + alpha * dw[drot[i]]
    c = np.empty(xi.size)
    for i in range(xi.size):
        c[i] = xi[i] + alpha * dw[nd + i]
    d = np.empty(trac.size)
    for i in range(trac.size):
        d[i] = trac[i] + alpha * dtr[i]
    return a, b, c, d
