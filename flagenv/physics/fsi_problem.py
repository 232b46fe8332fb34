"""The discrete FSI problem: the hair beams, the fluid operator, their
residual and tangent, and the rows' rigidities (paper Appendix, Eqs.
(A1)–(A14); the model is described in ``fsi``'s module docstring).

Units: lengths [λ], times [T], μ = 1; velocities [λ/T] in the body frame
(``bem.VELOCITY_FRAME``), tractions on the fluid [μλ/T / λ], EI [μλ³/T],
EA [μλ/T].

* ``FluidOperator``: the single-layer operator G (paper Eqs. (A9)–(A10))
  on the node positions, the seam at which a domain's boundaries plug in:
  ``RigidBEM`` in free space (finite or periodic), ``ChannelBEM`` between
  walls (``ChannelBEM.single_layer``: G with the walls' unknowns
  eliminated, body frame).  ``fluid_operator`` picks it from the swimmer.
* ``FSIProblem``: the mesh of hair elements and its index maps, the row
  rigidities (paper, "Dimensional analysis"), the beams' internal force and
  tangent (Eqs. (A7)–(A8), ``beam.py``, plus the contact barrier,
  ``contact.py``), the fluid load L (Eqs. (A11)–(A12) with the beam's own
  shape functions, Eq. (A6)), the rigid modes, and the condensed Newton
  matrix (the beams eliminated; the same update as the (K_t + K_D) form of
  Eq. (A14)).
* ``StepSystem``: one step's equations on a frozen fluid geometry, the
  residual r(q, ξ, t) = [F_int(q) + L t; MRᵀ t] with no-slip G t = u(q, ξ)
  (Eqs. (A10), (A13)), their merit and update norms, and the tangent as a
  linear solve (``tangent``).

Counters: ``nassemble`` (G assemblies), ``ncoupled`` (Newton matrices
built with a contact pair joining two hair chains).
"""
from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from .beam import assemble_tangent as beam_assemble_tangent
from .beam import HERMITE_LOAD, LOADS, element_load_matrix, element_state
from ._assembly_numba import first_pair_crossing_numba
from ._beam_numba import element_state_compiled, element_state_numba
from ._fsi_numba import (add_newton_blocks, all_finite, beam_iterate, hermite_chain_load, merit_norm, newton_rhs,
                         newton_update, step_residual, update_size)
from .bem import RigidBEM, rigid_modes
from .contact import STIFFNESS, ContactModel
from .errors import ConvergenceError, NearContactError, SolverError
from .fsi_newton import DenseLU
from .geometry import K_WAVE, OMEGA, MassOperator, Topology, body_state, root_frames
from .kernels import make_kernel
from .params import SwimmerParams

FM_MIN, FM_MAX = 1e-8, 1e6
_EPS = float(np.finfo(float).eps)
# the Hermite load's coefficients (``beam.HERMITE_LOAD``) as (node i, node j) arrays
_LOAD_AX, _LOAD_TR, _LOAD_MO = (np.array(HERMITE_LOAD[k]) for k in ("axial", "transverse", "moment"))


class PredictorContact(ConvergenceError):
    """The predicted configuration of a step passes through contact (the
    step is halved)."""


def check_number(name, v, lo, hi):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a real number, got {v!r}")
    v = float(v)
    if not math.isfinite(v) or v < lo or v > hi:
        raise ValueError(f"{name}={v!r} must be finite and in [{lo}, {hi}]")
    return v


def check_int(name, v, lo, hi):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {v!r}")
    if v < lo or v > hi:
        raise ValueError(f"{name}={v!r} must be in [{lo}, {hi}]")
    return int(v)


def bending_rigidity(params: SwimmerParams, Fm: float) -> float:
    """EI per unit depth [μλ³/T] from the flexibility number:
    Fm = 12 μ k A ω H³ / (E h³) = μ k A ω H³ / EI (μ = 1)."""
    return K_WAVE * params.A * OMEGA * params.H**3 / Fm


class FluidOperator(Protocol):
    """The fluid as the FSI sees it: the single-layer matrix G (2N × 2N) of
    the nodes at ``pos`` [λ] (body frame), so that G t is the velocity
    [λ/T] of every node for nodal tractions t on the fluid (paper Eqs.
    (A9)–(A10), linear tractions on each element; with walls, the walls'
    own unknowns already eliminated), and the point the rotation mode turns
    about.  ``RigidBEM`` (free space) and ``channel.ChannelBEM`` (between
    walls) are the two."""

    topo: Topology
    periodic: bool

    def single_layer(self, pos: np.ndarray) -> np.ndarray: ...

    def center(self, pos: np.ndarray) -> np.ndarray: ...


def fluid_operator(params: SwimmerParams) -> FluidOperator:
    """The swimmer's fluid operator: ``ChannelBEM`` (flexible hairs: G with
    the walls eliminated) for domain="channel", else ``RigidBEM``."""
    if params.domain == "channel":
        from .channel import ChannelBEM

        return ChannelBEM(params, flexible=True)
    return RigidBEM(params)


def _isolated_pair_topology(topo: Topology, j: int) -> Topology:
    """The node graph of mastigoneme pair j alone: node 0 is its root (a
    one-node "flagellum" carrying no element), then the upper and the lower
    hair's nodes."""
    nh = topo.hair_nodes.shape[2] - 1
    ids = np.zeros((1, 2, nh + 1), dtype=int)
    ids[0, 0, 1:] = np.arange(1, nh + 1)
    ids[0, 1, 1:] = np.arange(nh + 1, 2 * nh + 1)
    elems = np.concatenate([np.stack([ids[0, s, :-1], ids[0, s, 1:]], axis=1) for s in range(2)])
    return Topology(
        X=np.array([topo.hair_X[j]]),
        flag_nodes=np.array([0]),
        hair_roots=np.array([0]),
        hair_X=np.array([topo.hair_X[j]]),
        hair_nodes=ids,
        hair_s=topo.hair_s.copy(),
        elems=elems,
        elem_shift=np.zeros((elems.shape[0], 2)),
        period=None,
        n_nodes=2 * nh + 1,
    )


class FSIProblem:
    """The discrete FSI problem of a swimmer with flexible hairs: mesh,
    rigidities, beams, contact, fluid operator and load (module docstring).

    Args: as ``FlexibleFSI``'s of the same names (Fm, Fm_bottom,
    thickness_ratio, axial_floor, isolate_hair, contact, contact_delta,
    contact_stiffness, fluid_load); the numbers are checked by the caller.
    """

    def __init__(self, params: SwimmerParams, Fm: float, Fm_bottom: float | None = None, *,
                 thickness_ratio: float = 0.1, axial_floor: float = 1000.0, isolate_hair: int | None = None,
                 contact: bool = True, contact_delta: float | None = None, contact_stiffness: float = STIFFNESS,
                 fluid_load: str = "hermite"):
        if fluid_load not in LOADS:
            raise ValueError(f"fluid_load={fluid_load!r} is not one of {LOADS}")
        self.params = params
        self.Fm = float(Fm)
        self.thickness_ratio = thickness_ratio
        self.axial_floor = axial_floor
        self.fluid_load = fluid_load
        self.bem = fluid_operator(params)
        self.swimming = True
        if isolate_hair is not None:
            n_h = self.bem.topo.hair_nodes.shape[0]
            j = check_int("isolate_hair", isolate_hair, 0, n_h - 1)
            self.bem.topo = _isolated_pair_topology(self.bem.topo, j)
            self.bem.kernel = make_kernel(None)
            self.bem.periodic = False
            self.swimming = False
        self.topo = topo = self.bem.topo
        self.periodic = self.bem.periodic
        self._index_maps()
        self._pairs = self._crossing_pairs()
        self.set_rigidity(self.Fm, Fm_bottom)
        # steric repulsion between non-neighbouring elements (contact.py)
        hair_dof = np.full(topo.n_nodes, -1)
        hair_dof[topo.n_flag:] = 3 * np.arange(self.n_hn)
        self.contact = None
        if contact:
            if contact_delta is not None:
                contact_delta = check_number("contact_delta", contact_delta, 1e-8, 0.5 * params.H)
            contact_stiffness = check_number("contact_stiffness", contact_stiffness, 1e-6, 1e6)
            self.contact = ContactModel(topo, params, hair_dof, delta=contact_delta, stiffness=contact_stiffness)
        self._presc_memo = {}  # t -> (body_state, root_frames), the last two times (``prescribed``)
        self._nb_idx = (None, None)  # (matrix size, flat indices) of the Newton matrix's hair blocks
        self._modes = None  # the rigid modes when they do not depend on the configuration (``modes``)
        self._buf, self._buf_gen = None, 0  # the Newton matrix's buffer (``_newton_buffer``)
        self.nassemble = 0
        self.ncoupled = 0

    @property
    def status(self) -> dict:
        """The work counters."""
        return {"nassemble": self.nassemble, "ncoupled": self.ncoupled}

    # -- mesh --------------------------------------------------------------
    def _index_maps(self):
        """The hair elements, their dofs, and the chains' index maps."""
        topo, params = self.topo, self.params
        nf = topo.n_flag
        self.n_hn = topo.n_nodes - nf  # free hair nodes
        self.ndof = 3 * self.n_hn
        # hair elements: every element with a hair node at its far end
        hn = topo.hair_nodes  # (n_hairs, 2, nh+1)
        nh = params.n_per_hair
        a = hn[:, :, :-1].reshape(-1)
        b = hn[:, :, 1:].reshape(-1)
        self.he_a, self.he_b = a, b
        self.he_first = np.tile(np.arange(nh) == 0, hn.shape[0] * 2)  # element touches the root
        self.he_side = np.repeat(np.tile(np.array([0, 1]), hn.shape[0]), nh)
        self.he_hair = np.repeat(np.arange(hn.shape[0]), 2 * nh)
        # reference element lengths [λ] from the node distances (the hair mesh
        # may be graded towards the tip)
        # (each row its own: rows of different height are graded over their own H)
        self.l0 = np.tile(np.concatenate([np.diff(topo.row_s(0)), np.diff(topo.row_s(1))]), hn.shape[0])
        dof_a = np.where(self.he_first[:, None], -1, 3 * (a - nf)[:, None] + np.arange(3)[None, :])
        dof_b = 3 * (b - nf)[:, None] + np.arange(3)[None, :]
        self.he_dofs = np.concatenate([dof_a, dof_b], axis=1)
        # translational dofs of the hair nodes in the interleaved 2N vector
        self.hpos_idx = (2 * np.arange(nf, topo.n_nodes)[:, None] + np.arange(2)[None, :]).ravel()
        self.dof_pos = (3 * np.arange(self.n_hn)[:, None] + np.arange(2)[None, :]).ravel()
        self.dof_rot = 3 * np.arange(self.n_hn) + 2
        self.tips = hn[:, :, -1].reshape(-1)
        # chains: each hair side is a chain of nh free nodes whose 3 nh dofs
        # are contiguous (nodes ordered (hair, side, i)); the fluid load of a
        # chain involves only the tractions of its root and its own nodes
        nc = hn.shape[0] * 2
        if not np.array_equal(hn[:, :, 1:].reshape(nc, nh) - nf, np.arange(nc * nh).reshape(nc, nh)):
            raise AssertionError("hair nodes are not ordered (hair, side, i)")
        self.n_chain, m, q = nc, 3 * nh, 2 * (nh + 1)
        chain_nodes = hn.reshape(nc, nh + 1)  # column 0: the root (a flagellum node)
        self._chain_cols = (2 * chain_nodes[:, :, None] + np.arange(2)).reshape(nc, q)  # tractions of a chain
        self._chain_lpos = (3 * np.arange(nh)[:, None] + np.arange(2)).ravel()  # position dofs within a chain
        # the per-chain load blocks (nc, m, q) from the element load matrices
        # (m_e, 6, 4): rows the element's dofs (local index m = a clamped
        # root, dropped), columns the tractions of its two nodes
        j = np.tile(np.arange(nh), nc)
        ch = np.repeat(np.arange(nc), nh)
        lrow = np.concatenate([np.where(j[:, None] == 0, m, 3 * (j[:, None] - 1) + np.arange(3)),
                               3 * j[:, None] + np.arange(3)], axis=1)  # (m_e, 6)
        lcol = np.concatenate([2 * j[:, None] + np.arange(2), 2 * (j[:, None] + 1) + np.arange(2)], axis=1)  # (m_e, 4)
        self._chain_load_idx = ((ch[:, None, None] * (m + 1) + lrow[:, :, None]) * q + lcol[:, None, :]).ravel()
        self._load_col_set = np.unique(self._chain_cols)  # the tractions that load some hair dof
        # the same for the element tangents (m_e, 6, 6) → the chains' diagonal blocks (nc, m, m)
        self._chain_K_idx = ((ch[:, None, None] * (m + 1) + lrow[:, :, None]) * (m + 1) + lrow[:, None, :]).ravel()
        # the beams' kernel inputs that do not change (``beam``): the angle
        # index of every element's first node (0 for a clamped root, which
        # takes the clamp angle), the force scatter (``beam.assemble_force``'s
        # indices: a clamped dof goes to the dropped slot ndof), zero rest
        # angles
        self._he_theta_a = np.maximum(a - nf, 0)
        self._he_clamp = 2 * self.he_hair + self.he_side  # into the (n_hairs, 2) clamp angles, raveled
        self._he_theta_b = b - nf
        self._he_force_idx = np.where(self.he_dofs < 0, self.ndof, self.he_dofs).ravel()
        self._he_zeros = np.zeros(a.size)
        self._l0_c = np.ascontiguousarray(self.l0, dtype=float)

    def _crossing_pairs(self):
        """Candidate pairs for the crossing check: every hair element against
        every element that shares no node with it and can reach it."""
        topo, params = self.topo, self.params
        hn = topo.hair_nodes
        E = topo.elems
        n_fe = E.shape[0] - self.he_a.size  # flagellum elements come first
        hi = np.arange(n_fe, E.shape[0])
        I, Jx = np.meshgrid(hi, np.arange(E.shape[0]), indexing="ij")
        I, Jx = I.ravel(), Jx.ravel()
        keep = (Jx < n_fe) | (Jx > I)
        share = (E[I, 0] == E[Jx, 0]) | (E[I, 0] == E[Jx, 1]) | (E[I, 1] == E[Jx, 0]) | (E[I, 1] == E[Jx, 1])
        I, Jx = I[keep & ~share], Jx[keep & ~share]
        # only pairs that can touch: in the body frame a flagellum point sits
        # at x = X, and a hair point within H (1 + 5 % for stretch) of its
        # root, so |Δx| between the two elements' reach must be ≤ their sum
        Xn = np.zeros(topo.n_nodes)
        Xn[topo.flag_nodes] = topo.X
        reach = np.zeros(topo.n_nodes)
        for jh in range(hn.shape[0]):
            Xn[hn[jh, :, 1:]] = topo.hair_X[jh]
            reach[hn[jh, :, 1:]] = 1.05 * params.H
        Xa, Xb = Xn[E[:, 0]], Xn[E[:, 1]] + topo.elem_shift[:, 0]
        lo = np.minimum(Xa, Xb) - np.maximum(reach[E[:, 0]], reach[E[:, 1]])
        hi_ = np.maximum(Xa, Xb) + np.maximum(reach[E[:, 0]], reach[E[:, 1]])
        gap = np.maximum(lo[I] - hi_[Jx], lo[Jx] - hi_[I])
        if topo.period is not None:
            per = topo.period
            mi, mj = 0.5 * (lo[I] + hi_[I]), 0.5 * (lo[Jx] + hi_[Jx])
            d = np.abs(mi - mj)
            d = np.minimum(d, per - np.mod(d, per))
            gap = d - 0.5 * (hi_[I] - lo[I]) - 0.5 * (hi_[Jx] - lo[Jx])
        near = gap <= 1e-9
        return I[near], Jx[near]

    # -- rigidity ------------------------------------------------------------
    def row_Fm(self, Fm_bottom):
        """The lower row's Fm, or None when it is the upper row's."""
        if Fm_bottom is None:
            return None
        Fm_bottom = check_number("Fm_bottom", Fm_bottom, FM_MIN, FM_MAX)
        return None if Fm_bottom == self.Fm else Fm_bottom

    def set_rigidity(self, Fm: float, Fm_bottom: float | None = None):
        """EI [μλ³/T] from Fm (paper, "Dimensional analysis"), EA = 12 EI/h²
        [μλ/T] with h = thickness_ratio · H, and the round-off floor of the
        internal forces that the Newton test allows [μλ/T].  With rows of
        different Fm or height, EI and EA are per hair element (the lower
        row's from Fm_bottom; each row's Fm, h and axial floor of its own
        height); ``EI_rows`` and ``EA_rows`` hold (upper, lower)."""
        self.Fm = float(Fm)
        self.Fm_bottom = self.row_Fm(Fm_bottom)
        H_top, H_bot = self.params.row_heights  # [λ]; each row's Fm is of its own height

        def rigidities(F, H):
            EI = K_WAVE * self.params.A * OMEGA * H**3 / F  # [μλ³/T] (``bending_rigidity`` at height H)
            h = self.thickness_ratio * H
            # [μλ/T], with the inextensibility floor (``fsi`` module docstring, "Rigidity")
            return EI, max(12.0 * EI / h**2, self.axial_floor * OMEGA * self.params.A * H)

        top = rigidities(self.Fm, H_top)
        same = self.Fm_bottom is None and H_bot == H_top
        bot = top if same else rigidities(self.Fm if self.Fm_bottom is None else self.Fm_bottom, H_bot)
        self.EI_rows, self.EA_rows = (top[0], bot[0]), (top[1], bot[1])
        if same:
            self.EI, self.EA = top
        else:
            lower = self.he_side == 1
            self.EI = np.where(lower, bot[0], top[0])
            self.EA = np.where(lower, bot[1], top[1])
        self.res_floor = 16.0 * _EPS * (max(self.EA_rows) + max(self.EI_rows) / self.l0.min() ** 2)  # [μλ/T]
        m = self.he_a.size
        self._EA_c = np.ascontiguousarray(np.broadcast_to(self.EA, (m,)), dtype=float)
        self._EI_c = np.ascontiguousarray(np.broadcast_to(self.EI, (m,)), dtype=float)

    # -- prescribed kinematics ----------------------------------------------
    def prescribed(self, t):
        """(``geometry.body_state``, ``geometry.root_frames``) at t, kept for
        the last two times asked (a step asks for the same t_new in the
        predictor and the velocity; callers only read the arrays)."""
        memo = self._presc_memo
        out = memo.get(t)
        if out is None:
            out = (body_state(self.params, self.topo, t), root_frames(self.params, self.topo, t))
            if len(memo) >= 2:
                memo.pop(next(iter(memo)))
            memo[t] = out
        return out

    def clamp_angles(self, t):
        """(n_hairs, 2) clamp angles [rad]: θ + 90° (upper), θ − 90° (lower)."""
        _, _, th, _ = self.prescribed(t)[1]
        return np.stack([th + 0.5 * np.pi, th - 0.5 * np.pi], axis=1)

    def rigid_angles(self, t):
        """The node angles [rad] of straight hairs at t."""
        clamp = self.clamp_angles(t)
        nh = self.params.n_per_hair
        return np.repeat(clamp.reshape(-1), nh)  # hair nodes are ordered (hair, side, i)

    # -- beams ---------------------------------------------------------------
    def _clamped_angles(self, theta, clamp):
        return np.where(self.he_first, clamp.ravel()[self._he_clamp], theta[self._he_theta_a])

    def _elements(self, p1, p2, th_a, th_b, tangent):
        """The hair elements' forces f (m_e, 6) and, with ``tangent``, their
        tangents K (m_e, 6, 6) (the compiled ``beam.element_state``: the
        same numbers as ``_beam_numba.element_state_compiled``, called with
        the arrays this problem keeps contiguous)."""
        m = p1.shape[0]
        f = np.empty((m, 6))
        K = np.empty((m, 6, 6)) if tangent else np.empty((0, 6, 6))
        z = self._he_zeros
        bad = element_state_numba(p1, p2, th_a, th_b, self._l0_c, z, z, z, self._EA_c, self._EI_c, tangent, f, K,
                                  np.empty(m))
        if bad >= 0:
            raise ValueError("a beam element has collapsed to zero length")
        return f, K

    def beam(self, pos, theta, clamp, tangent=True):
        """Internal force F_int (ndof,) of the hair beams plus the contact
        barrier (paper Eq. (A8)), and their tangent K_t (ndof, ndof), or,
        with ``tangent=False``, a function that assembles K_t when called (a
        Newton iteration on a reused Jacobian needs only F_int)."""
        nd = self.ndof
        p1, p2 = pos[self.he_a], pos[self.he_b]
        th_b = theta[self._he_theta_b]
        th_a = self._clamped_angles(theta, clamp)
        f, _ = self._elements(p1, p2, th_a, th_b, False)
        # ``beam.assemble_force`` with its scatter indices kept
        F = np.bincount(self._he_force_idx, weights=f.ravel(), minlength=nd + 1)[:nd]
        if self.contact is not None:
            self.contact.add_forces(pos, F, None)
        if tangent:
            return F, self._tangent_dense(pos, p1, p2, th_a, th_b)
        return F, self._tangent_assembler(pos, p1, p2, th_a, th_b)

    def beam_iterate(self, pos0, xh, theta, clamp):
        """``beam(pos, theta, clamp, tangent=False)`` at the node positions
        pos0 with the hair nodes at xh (2 n_hn,) [λ], in one compiled pass
        (``_fsi_numba.beam_iterate``: the same numbers).  Returns (pos,
        F_int, the tangent's assembler)."""
        m = self.he_a.size
        pos = np.empty_like(pos0)
        p1, p2 = np.empty((m, 2)), np.empty((m, 2))
        th_a, th_b = np.empty(m), np.empty(m)
        F, bad = beam_iterate(pos0, xh, self.topo.n_flag, theta, clamp.reshape(-1), self.he_a, self.he_b, self.he_first,
                              self._he_clamp, self._he_theta_a, self._he_theta_b, self._l0_c, self._he_zeros,
                              self._EA_c, self._EI_c, self._he_force_idx, self.ndof, pos, p1, p2, th_a, th_b,
                              np.empty((m, 6)))
        if bad >= 0:
            raise ValueError("a beam element has collapsed to zero length")
        if self.contact is not None:
            self.contact.add_forces(pos, F, None)
        return pos, F, self._tangent_assembler(pos, p1, p2, th_a, th_b)

    def _tangent_dense(self, pos, p1, p2, th_a, th_b, K=None):
        """K_t (ndof, ndof): the beams' tangent and the contact barrier's."""
        nd = self.ndof
        if K is None:
            K = self._elements(p1, p2, th_a, th_b, True)[1]
        Kt = beam_assemble_tangent(K, self.he_dofs, nd)
        if self.contact is not None:
            self.contact.add_forces(pos, np.zeros(nd), Kt)
        return Kt

    def _tangent_assembler(self, pos, p1, p2, th_a, th_b):
        """A function that returns the tangent as the chains' diagonal
        blocks (n_chain, 3 nh, 3 nh), or, when a contact pair joins two
        chains, the dense (ndof, ndof)."""
        nd = self.ndof

        def kt_chains():
            K = self._elements(p1, p2, th_a, th_b, True)[1]
            nc, m = self.n_chain, 3 * self.params.n_per_hair
            Kb = np.bincount(self._chain_K_idx, weights=K.ravel(), minlength=nc * (m + 1) * (m + 1))
            Kb = Kb.reshape(nc, m + 1, m + 1)[:, :m, :m]
            terms = None if self.contact is None else self.contact.tangent_terms(pos, nd)
            if terms is None:
                return Kb
            uk, Ku, joins = terms
            if joins:
                return self._tangent_dense(pos, p1, p2, th_a, th_b, K)
            ci, li = np.divmod(uk, m)
            same = ci[:, None] == ci[None, :]
            I, J = np.nonzero(same)
            Kb[ci[I], li[I], li[J]] += Ku[I, J]
            return Kb

        return kt_chains

    def axial_strain(self, pos, theta, t) -> float:
        """Largest axial (Lagrange) strain |ε| = |P|/EA of any hair element,
        paper Eq. (A2) with the corotational element (``beam.py``), at node
        positions, angles and time t."""
        nf = self.topo.n_flag
        a, b = self.he_a, self.he_b
        th_a = self._clamped_angles(theta, self.clamp_angles(t))
        z = np.zeros(a.size)
        _, _, P, _, _ = element_state(pos[a], pos[b], th_a, theta[b - nf], self.l0, z, z, z, self.EA, self.EI)
        return float(np.abs(P / self.EA).max())

    # -- fluid ---------------------------------------------------------------
    def fluid(self, pos_geo, context):
        """G, R and M at the fluid geometry (paper Eqs. (A10)–(A11)).  With
        contact on, a fluid geometry the quadrature refuses is a poor
        prediction: the step is halved (``PredictorContact``) before the
        error is passed on."""
        try:
            G = self.bem.single_layer(pos_geo)
        except NearContactError as exc:
            if self.contact is not None:
                raise PredictorContact(f"FSI step to t={context:.6g} T: {exc}", t=context, Fm=self.Fm,
                                       params=self.params) from exc
            raise NearContactError(f"FSI step to t={context:.6g} T: {exc}") from exc
        if not np.all(np.isfinite(G)):
            raise SolverError(f"non-finite single-layer matrix at t={context}", t=context)
        self.nassemble += 1
        return G, self.modes(pos_geo), MassOperator(self.topo, pos_geo)

    def modes(self, pos):
        """Rigid modes of the swimming unknowns (none for an isolated hair).
        Without a rotation mode (paper mode, or the periodic domain) they do
        not depend on the configuration: built once and kept (read-only)."""
        if not self.swimming:
            return np.zeros((2 * pos.shape[0], 0))
        if self.params.mode == "free" and not self.periodic:
            return rigid_modes(pos, self.params.mode, self.periodic, self.bem.center(pos))
        if self._modes is None or self._modes.shape[0] != 2 * pos.shape[0]:
            self._modes = rigid_modes(pos, self.params.mode, self.periodic, self.bem.center(pos))
            self._modes.flags.writeable = False
        return self._modes

    def chain_load(self, pos):
        """The fluid load on the hair dofs, per chain: Lc (n_chain, 3 nh,
        2 (nh + 1)), so that the load on chain c's dofs is −Lc[c] t[chain
        c's root and nodes] for nodal tractions t on the fluid (``fsi``
        module docstring, "Load").  ``fluid_load="hermite"``: each hair
        element's linear traction integrated against its own shape functions
        (``beam.element_load_matrix``: nodal forces and moments, paper Eq.
        (A6)); ``"linear"``: Aᵀ (M ⊗ I), the translational dofs only (paper
        Eq. (A11)).  On the element chords at ``pos`` [λ] (the step's fluid
        geometry)."""
        nc, m, q = self.n_chain, 3 * self.params.n_per_hair, self._chain_cols.shape[1]
        if self.fluid_load == "hermite":  # compiled: ``element_loads`` and the bincount below in one pass
            Lc = hermite_chain_load(pos[self.he_a], pos[self.he_b], _LOAD_AX, _LOAD_TR, _LOAD_MO,
                                    self._chain_load_idx, nc * (m + 1) * q)
        else:
            Le = self.element_loads(pos[self.he_a], pos[self.he_b])  # (m_e, 6, 4)
            Lc = np.bincount(self._chain_load_idx, weights=Le.ravel(), minlength=nc * (m + 1) * q)
        return Lc.reshape(nc, m + 1, q)[:, :m, :]

    def element_loads(self, p1, p2):
        """``beam.element_load_matrix`` (m_e, 6, 4) of the hair elements with
        ends p1, p2 [λ] for this problem's load; the Hermite load with the
        four node blocks at once (the same products, in the same order, as
        ``element_load_matrix``, which builds them one block at a time)."""
        if self.fluid_load != "hermite":
            return element_load_matrix(p1, p2, self.fluid_load)
        d = p2 - p1
        l = np.hypot(d[:, 0], d[:, 1])
        e = d / l[:, None]
        n = np.stack([-e[:, 1], e[:, 0]], axis=1)
        Pe = e[:, :, None] * e[:, None, :]
        Pn = n[:, :, None] * n[:, None, :]
        # (element, node i, node j, force component, traction component)
        blk = _LOAD_AX[None, :, :, None, None] * Pe[:, None, None] + _LOAD_TR[None, :, :, None, None] * Pn[:, None, None]
        m = l.size
        out = np.empty((m, 2, 3, 2, 2))  # (element, node i, dof (fx, fy, moment), node j, traction component)
        out[:, :, :2] = (l[:, None, None, None, None] * blk).transpose(0, 1, 3, 2, 4)
        out[:, :, 2] = (_LOAD_MO[None] * l[:, None, None] * l[:, None, None])[..., None] * n[:, None, None, :]
        return out.reshape(m, 6, 4)

    def apply_load(self, Lc, t):
        """L t (ndof,) for nodal tractions t (2N,)."""
        return np.einsum("cmq,cq->cm", Lc, t[self._chain_cols]).reshape(-1)

    @staticmethod
    def mkron(Mb, X):
        """(M ⊗ I) X for interleaved vectors/columns."""
        out = np.empty_like(X)
        out[0::2] = Mb @ X[0::2]
        out[1::2] = Mb @ X[1::2]
        return out

    # -- crossings -------------------------------------------------------------
    def find_crossing(self, pos):
        """First (hair element, element) pair that properly cross at node
        positions ``pos``, or None.  Orientation tests with strict signs, so
        collinear neighbours (the upper and lower hair of a rigid pair) and
        touching ends are not crossings; those are near-contacts, which the
        quadrature refuses on its own.  (Compiled: ``_assembly_numba.
        first_pair_crossing_numba``; ``find_crossing_numpy`` is its
        reference, tested to agree.)"""
        I, J = self._pairs
        P = pos[self.topo.elems[:, 0]]
        Q = pos[self.topo.elems[:, 1]] + self.topo.elem_shift
        k = first_pair_crossing_numba(P, Q, I, J, self.topo.period if self.periodic else -1.0)
        return None if k < 0 else (int(I[k]), int(J[k]))

    def find_crossing_numpy(self, pos):
        """The vectorised reference of ``find_crossing``."""
        I, J = self._pairs
        P = pos[self.topo.elems[:, 0]]
        Q = pos[self.topo.elems[:, 1]] + self.topo.elem_shift
        p, r = P[I], Q[I] - P[I]
        q, s = P[J], Q[J] - P[J]
        if self.periodic:
            per = self.topo.period
            mid = 0.5 * (p[:, 0] + Q[I][:, 0]) - 0.5 * (q[:, 0] + Q[J][:, 0])
            q = q + np.stack([per * np.round(mid / per), np.zeros(mid.size)], axis=1)

        def cross(u, v):
            return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]

        o1, o2 = cross(r, q - p), cross(r, q + s - p)
        o3, o4 = cross(s, p - q), cross(s, p + r - q)
        hit = (o1 * o2 < 0) & (o3 * o4 < 0)
        if not hit.any():
            return None
        k = int(np.argmax(hit))
        return int(I[k]), int(J[k])

    # -- the Newton matrix -----------------------------------------------------
    def _newton_block_index(self, n):
        """Flat indices into an (n, n) matrix of each chain's hair-velocity
        rows × its traction columns, (n_chain, 2 nh, 2 (nh + 1)) raveled
        (cached per n)."""
        if self._nb_idx[0] != n:
            nc, lpos = self.n_chain, self._chain_lpos
            rows = self.hpos_idx.reshape(nc, len(lpos))
            self._nb_idx = (n, (rows[:, :, None] * n + self._chain_cols[:, None, :]).ravel())
        return self._nb_idx[1]

    def _newton_buffer(self, n):
        """The (n, n) buffer of the Newton matrix, which its LU overwrites
        with the factors: kept, so that a step's matrix (1.2 MB on the
        environments' swimmer) is not a fresh allocation, whose page faults
        cost more than the copy of G into it (measured in a run of steps:
        0.58 against 0.20 ms to build the matrix, one core).  Only the last
        matrix's factors are valid (Newton uses no other); the solve of an
        older one refuses to run.  Returns (buffer, generation)."""
        if self._buf is None or self._buf.shape != (n, n):
            self._buf = np.empty((n, n))
        self._buf_gen += 1
        return self._buf, self._buf_gen

    def newton_matrix(self, Kt, G, Lc, Bv, R, MR, t_new, linear, compiled=True):
        """The Newton update as a function of the residual, for the beam
        tangent Kt and the frozen fluid geometry; the condensed matrix is
        factorised by ``linear`` (a ``fsi_newton.LinearSolver``).

        The linearised step is

            K δq + L δt = −r_q,   G δt − P_h B E δq − R δξ = 0,   MRᵀ δt = −r_ξ

        (E picks the hair positions out of q).  Eliminating the beams,
        δq = −K⁻¹ (r_q + L δt), leaves the fluid-sized system

            [G + P_h B E K⁻¹ L   −R] [δt]   [−P_h B E K⁻¹ r_q]
            [MRᵀ                  0] [δξ] = [−r_ξ           ]

        (2N + n_ξ unknowns).  This is the same update as the paper's
        condensed (K_t + K_D) form (Eq. (A14), K_D of Eq. (A13)) without the
        solve G⁻¹ [P_h B, R, u0] with 2 n_hn + n_ξ + 1 right-hand sides,
        which was the largest cost of a step.  K couples the dofs of one
        chain (a hair side) only, unless a contact pair joins two chains: Kt
        is then given dense (ndof, ndof) and K⁻¹ comes from one dense LU,
        else as the chains' blocks (n_chain, 3 nh, 3 nh), whose products
        with L are added compiled (``compiled=False``: their numpy form, the
        same numbers)."""
        N, nr, nd = G.shape[0], R.shape[1], self.ndof
        nc, m = Lc.shape[0], Lc.shape[1]
        hp, cols, lpos = self.hpos_idx, self._chain_cols, self._chain_lpos
        if not (np.all(np.isfinite(Kt)) and np.all(np.isfinite(Lc))):
            raise SolverError(f"non-finite FSI Jacobian at t={t_new:.6g} T (Fm={self.Fm})", t=t_new, Fm=self.Fm, params=self.params)
        C, gen = self._newton_buffer(N + nr)
        C[:N, :N] = G
        C[:N, N:] = -R
        C[N:, :N] = MR.T
        C[N:, N:] = 0.0
        if Kt.ndim == 3:  # the chains' blocks: one small inverse per chain
            try:
                Kinv = np.linalg.inv(Kt)
            except np.linalg.LinAlgError as exc:
                raise SolverError(f"FSI beam tangent is singular at t={t_new:.6g} T: {exc}", t=t_new, Fm=self.Fm) from exc
            # the hair rows × the chain's traction columns (distinct (row, column) pairs)
            idx = self._newton_block_index(N + nr)
            if compiled:  # ``_fsi_numba.add_newton_blocks``: the numpy form below, the same numbers
                finite = add_newton_blocks(Kinv, Lc, self.params.n_per_hair, Bv.c_dt, Bv.Omega, C.reshape(-1), idx)
            else:
                Y = Kinv @ Lc  # K⁻¹ L, chain by chain (nc, m, q)
                D = (Bv @ Y[:, lpos, :].reshape(2 * self.n_hn, -1)).reshape(nc, len(lpos), -1)
                C.ravel()[idx] += D.ravel()
                finite = bool(np.all(np.isfinite(D)))  # (G is checked where it is built; R and MR are geometry)

            def k_solve(r):
                return (Kinv @ r.reshape(nc, m, 1)).reshape(-1)

            def l_apply(t):
                return self.apply_load(Lc, t)
        else:  # contact joins chains: K⁻¹ from a dense LU
            self.ncoupled += 1
            Kinv = None
            Ld = np.zeros((nd, N))
            Ld[np.arange(nd).reshape(nc, m)[:, :, None], cols[:, None, :]] = Lc
            # the beams' tangent is small and changes every step: the exact LU (no reuse)
            lu_k = DenseLU().factorize(Kt, context=f"FSI beam tangent LU failed at t={t_new:.6g} T", t=t_new,
                                       Fm=self.Fm)
            cs = self._load_col_set
            Y = lu_k.solve(Ld[:, cs])
            C[np.ix_(hp, cs)] += Bv @ Y[self.dof_pos]

            def k_solve(r):
                return lu_k.solve(r)

            def l_apply(t):
                return Ld @ t
            finite = bool(np.all(np.isfinite(C)))
        if not finite:
            raise SolverError(f"non-finite FSI Jacobian at t={t_new:.6g} T (Fm={self.Fm})", t=t_new, Fm=self.Fm, params=self.params)
        fac = linear.factorize(C, overwrite=True, context=f"FSI Jacobian LU failed at t={t_new:.6g} T", t=t_new, Fm=self.Fm)
        dpos = self.dof_pos

        def solve(res, res_fluid=None, compiled=True):
            """(δq and δξ (ndof + n_ξ,), δt (2N,)) for the residual (beam
            dofs, force balance) and, if given, the no-slip residual
            G t − u (2N,).  With the chains' blocks, the right-hand side and
            the update are compiled (``_fsi_numba.newton_rhs``,
            ``newton_update``: the numpy form below, the same numbers;
            ``compiled=False`` runs that form)."""
            if self._buf_gen != gen:
                raise RuntimeError("these Newton-matrix factors were overwritten by a later newton_matrix")
            if Kinv is not None and compiled:
                rf = res_fluid if res_fluid is not None else res
                rhs = newton_rhs(Kinv, res, nd, dpos, hp, Bv.c_dt, Bv.Omega, N, rf, res_fluid is not None)
                s = fac.solve(rhs)
                return newton_update(Kinv, res, nd, l_apply(s[:N]), s, N), s[:N]
            rq, rx = res[:nd], res[nd:]
            rhs = np.zeros(N + nr)
            rhs[hp] = -(Bv @ k_solve(rq)[dpos])
            if res_fluid is not None:
                rhs[:N] -= res_fluid
            rhs[N:] = -rx
            s = fac.solve(rhs)
            return np.concatenate([-k_solve(rq + l_apply(s[:N])), s[N:]]), s[:N]

        return solve

    def step_system(self, t_new, pos_geo, pos_old, pos0, u0, Bv):
        """The equations of the step to t_new [T] on the fluid geometry
        pos_geo [λ], from the converged configuration pos_old at t_n, with
        the no-slip velocity u = u0 + P_h B Δx_h of the time integrator
        (``fsi_integrator``) and pos0 the configuration Newton starts from
        (its flagellum nodes are the prescribed ones at t_new)."""
        return StepSystem(self, t_new, pos_geo, pos_old, pos0, u0, Bv)


class StepSystem:
    """One step's equations on a frozen fluid geometry (paper Eqs. (A8),
    (A10)–(A13)): unknowns the hair increments Δx_h = x_h − x_h^n and angles
    θ, the swimming velocity ξ and the nodal tractions t; residual
    [F_int + L t; MRᵀ t] with no-slip G t = u0 + R ξ + P_h B Δx_h.

    Attributes: G (2N, 2N), R (2N, n_ξ), Mb (the mass operator M), MR =
    (M ⊗ I) R, Lc (the chains' load blocks), u0 (2N,) [λ/T], Bv (the
    integrator's hair-velocity operator [1/T]), clamp (n_hairs, 2) [rad],
    xh_old (2 n_hn,) [λ], nd (hair dofs), nr (swimming unknowns), N (2 ×
    nodes).
    """

    def __init__(self, problem: FSIProblem, t_new, pos_geo, pos_old, pos0, u0, Bv):
        self.problem = p = problem
        self.t_new = t_new
        self.G, self.R, self.Mb = p.fluid(pos_geo, t_new)
        self.nr, self.N = self.R.shape[1], self.G.shape[0]
        self.clamp = p.clamp_angles(t_new)
        self.u0, self.Bv = u0, Bv
        self.xh_old = pos_old.ravel()[p.hpos_idx]
        self.pos0 = pos0
        self.Lc = p.chain_load(pos_geo)  # (n_chain, 3 nh, 2 (nh + 1))
        self.MR = p.mkron(self.Mb, self.R)  # (M ⊗ I) R: the net force of t is MRᵀ t
        self.nd = p.ndof
        self.H = p.params.H
        self._merit_memo = None

    def velocity(self, dxh, xi):
        """The no-slip velocity u (2N,) [λ/T] at hair increments dxh and ξ."""
        u = self.u0 + self.R @ xi
        u[self.problem.hpos_idx] += self.Bv @ dxh
        return u

    def evaluate(self, dxh, theta, xi, trac, compiled=True):
        """(node positions, residual (ndof + n_ξ,), the tangent's assembler,
        the fluid load L t on the hair dofs) at the iterate.  The beams'
        part in one compiled pass (``FSIProblem.beam_iterate``, the same
        numbers as ``compiled=False``: ``FSIProblem.beam`` and numpy)."""
        p, nd = self.problem, self.nd
        if compiled:
            pos, Fint, kt = p.beam_iterate(self.pos0, self.xh_old + dxh, theta, self.clamp)
        else:
            pos = np.array(self.pos0)
            pos[p.topo.n_flag :] = (self.xh_old + dxh).reshape(-1, 2)
            Fint, kt = p.beam(pos, theta, self.clamp, tangent=False)
        fluid_h = p.apply_load(self.Lc, trac)
        if compiled:
            res, ok = step_residual(Fint, fluid_h, self.MR.T @ trac)  # [F_int + L t; MRᵀ t]
        else:
            res = np.empty(nd + self.nr)
            res[:nd] = Fint + fluid_h
            res[nd:] = self.MR.T @ trac
            ok = all_finite(res)
        if not ok:
            raise SolverError(f"non-finite FSI residual at t={self.t_new:.6g} T (Fm={p.Fm})", t=self.t_new, Fm=p.Fm, params=p.params)
        return pos, res, kt, fluid_h

    def merit(self, res):
        """The residual's 2-norm, forces [μλ/T] and moments/H together
        (kept for the last residual asked: the line search asks for each
        iterate's twice; a residual is never written after ``evaluate``)."""
        memo = self._merit_memo
        if memo is not None and memo[0] is res:
            return memo[1]
        m = float(merit_norm(res, self.problem.dof_rot, self.H))  # compiled: the numpy form's number
        self._merit_memo = (res, m)
        return m

    def update_size(self, dw):
        """The largest hair update, positions in H and angles in rad."""
        # (compiled: ``_fsi_numba.update_size``, the numpy form's number)
        return float(update_size(dw, self.nd, self.H))

    def contact_step(self, pos, dw):
        """The largest fraction of the update dw whose path from pos meets no contact."""
        p = self.problem
        if p.contact is None:
            return 1.0
        dpos_n = np.zeros_like(pos)
        dpos_n[p.topo.n_flag :] = dw[:self.nd].reshape(-1, 3)[:, :2]
        return p.contact.safe_step(pos, dpos_n)

    def tangent(self, Kt, linear, compiled=True):
        """The Newton update as a function of the residual for the beam
        tangent Kt (``FSIProblem.newton_matrix``)."""
        return self.problem.newton_matrix(Kt, self.G, self.Lc, self.Bv, self.R, self.MR, self.t_new, linear, compiled)

    def load_scale(self, trac):
        """|L| |t| (ndof,): the round-off scale of the fluid force."""
        return self.problem.apply_load(np.abs(self.Lc), trac)
