"""2D Euler–Bernoulli beam elements for the mastigonemes (paper Appendix,
Eqs. (A1)–(A8)), in a corotational form of the updated-Lagrangian method.

Units: lengths [λ], forces per unit depth [μλ/T], bending rigidity EI per unit
depth [μλ³/T], axial rigidity EA = E h per unit depth [μλ/T].

Element
-------
Each element joins two nodes with degrees of freedom d_e = (x1, y1, θ1, x2,
y2, θ2): node positions [λ] and the absolute angle of the beam's tangent at
the node [rad].  The paper writes the element in the frame of its deformed
configuration (updated Lagrangian, Eq. (A7): "the domain of integration was
chosen to be the deformed configuration") with the axial displacement u
interpolated linearly and the transverse displacement v by cubic Hermite
polynomials (Eq. (A6)), and the Lagrange strain of Eq. (A2),

    ε = du/dx + ½ (dv/dx)² ,       κ = d²v/dx² .

We take that local frame to be the element's current chord (angle β, length
l; reference length l0).  In the chord frame the transverse nodal
displacements vanish, v1 = v2 = 0, and the only local unknowns are

    u   = l - l0                          (axial stretch, linear field)
    φ_i = θ_i - θ_i⁰ - (β - β⁰)           (nodal rotations relative to the chord)

With the Hermite field v(x) = l0 (φ1 H₂(ξ) + φ2 H₄(ξ)) the strain measures of
Eq. (A2) integrate in closed form:

    ε  = u/l0 + (1/l0)∫ ½ v'² dx = u/l0 + (2φ1² - φ1φ2 + 2φ2²)/30
    ∫ EI κ² dx = (EI/l0) (4φ1² + 4φ1φ2 + 4φ2²)

so that the element energy is Π = ½ EA l0 ε² + ½ (EI/l0) φᵀ[[4,2],[2,4]]φ.
Differentiating once gives the internal force of Eq. (A7),
f_int = ∫(P Buᵀ + M Cvᵀ) dx with P = EA ε, and twice the tangent of Eq. (A7),

    K_e = ∫(Eh BuᵀBu + EI CvᵀCv + P BvᵀBv) dx ,

in local coordinates: Eh BuᵀBu → EA l0 g gᵀ with g = ∂ε/∂q, EI CvᵀCv →
(EI/l0)[[4,2],[2,4]], and the geometric stiffness P∫BvᵀBv dx restricted to the
rotation dofs → (P l0/30)[[4,-1],[-1,4]], which is exactly the rotational
block of the standard cubic-Hermite geometric stiffness (P/30l)·[[36, 3l, …]].
Its transverse-translation block (P/l)[[1,-1],[-1,1]] (the "string" term)
and the coupling terms come from the rotation of the chord frame itself,
the second derivatives of u and β with respect to d_e below.  This is the
corotational (Crisfield's "shallow-arch") element: the updated-Lagrangian
element of Eq. (A7) re-based on the current chord at every Newton iteration
instead of at every time step, so the two coincide as the rotation within an
increment → 0, while the corotational form stays exact for arbitrarily large
rigid rotations of the element (needed at Fm → 0, where a hair turns rigidly
by up to ±arctan(kA) each beat).  ``tests/physics/test_beam.py`` checks the
tangent against finite differences of the internal force, the linear limit
against PL³/(3EI), and large deflections against the elastica.

Chain
-----
A mastigoneme is a chain of n elements with node 0 clamped (position and
tangent angle prescribed by the root frame).  ``BeamChain`` assembles the
internal force F_int and the tangent K_t of Eq. (A8) for the 3n free dofs
(x_i, y_i, θ_i), i = 1..n.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def wrap_angle(a):
    """Map angles [rad] to (-π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


def element_state(p1, p2, th1, th2, l0, beta0, th10, th20, EA, EI, tangent=True):
    """Internal force and consistent tangent of corotational beam elements.

    All arguments broadcast over a leading element axis (shape (m,) or (m, 2)
    for positions).

    Args:
        p1, p2: (m, 2) current end-node positions [λ].
        th1, th2: (m,) current nodal tangent angles [rad].
        l0: (m,) reference length [λ]; beta0: (m,) reference chord angle [rad];
        th10, th20: (m,) reference nodal angles [rad] (= beta0 for a beam that
            is straight when unloaded).
        EA: axial rigidity E h per unit depth [μλ/T]; EI: bending rigidity per
            unit depth [μλ³/T] (scalars or (m,)).
        tangent: False skips K (returned as None): a Newton iteration on a
            reused matrix needs the forces only.

    Returns:
        f: (m, 6) internal nodal forces [μλ/T] and moments [μλ²/T] on the
            dofs (x1, y1, θ1, x2, y2, θ2) (the f_int of Eq. (A7)).
        K: (m, 6, 6) tangent ∂f/∂d_e (the K_e of Eq. (A7)), or None.
        P: (m,) axial force EA ε [μλ/T]; M1, M2: (m,) end moments [μλ²/T].
    """
    p1 = np.asarray(p1, dtype=float)
    p2 = np.asarray(p2, dtype=float)
    dx = p2[:, 0] - p1[:, 0]
    dy = p2[:, 1] - p1[:, 1]
    l = np.hypot(dx, dy)
    if np.any(~(l > 0)):
        raise ValueError("a beam element has collapsed to zero length")
    c, s = dx / l, dy / l
    beta = np.arctan2(dy, dx)
    rot = wrap_angle(beta - beta0)
    ph1 = wrap_angle(th1 - th10 - rot)
    ph2 = wrap_angle(th2 - th20 - rot)
    u = l - l0

    # local generalised coordinates q = (u, φ1, φ2)
    eps = u / l0 + (2.0 * ph1 * ph1 - ph1 * ph2 + 2.0 * ph2 * ph2) / 30.0
    P = EA * eps
    g = np.stack([1.0 / l0, (4.0 * ph1 - ph2) / 30.0, (4.0 * ph2 - ph1) / 30.0], axis=1)  # ∂ε/∂q
    kb = EI / l0
    M1 = kb * (4.0 * ph1 + 2.0 * ph2)
    M2 = kb * (2.0 * ph1 + 4.0 * ph2)
    fq = np.stack([P, P * l0 * g[:, 1] + M1, P * l0 * g[:, 2] + M2], axis=1)

    m = l.size
    r = np.zeros((m, 6))  # ∂u/∂d = ∂l/∂d
    r[:, 0], r[:, 1], r[:, 3], r[:, 4] = -c, -s, c, s
    z = np.zeros((m, 6))  # l ∂β/∂d
    z[:, 0], z[:, 1], z[:, 3], z[:, 4] = s, -c, -s, c
    zl = z / l[:, None]
    B = np.empty((m, 3, 6))  # ∂q/∂d
    B[:, 0] = r
    B[:, 1] = -zl
    B[:, 2] = -zl
    B[:, 1, 2] += 1.0
    B[:, 2, 5] += 1.0
    BT = np.swapaxes(B, 1, 2)
    f = (BT @ fq[:, :, None])[:, :, 0]
    if not tangent:
        return f, None, P, M1, M2
    Kq = np.broadcast_to(EA * l0, (m,))[:, None, None] * g[:, :, None] * g[:, None, :]
    geo = P * l0 / 30.0  # geometric stiffness P ∫Bvᵀ Bv dx, rotation block
    Kq[:, 1, 1] += 4.0 * kb + 4.0 * geo
    Kq[:, 1, 2] += 2.0 * kb - geo
    Kq[:, 2, 1] += 2.0 * kb - geo
    Kq[:, 2, 2] += 4.0 * kb + 4.0 * geo
    K = BT @ Kq @ B
    # second derivatives of q: ∂²u/∂d² = z zᵀ/l, ∂²β/∂d² = -(r zᵀ + z rᵀ)/l²,
    # so ∂²φ_i/∂d² = +(r zᵀ + z rᵀ)/l²
    zz = z[:, :, None] * z[:, None, :]
    rz = r[:, :, None] * z[:, None, :]
    rz = rz + np.swapaxes(rz, 1, 2)
    K += (fq[:, 0] / l)[:, None, None] * zz
    K += ((fq[:, 1] + fq[:, 2]) / (l * l))[:, None, None] * rz
    return f, K, P, M1, M2


# Consistent load of a linearly varying traction q(ξ) = q1 (1 − ξ) + q2 ξ on
# an element of length l (ξ = s/l), integrated against the element's own
# shape functions (module docstring, paper Eq. (A6)): the axial component
# against the linear N1 = 1 − ξ, N2 = ξ (weights l/3, l/6), the transverse
# one against the cubic Hermite H1 = 1 − 3ξ² + 2ξ³, H2 = l(ξ − 2ξ² + ξ³),
# H3 = 3ξ² − 2ξ³, H4 = l(ξ³ − ξ²):
#   ∫H1 N1 = 7l/20, ∫H1 N2 = 3l/20, ∫H2 N1 = l²/20, ∫H2 N2 = l²/30,
#   ∫H3 N1 = 3l/20, ∫H3 N2 = 7l/20, ∫H4 N1 = −l²/30, ∫H4 N2 = −l²/20.
# For a uniform load q this is ql/2 at each node and the end moments
# ±ql²/12, the work-equivalent load of Euler–Bernoulli elements, which makes
# the nodal displacements of the linear beam exact.
HERMITE_LOAD = {"axial": ((1.0 / 3.0, 1.0 / 6.0), (1.0 / 6.0, 1.0 / 3.0)),
                "transverse": ((7.0 / 20.0, 3.0 / 20.0), (3.0 / 20.0, 7.0 / 20.0)),
                "moment": ((1.0 / 20.0, 1.0 / 30.0), (-1.0 / 30.0, -1.0 / 20.0))}
LOADS = ("hermite", "linear")


def element_load_matrix(p1, p2, load="hermite"):
    """(m, 6, 4) matrices mapping the nodal tractions (q1x, q1y, q2x, q2y)
    [μλ/T per λ] of a linearly varying load on each element (ends p1, p2
    (m, 2) [λ], the load per unit length of the chord) to the
    work-equivalent nodal loads (f1x, f1y, m1, f2x, f2y, m2) [μλ/T, μλ²/T].

    ``load="hermite"``: the consistent load of the beam's own shape
    functions (``HERMITE_LOAD``: linear axially, Hermite transversally,
    with end moments); ``"linear"``: the linear interpolation on the
    translational dofs only, (l/6)[[2, 1], [1, 2]] ⊗ I, no moments (the
    FSI's load before issue 10 §7)."""
    d = np.asarray(p2, dtype=float) - np.asarray(p1, dtype=float)
    l = np.hypot(d[:, 0], d[:, 1])
    e = d / l[:, None]
    n = np.stack([-e[:, 1], e[:, 0]], axis=1)
    m = l.size
    out = np.zeros((m, 6, 4))
    I2 = np.eye(2)[None]
    Pe = e[:, :, None] * e[:, None, :]
    Pn = n[:, :, None] * n[:, None, :]
    ax, tr, mo = HERMITE_LOAD["axial"], HERMITE_LOAD["transverse"], HERMITE_LOAD["moment"]
    for i, r in enumerate((0, 3)):  # node i's force rows
        for j, c in enumerate((0, 2)):  # traction at node j
            if load == "hermite":
                blk = ax[i][j] * Pe + tr[i][j] * Pn
            else:
                blk = ax[i][j] * I2
            out[:, r:r + 2, c:c + 2] = l[:, None, None] * blk
            if load == "hermite":
                out[:, r + 2, c:c + 2] = (mo[i][j] * l * l)[:, None] * n
    return out


def assemble(f, K, dofs, ndof):
    """Scatter element forces (m, 6) and tangents (m, 6, 6) into a global
    vector (ndof,) and dense matrix (ndof, ndof).  ``dofs`` (m, 6) holds the
    global index of each element dof, or -1 for a prescribed (clamped) dof,
    whose rows and columns are dropped.  (np.bincount on flattened indices:
    several times faster than np.add.at.)"""
    return assemble_force(f, dofs, ndof), assemble_tangent(K, dofs, ndof)


def assemble_force(f, dofs, ndof):
    """The force half of ``assemble``: element forces (m, 6) → (ndof,)."""
    idx = np.where(dofs < 0, ndof, dofs)
    return np.bincount(idx.ravel(), weights=np.asarray(f).ravel(), minlength=ndof + 1)[:ndof]


def assemble_tangent(K, dofs, ndof):
    """The tangent half of ``assemble``: element tangents (m, 6, 6) →
    (ndof, ndof)."""
    n1 = ndof + 1
    idx = np.where(dofs < 0, ndof, dofs)
    flat = (idx[:, :, None] * n1 + idx[:, None, :]).ravel()
    return np.bincount(flat, weights=np.asarray(K).ravel(), minlength=n1 * n1).reshape(n1, n1)[:ndof, :ndof]


@dataclass
class BeamChain:
    """A chain of ``n`` beam elements, node 0 clamped, nodes 1..n free.

    Attributes:
        l0: (n,) reference element lengths [λ].
        EA: axial rigidity E h per unit depth [μλ/T].
        EI: bending rigidity per unit depth [μλ³/T].
    The chain is straight when unloaded (reference nodal angles equal the
    reference chord angle); the root's clamp angle is given with each call.
    """

    l0: np.ndarray
    EA: float
    EI: float

    def __post_init__(self):
        self.l0 = np.asarray(self.l0, dtype=float)
        for name in ("EA", "EI"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r} must be a positive finite number")
        if self.l0.ndim != 1 or self.l0.size < 1 or np.any(~(self.l0 > 0)) or not np.all(np.isfinite(self.l0)):
            raise ValueError("l0 must be a non-empty array of positive finite lengths")

    @property
    def n(self) -> int:
        return int(self.l0.size)

    @property
    def ndof(self) -> int:
        return 3 * self.n

    def forces(self, root_xy, root_theta, xy, theta):
        """Internal force F_int (3n,) and tangent K_t (3n, 3n) of Eq. (A8) on
        the free dofs, ordered (x1, y1, θ1, x2, ...).

        Args:
            root_xy: (2,) clamped root position [λ]; root_theta: clamp angle [rad].
            xy: (n, 2) free-node positions [λ]; theta: (n,) nodal angles [rad].

        The reference state is straight: each element's reference chord
        angle and nodal angles are taken equal (only differences enter), so
        the reference angle is immaterial and set to 0.
        """
        n = self.n
        P_all = np.vstack([np.asarray(root_xy, dtype=float)[None, :], np.asarray(xy, dtype=float)])
        T_all = np.concatenate([[float(root_theta)], np.asarray(theta, dtype=float)])
        zero = np.zeros(n)
        # reference chord angle 0 and nodal angles 0: then φ_i = θ_i - β, as
        # for a beam that is straight when unloaded.
        f, K, P, M1, M2 = element_state(P_all[:-1], P_all[1:], T_all[:-1], T_all[1:], self.l0, zero, zero, zero, self.EA, self.EI)
        dofs = np.arange(3 * n + 3).reshape(-1, 3) - 3  # node 0 -> -3..-1 (clamped)
        dofs = np.concatenate([dofs[:-1], dofs[1:]], axis=1)
        F, Kg = assemble(f, K, dofs, 3 * n)
        self.last_axial_force = P
        self.last_moments = (M1, M2)
        return F, Kg


def cantilever_static(L, EI, EA, n_el, tip_force=(0.0, 0.0), line_load=(0.0, 0.0), load_steps=10, tol=1e-11, max_iter=30,
                      nodes=None, load="hermite"):
    """Static large-deflection solve of a cantilever clamped at the origin
    along +x, under a dead tip force [μλ/T] and/or a dead uniform line load
    [μλ/T per λ] (both fixed in direction), by Newton iterations with load
    stepping.

    The line load enters as the FSI's fluid load does: ``load="hermite"``
    (default, issue 10 §7) integrates it against the beam's own shape
    functions, moments included (``element_load_matrix``), evaluated on the
    reference (straight) configuration, the consistent load of linear beam
    theory; ``load="linear"`` weights it by M = ∫N Nᵀ ds of the linear
    traction interpolation on the translational dofs only (the FSI's load
    before issue 10 §7, no nodal moments).

    ``nodes`` (n_el+1,) [λ]: the node distances from the root (default
    uniform; ``geometry.hair_node_distances`` gives the FSI's tip-graded
    hair mesh).

    Returns (xy (n_el+1, 2), theta (n_el+1,), newton_iterations_total).
    Raises RuntimeError if a load step does not converge.
    """
    xs = np.linspace(0.0, L, n_el + 1) if nodes is None else np.asarray(nodes, dtype=float)
    if xs.shape != (n_el + 1,) or xs[0] != 0.0 or np.any(np.diff(xs) <= 0) or abs(xs[-1] - L) > 1e-12 * L:
        raise ValueError("nodes must increase from 0 to L with n_el + 1 entries")
    l0 = np.diff(xs)
    chain = BeamChain(l0, EA, EI)
    xy = np.stack([xs[1:], np.zeros(n_el)], axis=1)
    th = np.zeros(n_el)
    if load not in LOADS:
        raise ValueError(f"load={load!r} is not one of {LOADS}")
    # the dead uniform load per unit reference length, on the reference
    # (straight) configuration, against the element load matrices
    ref = np.stack([xs, np.zeros_like(xs)], axis=1)
    Le = element_load_matrix(ref[:-1], ref[1:], load)  # (n_el, 6, 4)
    fe = Le @ np.tile(np.asarray(line_load, dtype=float), 2)  # (n_el, 6)
    full = np.zeros(3 * n_el + 3)  # the root node's dofs first (dropped: clamped)
    for k in range(n_el):
        full[3 * k:3 * k + 6] += fe[k]
    Fext_full = full[3:]
    Fext_full[-3] += tip_force[0]
    Fext_full[-2] += tip_force[1]
    total_it = 0
    for k in range(1, load_steps + 1):
        Fext = Fext_full * k / load_steps
        for it in range(max_iter):
            F, K = chain.forces((0.0, 0.0), 0.0, xy, th)
            R = F - Fext
            dd = np.linalg.solve(K, -R)
            xy = xy + dd.reshape(-1, 3)[:, :2]
            th = th + dd.reshape(-1, 3)[:, 2]
            total_it += 1
            # quadratic convergence: the update after a converged iterate is
            # the square of the previous one, so test the update, in units of
            # L for positions and rad for angles.
            ddr = dd.reshape(-1, 3)
            if max(np.abs(ddr[:, :2]).max() / L, np.abs(ddr[:, 2]).max()) < tol:
                break
        else:
            raise RuntimeError(f"cantilever Newton did not converge at load step {k}/{load_steps}: |R|={np.linalg.norm(R):.3g}")
    xy_all = np.vstack([[0.0, 0.0], xy])
    th_all = np.concatenate([[0.0], th])
    return xy_all, th_all, total_it
