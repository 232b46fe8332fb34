"""Short-range steric repulsion between elements that are not neighbours
(hair–hair and hair–flagellum), for the implicit FSI (issue 10, section 1).

Units: lengths [λ], times [T], μ = 1; forces per unit depth [μλ/T], energies
per unit depth [μλ²/T].

Why
---
Floppy mastigonemes (Fm ≳ 2) are folded by the flow onto the flagellum and
onto each other (paper, discussion of Fig. 6a: "the deformed mastigonemes
start interacting with each other (or with the base flagellum) ...
hydrodynamic (lubrication) interactions prevent them from coming any closer").
A linear-element Stokeslet discretisation cannot resolve the lubrication
film once the gap is a small fraction of an element, so without a contact
model the hairs drift into each other and through the flagellum.  This
module adds the minimal physics that keeps the gap open: a barrier acting
only within a gap δ, which stands in for the unresolved lubrication layer.

Potential
---------
Between two straight segments in the plane that do not cross, the smallest
distance is attained at an end point of one of them, so node–segment pairs
cover segment–segment contact exactly.  For a node p and a segment [a, b]
with distance d (closest point q = a + τ(b − a), τ ∈ [0, 1]) the energy is
the smoothly clamped log barrier of Incremental Potential Contact (Li et
al., ACM Trans. Graph. 39, 49 (2020)),

    E = w_p κ b(d),   b(d) = −(d − δ)² ln(d/δ)  for d < δ,  0 otherwise,

C² at d = δ and → ∞ as d → 0, so no converged state can have d ≤ 0: the
hairs cannot cross.  w_p [λ] is the node's tributary length (half its
elements' reference lengths), so κ b'(d) is a force per unit length, and

    κ = k_c · μ ω A / δ            [μ/(T λ)],

so that at d = δ/2 the barrier's pressure |κ b'(d)| ≈ 1.2 k_c μ ω A, with
μ·(ωA)/λ the scale of the flagellum's viscous traction.  Defaults: k_c = 100
(``STIFFNESS``: under the loads of folded hairs at Fm = 10 the gap then
stays near 0.4 δ; with k_c = 1 it closed to 0.01 δ) and

    δ = max(0.05 H, 0.4 / n_per_wavelength)  [λ]   (``default_delta``),

1/160 λ at H* = 1/8 on the default mesh.  Why not smaller: the collocation
drag matrix M G⁻¹ of linear elements loses positive definiteness (negative
dissipation, and then Newton fails) once a hair comes closer to an element
than a fraction of that element's length; measured at the default mesh, a
hair tip 0.07 flagellum elements from the flagellum still gives a positive
drag matrix, 0.04 does not (a hair folded flat needs about 1 element), and
on a coarse mesh (32 elements per λ) δ = 0.05 H let floppy hairs reach
that regime, hence the floor in elements.

Pairs: every hair node against every element that does not contain it and
is not on the node's own hair side (self-contact of one Euler–Bernoulli hair
needs a fold sharper than its elements allow), and every flagellum node
against every hair element not on a hair rooted at that node.  Only pairs
whose body-frame x-ranges (with the hairs' reach H) overlap can ever touch
and are kept.  The flagellum is prescribed: forces on its nodes are taken up
by the actuation and drop out; forces on hair nodes enter the beam
equilibrium with their tangent (``forces``): each pair's exact Hessian
projected onto its positive semi-definite part, as IPC does, because the
repulsion times the curvature of the distance is a negative tangential
stiffness at a corner contact (large as the gap closes) that makes the
Newton matrix indefinite; where no pair is active (or its Hessian is PSD)
Newton stays exact.

Neighbour list
--------------
Most candidate pairs are far apart at any moment (11 488 pairs on the
environments' swimmer, a few dozen within δ).  The point–segment distance is
1-Lipschitz in each point, so with every node displaced by at most m [λ]
from a reference configuration where a pair's distance was d_ref, its
distance now is at least d_ref − 2m.  ``near`` keeps the reference distances
(rebuilt when some node has moved by more than ``SKIN_PER_H`` · H) and hands
each evaluation only the pairs with d_ref − 2m below the range asked for (δ
for the barrier, 0 for a collision along a path, whose displacements add to
m).  Excluded pairs provably contribute nothing, so ``forces``,
``first_contact`` and ``min_distance`` give the same numbers as a sweep over
all pairs (tested), at a fraction of the cost.

Safe steps
----------
``first_contact`` is a continuous collision test on a linear update
pos + α Δpos: for each node–segment pair, the first α at which the node
reaches the segment (the root of a quadratic).  The FSI's Newton line search
starts from ``safe_step`` (a fraction of that α), and a predicted
configuration that cannot be reached from the last one without contact is
refused (the step is halved), so every iterate stays uncrossed and the
barrier is always evaluated on the physical side.
"""
from __future__ import annotations

import numpy as np

from ._contact_numba import (first_contact_numba, listed_distances_numba, max_displacement_numba, max_norm_numba,
                             pair_distances_numba, pairs_below_numba)

DELTA_PER_H = 0.05  # δ / H: the barrier's range as a fraction of the hair height
DELTA_PER_ELEMENT = 0.4  # ... and at least this many flagellum elements (1/n_per_wavelength)
STIFFNESS = 100.0  # k_c: barrier pressure at d = δ/2 is ~1.2 k_c μ ω A
SAFE_FRACTION = 0.8  # a line search starts at this fraction of the first contact along the update
SKIN_PER_H = 0.1  # [H] the neighbour list is rebuilt once a node has moved this far from its reference
_LIST_SLACK = 1e-9  # [λ] added to the neighbour-list bounds (round-off in d_ref)
_NO_PAIRS = np.zeros(0, dtype=np.intp)


def default_delta(params) -> float:
    """The default barrier range δ [λ]: max(DELTA_PER_H · H, DELTA_PER_ELEMENT
    flagellum elements); both are 1/160 λ at H* = 1/8 on the default mesh."""
    return max(DELTA_PER_H * params.H, DELTA_PER_ELEMENT / params.n_per_wavelength)


def barrier(d, delta):
    """b(d) = −(d − δ)² ln(d/δ) for 0 < d < δ (0 beyond), and b', b''."""
    d = np.asarray(d, dtype=float)
    act = d < delta
    x = np.where(act, np.maximum(d, 1e-300), delta)  # (d <= 0 is refused by the callers)
    lg = np.log(x / delta)
    u = x - delta
    b = -u * u * lg
    b1 = -2.0 * u * lg - u * u / x
    b2 = -2.0 * lg - 4.0 * u / x + u * u / (x * x)
    z = np.zeros_like(x)
    return np.where(act, b, z), np.where(act, b1, z), np.where(act, b2, z)


def point_segment(p, a, b):
    """Distance from points p to segments [a, b] (all (m, 2)), its gradient
    (m, 6) with respect to (p, a, b) and Hessian (m, 6, 6).

    Interior projection: D = |r|² − (r·e)²/(e·e) with r = p − a, e = b − a;
    end projection: D = |p − a|² (or |p − b|²); then d = √D,
    ∇d = ∇D/(2d), ∇²d = ∇²D/(2d) − ∇D ∇Dᵀ/(4d³)."""
    p, a, b = (np.asarray(v, dtype=float) for v in (p, a, b))
    m = p.shape[0]
    r = p - a
    e = b - a
    c = np.einsum("ij,ij->i", e, e)
    s = np.einsum("ij,ij->i", r, e)
    tau = s / c
    gD = np.zeros((m, 6))
    hD = np.zeros((m, 6, 6))
    I2 = np.eye(2)
    # chain matrices from (r, e) to z = (p, a, b): r = p − a, e = b − a
    Tr = np.zeros((2, 6))
    Tr[:, 0:2], Tr[:, 2:4] = I2, -I2
    Te = np.zeros((2, 6))
    Te[:, 4:6], Te[:, 2:4] = I2, -I2
    T = np.vstack([Tr, Te])  # (4, 6)
    interior = (tau > 0.0) & (tau < 1.0)
    D = np.empty(m)
    if interior.any():
        ri, ei, ci, si = r[interior], e[interior], c[interior], s[interior]
        D[interior] = np.einsum("ij,ij->i", ri, ri) - si * si / ci
        dr = 2.0 * ri - 2.0 * (si / ci)[:, None] * ei
        de = -2.0 * (si / ci)[:, None] * ri + 2.0 * (si * si / (ci * ci))[:, None] * ei
        g4 = np.concatenate([dr, de], axis=1)
        Hrr = 2.0 * I2[None] - 2.0 * ei[:, :, None] * ei[:, None, :] / ci[:, None, None]
        Hre = (-2.0 * (si / ci)[:, None, None] * I2[None] - 2.0 * ei[:, :, None] * ri[:, None, :] / ci[:, None, None]
               + 4.0 * (si / ci**2)[:, None, None] * ei[:, :, None] * ei[:, None, :])
        Hee = (-2.0 * ri[:, :, None] * ri[:, None, :] / ci[:, None, None]
               + 4.0 * (si / ci**2)[:, None, None] * (ri[:, :, None] * ei[:, None, :] + ei[:, :, None] * ri[:, None, :])
               + 2.0 * (si * si / ci**2)[:, None, None] * I2[None]
               - 8.0 * (si * si / ci**3)[:, None, None] * ei[:, :, None] * ei[:, None, :])
        H4 = np.zeros((ri.shape[0], 4, 4))
        H4[:, :2, :2] = Hrr
        H4[:, :2, 2:] = Hre
        H4[:, 2:, :2] = np.swapaxes(Hre, 1, 2)
        H4[:, 2:, 2:] = Hee
        gD[interior] = g4 @ T
        hD[interior] = T.T[None] @ H4 @ T[None]
    for end, sel in ((0, ~interior & (tau <= 0.0)), (1, ~interior & (tau > 0.0))):
        if not sel.any():
            continue
        w = p[sel] - (a[sel] if end == 0 else b[sel])
        D[sel] = np.einsum("ij,ij->i", w, w)
        k = 2 if end == 0 else 4  # columns of the end node
        gD[sel, 0:2] = 2.0 * w
        gD[sel, k:k + 2] = -2.0 * w
        h = np.zeros((6, 6))
        h[0:2, 0:2] = 2.0 * I2
        h[k:k + 2, k:k + 2] = 2.0 * I2
        h[0:2, k:k + 2] = -2.0 * I2
        h[k:k + 2, 0:2] = -2.0 * I2
        hD[sel] = h
    d = np.sqrt(np.maximum(D, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        g = gD / (2.0 * d[:, None])
        H = hD / (2.0 * d[:, None, None]) - gD[:, :, None] * gD[:, None, :] / (4.0 * d[:, None, None] ** 3)
    return d, g, H


class ContactModel:
    """The barrier of the module docstring on one FSI mesh.

    Args:
        topo: the ``geometry.Topology``; params: the ``SwimmerParams``.
        hair_dof: (n_nodes,) index of each node's first translational dof in
            the hair dof vector (3 per free hair node), or −1 for a
            prescribed (flagellum) node.
        delta: the barrier's range δ [λ] (default DELTA_PER_H · H).
        stiffness: k_c (dimensionless, default STIFFNESS).
        psd: project each pair's tangent onto its positive semi-definite
            part (default; ``forces``), else the exact tangent.
    """

    def __init__(self, topo, params, hair_dof, *, delta=None, stiffness=STIFFNESS, psd=True):
        self.psd = bool(psd)
        self.delta = float(default_delta(params) if delta is None else delta)  # [λ]
        if not (self.delta > 0 and np.isfinite(self.delta)):
            raise ValueError(f"contact delta={delta!r} must be positive and finite")
        self.stiffness = float(stiffness)
        if not (self.stiffness > 0 and np.isfinite(self.stiffness)):
            raise ValueError(f"contact stiffness={stiffness!r} must be positive and finite")
        omega = 2.0 * np.pi
        self.kappa = self.stiffness * omega * params.A / self.delta  # [μ/(T λ)]
        self.topo = topo
        self.hair_dof = np.asarray(hair_dof)
        E = topo.elems
        n_flag = topo.n_flag
        hn = topo.hair_nodes
        n_h, _, nh1 = hn.shape
        # chain (hair, side) of every hair element and node; -1 for the flagellum
        n_fe = E.shape[0] - n_h * 2 * (nh1 - 1)
        elem_chain = np.full(E.shape[0], -1)
        elem_chain[n_fe:] = np.repeat(np.arange(n_h * 2), nh1 - 1)
        elem_root = np.full(E.shape[0], -1)
        elem_root[n_fe:] = np.repeat(topo.hair_roots, 2 * (nh1 - 1))
        node_chain = np.full(topo.n_nodes, -1)
        node_chain[hn[:, :, 1:].reshape(-1)] = np.repeat(np.arange(n_h * 2), nh1 - 1)
        # tributary length of every node [λ] (reference lengths: the rigid shape)
        from .geometry import body_state, element_endpoints

        pos0, _ = body_state(params, topo, 0.0)
        ea, eb = element_endpoints(topo, pos0)
        le = np.hypot(*(eb - ea).T)
        self.w = 0.5 * (np.bincount(E[:, 0], le, topo.n_nodes) + np.bincount(E[:, 1], le, topo.n_nodes))
        # static reach in body-frame x
        Xn = np.zeros(topo.n_nodes)
        Xn[topo.flag_nodes] = topo.X
        reach = np.zeros(topo.n_nodes)
        for j in range(n_h):
            Xn[hn[j, :, 1:]] = topo.hair_X[j]
            reach[hn[j, :, 1:]] = 1.05 * params.H
        Xa, Xb = Xn[E[:, 0]], Xn[E[:, 1]] + topo.elem_shift[:, 0]
        e_lo = np.minimum(Xa - reach[E[:, 0]], Xb - reach[E[:, 1]])
        e_hi = np.maximum(Xa + reach[E[:, 0]], Xb + reach[E[:, 1]])
        P, Q = np.meshgrid(np.arange(topo.n_nodes), np.arange(E.shape[0]), indexing="ij")
        P, Q = P.ravel(), Q.ravel()
        is_hair_node = node_chain[P] >= 0
        is_hair_elem = elem_chain[Q] >= 0
        keep = (E[Q, 0] != P) & (E[Q, 1] != P)
        keep &= is_hair_node | is_hair_elem  # flagellum against flagellum: prescribed, never
        keep &= ~(is_hair_node & (node_chain[P] == elem_chain[Q]))  # own hair side
        keep &= ~(~is_hair_node & is_hair_elem & (elem_root[Q] == P))  # a root against its own hairs
        shift = np.zeros(P.size)
        n_lo, n_hi = Xn[P] - reach[P], Xn[P] + reach[P]
        if topo.period is not None:
            per = topo.period
            mid_n, mid_e = 0.5 * (n_lo + n_hi), 0.5 * (e_lo[Q] + e_hi[Q])
            shift = per * np.round((mid_n - mid_e) / per)
        gap = np.maximum(n_lo - (e_hi[Q] + shift), (e_lo[Q] + shift) - n_hi)
        keep &= gap <= self.delta
        self.P, self.A, self.B = P[keep], E[Q[keep], 0], E[Q[keep], 1]
        self.Bshift = topo.elem_shift[Q[keep]].copy()
        self.Bshift[:, 0] += shift[keep]
        self.Ashift = np.zeros_like(self.Bshift)
        self.Ashift[:, 0] = shift[keep]
        self.elem = Q[keep]
        # dof indices of (p, a, b) translational components, −1 where prescribed
        def dofs(nodes):
            base = self.hair_dof[nodes]
            return np.where(base[:, None] >= 0, base[:, None] + np.arange(2)[None, :], -1)

        self.dofs = np.concatenate([dofs(self.P), dofs(self.A), dofs(self.B)], axis=1)  # (m, 6)
        # pairs that join two hair chains (hair–hair between different hair
        # sides): only these couple the chains' blocks of the beam tangent
        ch = np.stack([node_chain[self.P], node_chain[self.A], node_chain[self.B]], axis=1)
        first = np.max(ch, axis=1)
        self.joins_chains = np.any((ch >= 0) & (ch != first[:, None]), axis=1)
        self.n_pairs = self.P.size
        self._Ashift_c = np.ascontiguousarray(self.Ashift, dtype=float)  # (the compiled sweep's layout)
        self._Bshift_c = np.ascontiguousarray(self.Bshift, dtype=float)
        self.skin = SKIN_PER_H * params.H  # [λ]
        self._ref_pos = None  # neighbour list: reference node positions [λ] ...
        self._ref_d = None  # ... and every pair's distance there [λ]
        self.nrebuild = 0

    def near(self, pos, reach=0.0, rng=None):
        """Indices of the pairs whose distance can be below ``rng`` [λ]
        (default δ) at ``pos`` or anywhere within ``reach`` [λ] of it (every
        node moved by at most ``reach``): d_ref − 2(m + reach) < rng, with m
        the largest node displacement from the list's reference (module
        docstring, "Neighbour list")."""
        rng = self.delta if rng is None else float(rng)
        m = 0.0
        pos = np.ascontiguousarray(pos, dtype=float)
        if self._ref_pos is not None and self._ref_pos.shape == pos.shape:
            m = self._displacement(pos)
        if self._ref_pos is None or self._ref_pos.shape != pos.shape or not m <= self.skin:
            self._ref_pos = np.array(pos, dtype=float)
            self._ref_d = self._distances(self._ref_pos, None)
            self._ref_dmin = float(self._ref_d.min()) if self._ref_d.size else np.inf
            self.nrebuild += 1
            m = 0.0
        if self._ref_dmin - 2.0 * (m + reach) >= rng + _LIST_SLACK:  # no pair can be that close
            return _NO_PAIRS
        return pairs_below_numba(self._ref_d, 2.0 * (m + reach), rng + _LIST_SLACK)

    def _displacement(self, pos) -> float:
        """The largest node displacement [λ] from the list's reference
        (compiled: ``_contact_numba.max_displacement_numba``)."""
        return float(max_displacement_numba(np.ascontiguousarray(pos, dtype=float), self._ref_pos))

    def _distances(self, pos, idx, compiled=True):
        if compiled:  # the full sweep (a rebuild of the list) or the listed pairs: compiled, the same numbers
            pos = np.ascontiguousarray(pos, dtype=float)
            if idx is None:
                return pair_distances_numba(pos, self.P, self.A, self.B, self._Ashift_c, self._Bshift_c)
            return listed_distances_numba(pos, self.P, self.A, self.B, self._Ashift_c, self._Bshift_c,
                                          np.asarray(idx, dtype=np.intp))
        P, A, B = (self.P, self.A, self.B) if idx is None else (self.P[idx], self.A[idx], self.B[idx])
        As, Bs = (self.Ashift, self.Bshift) if idx is None else (self.Ashift[idx], self.Bshift[idx])
        p, a, b = pos[P], pos[A] + As, pos[B] + Bs
        e = b - a
        tau = np.clip(np.einsum("ij,ij->i", p - a, e) / np.einsum("ij,ij->i", e, e), 0.0, 1.0)
        return np.hypot(*(p - a - tau[:, None] * e).T)

    def min_distance(self, pos) -> float:
        """The smallest pair distance [λ] at ``pos`` (inf without pairs),
        exact, from the neighbour list: only pairs whose lower bound
        d_ref − 2m lies below the smallest upper bound d_ref + 2m can be it."""
        if self.n_pairs == 0:
            return float("inf")
        self.near(pos, rng=0.0)  # refreshes the list if needed
        m = self._displacement(pos)
        ub = float(self._ref_d.min()) + 2.0 * m
        idx = np.nonzero(self._ref_d - 2.0 * m <= ub + _LIST_SLACK)[0]
        return float(self._distances(pos, idx).min())

    def gap_at_least(self, pos, gap: float) -> bool:
        """Whether every pair distance at ``pos`` is at least ``gap`` [λ]:
        ``min_distance(pos) >= gap``, decided from the neighbour list's lower
        bound d_ref − 2m alone where that suffices (no pair is evaluated)."""
        if self.n_pairs == 0:
            return True
        self.near(pos, rng=0.0)  # refreshes the list if needed
        m = self._displacement(pos)
        if self._ref_dmin - 2.0 * m >= gap:
            return True
        return self.min_distance(pos) >= gap

    def distances(self, pos):
        """Distance [λ] of every candidate pair at node positions ``pos``."""
        return self._distances(pos, None)

    def energy(self, pos) -> float:
        """Barrier energy per unit depth [μλ²/T] (inf if a gap is closed)."""
        d = self.distances(pos)
        if np.any(d <= 0):
            return float("inf")
        b, _, _ = barrier(d, self.delta)
        return float(self.kappa * (self.w[self.P] * b).sum())

    def forces(self, pos, ndof):
        """The barrier's generalised force ∂E/∂d on the hair dofs (ndof,)
        [μλ/T] (added to F_int: it is an internal force of the swimmer) and
        its tangent (ndof, ndof), plus the smallest gap [λ]."""
        F = np.zeros(ndof)
        K = np.zeros((ndof, ndof))
        self.add_forces(pos, F, K)
        return F, K, self.min_distance(pos)

    def add_forces(self, pos, F, K) -> int:
        """Add the barrier's force and tangent (``forces``) into F (ndof,)
        and K (ndof, ndof) in place (K None: the force only); only the pairs
        of the neighbour list are evaluated.  Returns the number of active
        pairs (d < δ)."""
        out = self._active_terms(pos, F, K is not None)
        if out is None:
            return 0
        n_act, uk, Ku, _ = out
        if K is not None:
            K[np.ix_(uk, uk)] += Ku
        return n_act

    def tangent_terms(self, pos, ndof):
        """The barrier's tangent as (dofs uk, their block Ku (len(uk),
        len(uk)), whether an active pair joins two hair chains), or None
        with no active pair."""
        out = self._active_terms(pos, np.zeros(ndof), True)
        return None if out is None else out[1:]

    def _active_terms(self, pos, F, tangent):
        ndof = F.size
        cand = self.near(pos)
        if cand.size == 0:
            return None
        d_c = self._distances(pos, cand)
        act = cand[d_c < self.delta]
        if act.size == 0:
            return None
        if d_c.min() <= 0.0:
            raise FloatingPointError("contact: a gap has closed (d <= 0)")
        p = pos[self.P[act]]
        a = pos[self.A[act]] + self.Ashift[act]
        b = pos[self.B[act]] + self.Bshift[act]
        d, g, H = point_segment(p, a, b)
        _, b1, b2 = barrier(d, self.delta)
        wk = self.kappa * self.w[self.P[act]]
        f = (wk * b1)[:, None] * g  # (m, 6)
        dof = self.dofs[act]
        idx = np.where(dof < 0, ndof, dof)  # (−1: prescribed)
        u, inv = np.unique(idx, return_inverse=True)
        inv = inv.reshape(idx.shape)
        nu = u.size
        keep = u < ndof
        uk = u[keep]
        F[uk] += np.bincount(inv.ravel(), weights=f.ravel(), minlength=nu)[keep]
        if not tangent:
            return int(act.size), uk, None, None
        Kp = (wk * b2)[:, None, None] * g[:, :, None] * g[:, None, :] + (wk * b1)[:, None, None] * H
        if self.psd:
            # each pair's Hessian projected onto its positive semi-definite
            # part (as in IPC): the repulsion b' < 0 times the curvature of
            # the distance, -|b'| (I - n nᵀ)/d at a corner, is a negative
            # tangential stiffness that makes the Newton matrix indefinite
            lam, V = np.linalg.eigh(Kp)
            Kp = (V * np.maximum(lam, 0.0)[:, None, :]) @ np.swapaxes(V, 1, 2)
        # scatter onto the dofs the active pairs touch
        Ku = np.bincount((inv[:, :, None] * nu + inv[:, None, :]).ravel(), weights=Kp.ravel(),
                         minlength=nu * nu).reshape(nu, nu)
        return int(act.size), uk, Ku[np.ix_(keep, keep)], bool(self.joins_chains[act].any())

    def first_contact(self, pos, dpos, compiled=True) -> float:
        """Continuous collision test on the linear path pos + α dpos, α ∈
        [0, 1] (dpos (n_nodes, 2) [λ]): the smallest α at which a node
        reaches a segment of its pairs, or inf if none does.  For a node p and
        segment [a, b] the contact condition (p − a) × (b − a) = 0 is a
        quadratic in α; a root counts if the projection τ lies in [0, 1]
        there.  Exact for the node–segment pairs, hence for segment–segment
        contact in 2D (module docstring)."""
        if self.n_pairs == 0:
            return float("inf")
        # only pairs that can close along the path (neighbour list, reach
        # = the largest node displacement of the update)
        dpos = np.ascontiguousarray(dpos, dtype=float)
        reach = float(max_norm_numba(dpos))
        k = self.near(pos, reach=reach, rng=0.0)
        if k.size == 0:
            return float("inf")
        if compiled:  # (``_contact_numba.first_contact_numba``: the same formulas; the numpy form below is its reference)
            return float(first_contact_numba(np.ascontiguousarray(pos, dtype=float), np.ascontiguousarray(dpos, dtype=float),
                                             self.P, self.A, self.B, self._Ashift_c, self._Bshift_c, k))
        P, A, B = self.P[k], self.A[k], self.B[k]
        p0, a0, b0 = pos[P], pos[A] + self.Ashift[k], pos[B] + self.Bshift[k]
        dp, da, db = dpos[P], dpos[A], dpos[B]
        r0, e0 = p0 - a0, b0 - a0
        dr, de = dp - da, db - da

        def cross(u, v):
            return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]

        c0 = cross(r0, e0)
        c1 = cross(r0, de) + cross(dr, e0)
        c2 = cross(dr, de)
        best = np.full(c0.size, np.inf)
        disc = c1 * c1 - 4.0 * c2 * c0
        scale = np.abs(c0) + np.abs(c1) + np.abs(c2) + 1e-300
        quad = np.abs(c2) > 1e-12 * scale
        with np.errstate(divide="ignore", invalid="ignore"):
            sq = np.sqrt(np.maximum(disc, 0.0))
            # numerically stable roots
            qq = -0.5 * (c1 + np.copysign(sq, c1))
            roots = [np.where(quad, qq / c2, -c0 / c1), np.where(quad, c0 / qq, np.inf)]
        ok_disc = ~quad | (disc >= 0)
        for al in roots:
            al = np.where(ok_disc & np.isfinite(al), al, np.inf)
            cand = (al >= 0.0) & (al <= 1.0)
            if not cand.any():
                continue
            alc = np.where(cand, al, 0.0)
            r = r0 + alc[:, None] * dr
            e = e0 + alc[:, None] * de
            with np.errstate(divide="ignore", invalid="ignore"):
                tau = np.einsum("ij,ij->i", r, e) / np.einsum("ij,ij->i", e, e)
            hit = cand & (tau >= 0.0) & (tau <= 1.0)
            best = np.where(hit, np.minimum(best, al), best)
        # a pair already in contact (d = 0 at α = 0) also counts
        return float(best.min())

    def safe_step(self, pos, dpos) -> float:
        """The largest step fraction α ≤ 1 along pos + α dpos that stays
        clear of contact: SAFE_FRACTION of the first contact, or 1."""
        ac = self.first_contact(pos, dpos)
        return 1.0 if not np.isfinite(ac) or ac > 1.0 else SAFE_FRACTION * ac
