"""Resistive-force theory (RFT): local anisotropic drag, no hydrodynamic
interactions.  Two things live here:

* ``RFTSolver`` -- the time-resolved rung of the fidelity ladder.  At every
  phase it takes the same mesh and the same prescribed kinematics as
  ``RigidBEM`` (``geometry.build_topology`` / ``geometry.body_state``) and
  replaces the Stokeslet single layer by a local drag law on every flagellum
  and hair element,

      f(s) = Ct (u·t) t + Cn (u·n) n          (force per length on the fluid),

  with u the lab-frame velocity of the material point and t, n the element's
  unit tangent and normal.  The rigid-body velocity ξ = (U,) in paper mode or
  (U, V, Ω) in free mode follows from zero net force (and torque) at each
  phase, exactly as in the BEM; cycle averages are plain means over
  ``params.phases`` equally spaced phases.  Unequal hair rows
  (``H_top`` ≠ ``H_bottom``) come with the mesh: the solver takes them, and in
  free mode the swimmer turns (Ω ≠ 0); RFT has no interactions, so its Ω is
  a cruder estimate than the BEM's.

* ``rft_small_amplitude`` -- the paper's first-order cycle average of the same
  theory, Eqs. (2)-(6) (Gray & Hancock RFT applied to the flagellum and to the
  mastigonemes, Brennen's analysis), in closed form.  The time-resolved solver
  tends to it as A* → 0; ``tests/physics/test_rft.py`` checks that limit.

Units: lengths [λ], times [T], μ = 1.  Drag coefficients are forces per unit
length per unit depth per unit velocity [μ] (2D: force per depth per length
per velocity is a viscosity).  Velocities [λ/T], power per unit depth
[μ λ²/T²].

Drag coefficients (the modelling choice; all exposed as arguments)
------------------------------------------------------------------
Only ratios enter the swimming velocity: U depends on Cn_f/Ct_f, Cn_m/Ct_f and
Ct_m/Ct_f.  The absolute scale enters the power only.

Flagellum.  The paper (and Gray & Hancock's 3D slender-body theory) takes
Cn_f/Ct_f = 2 for a smooth flagellum.  In 3D the coefficients carry the
slender-body logarithm,

    Ct = 2πμ / (ln(2λ/a) - 1/2),     Cn = 4πμ / (ln(2λ/a) + 1/2)

(Gray & Hancock 1955: log factor ln(2λ/a), the wavelength λ over the filament
radius a inside it), and the ratio tends to 2 only as that log grows.  The
2D model of this package has no filament radius: each beam is a line of 2D
Stokeslets (a ribbon of infinite depth), so there is no ln(λ/a).  Its
analogue is fixed by the wavenumber of the motion instead of a radius: a
line of 2D Stokeslets carrying a force density ∝ exp(iks) moves at
u = f/(4μ|k|) (the Fourier transform of -ln|s| is π/|k|), i.e. a flat sheet
undulating at wavenumber k has the exact first-order drag f = 4μk u, half of
it (2μk) from the fluid on each side.  We therefore default to

    Cn_f = 4μk = 8πμ/λ ≈ 25.13 μ,      Ct_f = Cn_f / 2 = 4πμ/λ ≈ 12.57 μ,

which reproduces *both* exact small-amplitude results of Taylor's two-sided
swimming sheet (the limit the BEM converges to for a long flagellum):

    speed    U_f = -(Cn_f/Ct_f - 1) · ½ k ω A² = -½ k ω A²       ⇔ Cn_f/Ct_f = 2
    power    P/L = ½ Cn_f ω² A² = 2 μ ω² k A²                    ⇔ Cn_f = 4μk

(Taylor 1951: rate of working μ ω² k A² per unit area of each face.)  The
length "inside the log" of the 2D model is thus 1/k = λ/2π, the scale on
which the force density varies.  ``gray_hancock_coefficients`` gives the 3D
alternative for users who want an explicit radius.

Mastigonemes.  In the 2D BEM a hair is the same kind of zero-thickness
Stokeslet line as the flagellum, discretised with the same kernel, so the
default gives the hairs the same per-length coefficients,
Cn_m = Cn_f and Ct_m = Ct_f (Cn_m/Ct_m = 2).  The paper gives no values for
Cn_m, Ct_m; this choice is ours.  Change it with ``hair_Cn_over_Ct`` and
``hair_Ct``.

Where RFT fails
---------------
No hydrodynamic interactions: each element feels only its own velocity, so a
hair neither shields its neighbours or the flagellum nor sweeps fluid
collectively with them.  Consequences, measured against ``RigidBEM``
(A* = 0.05, L* = 1, paper mode, default resolution):

* At small amplitude the hairs act only through the group H*·Nm (paper
  Eq. (6)); the time-resolved solver inherits this.  The BEM does not: at
  H*·Nm = 1/4 it gives U* = 0.33, 0.64, 0.81 for Nm = 4, 8, 16 where RFT
  gives 0.27 for all three.  Short dense hairs are over-weighted (RFT
  reverses at H*·Nm = 1/2, i.e. H* = 1/32 for Nm = 16; BEM near 0.06).
* A rigid hair's rotation about its root contributes nothing to the net
  force (the velocity it adds is odd in s ∈ [-H, H] and the drag is linear),
  so the cilium-like sweeping of the paper's envelope argument is absent and
  the hairs enter only as anisotropic drag at their roots.  As H*·Nm → ∞,
  Eq. (6) tends to -(Cn_m - Ct_m)/Cn_m (= -1/2 by default) from above: RFT can
  reverse the swimmer but never give |U*| > 1/2, whereas the BEM reaches
  U* ≈ -1.3 at H* = 1/8 and ≈ -2.6 at H* = 3/16 (Nm = 16).  Tall hairs are
  badly under-weighted.
* No finite-length effect on U beyond the kinematics: for whole wavelengths
  the smooth RFT speed is the sheet's at any L*, while the BEM's smooth
  L* = 1 flagellum swims at ≈ 70 % of the periodic sheet.
"""
from __future__ import annotations

import math
import time

import numpy as np

import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..physics.bem import CycleResult, PhaseResult, phase_times, rigid_modes
from ..physics.errors import SolverError
from ..physics.geometry import K_WAVE, body_state, build_topology, element_endpoints, mass_matrix
from ..physics.params import SwimmerParams

MU = 1.0  # viscosity μ (unit of the package)

# Default flagellum coefficients [μ]: Taylor-sheet calibration, see the module docstring.
CN_FLAGELLUM = 4.0 * MU * K_WAVE  # 4μk = 8πμ/λ
CT_FLAGELLUM = 0.5 * CN_FLAGELLUM  # Cn/Ct = 2


def _check_positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return value


def _reject_flexible(params: SwimmerParams, Fm, model: str) -> None:
    """Both reduced models here assume rigid hairs.  Refuse flexible ones
    whichever way they are declared (an ``Fm`` argument, or a stiffness field
    on the parameters)."""
    if Fm is not None and Fm != 0:
        raise ValueError(f"Fm={Fm!r}: {model} models rigid mastigonemes only (Fm = 0); use fidelity 'fsi'")
    for name in ("Fm", "flexibility"):
        val = getattr(params, name, None)
        if val is not None and val != 0 and params.has_hairs:
            raise ValueError(f"{name}={val!r}: {model} models rigid mastigonemes only; use fidelity 'fsi'")
    if getattr(params, "flexible", False) and params.has_hairs:
        raise ValueError(f"flexible=True: {model} models rigid mastigonemes only; use fidelity 'fsi'")


def gray_hancock_coefficients(radius: float, length: float = 1.0, mu: float = MU) -> tuple[float, float]:
    """3D slender-body drag coefficients of Gray & Hancock (1955) [μ]:

        Ct = 2πμ / (ln(2ℓ/a) - 1/2),    Cn = 4πμ / (ln(2ℓ/a) + 1/2)

    with ``length`` ℓ [λ] inside the log (Gray & Hancock use the wavelength,
    ℓ = λ = 1) and ``radius`` a [λ].  Returns (Ct, Cn).  Not the default of
    this package's 2D model (which has no radius); offered for users who
    want the 3D calibration."""
    radius = _check_positive("radius", radius)
    length = _check_positive("length", length)
    log = math.log(2.0 * length / radius)
    if log <= 0.5:
        raise ValueError(f"radius={radius!r} is not slender against length={length!r}: ln(2ℓ/a) = {log:.3f} <= 1/2")
    return 2.0 * math.pi * mu / (log - 0.5), 4.0 * math.pi * mu / (log + 0.5)


# --------------------------------------------------------------------------
# Paper Eqs. (2)-(6): first-order (small-amplitude) cycle average
# --------------------------------------------------------------------------
def rft_small_amplitude(
    A: float,
    H: float,
    Nm: float,
    Ct_f: float = CT_FLAGELLUM,
    Cn_f: float = CN_FLAGELLUM,
    Ct_m: float | None = None,
    Cn_m: float | None = None,
) -> dict:
    """Closed-form small-amplitude RFT of the paper, Eqs. (2)-(6).

    Per wavelength of flagellum, mean x-force exerted by the body on the
    fluid, to O(A²) (λ = T = 1, so k = ω = 2π and ½kωA² = 2π²A²):

        Eq. (2)  F_xf = λ [ 2π²A² (Cn_f - Ct_f) + Ct_f U ]
        Eq. (3)  F_xm = 2H [ 2π²A² (Ct_m - Cn_m) + Cn_m U ]      (one hair, s ∈ [-H, H])
        Eq. (4)  F_xf + Nm F_xm = 0

    whence

        Eq. (5)  U  = -2π²A² [λ(Cn_f - Ct_f) - 2 H Nm (Cn_m - Ct_m)] / [λ Ct_f + 2 H Nm Cn_m]   [λ/T]
        Eq. (6)  U* = U/U_f = [(Cn_f/Ct_f - 1) - 2 (H*Nm) (Cn_m - Ct_m)/Ct_f] / [1 + 2 (H*Nm) Cn_m/Ct_f]

    with U_f = -2π²A² = -½kωA² the paper's normaliser (Taylor's sheet; equal
    to the smooth RFT speed when Cn_f/Ct_f = 2).  The hairs enter only
    through the dimensionless group H*·Nm (mastigoneme length per
    wavelength, per side), the collapse that the paper criticises.

    Args: A = A* [λ], H = H* [λ], Nm [1/λ]; coefficients [μ] (hair ones
    default to the flagellum's).  Returns dict with U [λ/T], U_star,
    U_f [λ/T], HNm (= H*·Nm), and the reversal height H_rev = H* at which
    U = 0 for this Nm (inf if the hairs cannot reverse the swimmer).
    """
    _check_positive("A", A)
    for name, val in (("H", H), ("Nm", Nm)):
        if isinstance(val, bool) or not isinstance(val, (int, float, np.floating, np.integer)) or not math.isfinite(val) or val < 0:
            raise ValueError(f"{name} must be finite and >= 0, got {val!r}")
    Ct_f = _check_positive("Ct_f", Ct_f)
    Cn_f = _check_positive("Cn_f", Cn_f)
    Ct_m = Ct_f if Ct_m is None else _check_positive("Ct_m", Ct_m)
    Cn_m = Cn_f if Cn_m is None else _check_positive("Cn_m", Cn_m)
    lam = 1.0
    hn = float(H) * float(Nm)  # H*·Nm, hair length per wavelength per side [1]
    drive = 2.0 * math.pi**2 * A**2  # ½ k ω A² [λ/T]
    U = -drive * (lam * (Cn_f - Ct_f) - 2.0 * hn * (Cn_m - Ct_m)) / (lam * Ct_f + 2.0 * hn * Cn_m)
    U_f = -drive
    U_star = ((Cn_f / Ct_f - 1.0) - 2.0 * hn * (Cn_m - Ct_m) / Ct_f) / (1.0 + 2.0 * hn * Cn_m / Ct_f)
    # U = 0  ⇔  H*Nm = λ(Cn_f - Ct_f) / (2 (Cn_m - Ct_m))
    if Cn_m > Ct_m and Cn_f > Ct_f and Nm > 0:
        H_rev = (Cn_f - Ct_f) / (2.0 * (Cn_m - Ct_m)) / float(Nm)
    else:
        H_rev = math.inf
    return {"U": U, "U_star": U_star, "U_f": U_f, "HNm": hn, "H_rev": H_rev}


# --------------------------------------------------------------------------
# Time-resolved RFT on the BEM mesh
# --------------------------------------------------------------------------
class RFTSolver:
    """Time-resolved resistive-force theory on the same mesh and kinematics as
    ``RigidBEM``, same interface: ``cycle() -> CycleResult``.

    Args:
        params: the swimmer (rigid hairs; any mode and domain).
        Cn_over_Ct: flagellum drag ratio Cn_f/Ct_f (default 2, the paper's
            value for a smooth flagellum).
        Ct: flagellum tangential coefficient Ct_f [μ] (default 4πμ/λ, the
            Taylor-sheet calibration; see the module docstring).  Only the
            power depends on it when the hair coefficients scale with it.
        hair_Cn_over_Ct: Cn_m/Ct_m for the mastigonemes (default: same as
            the flagellum).
        hair_Ct: Ct_m [μ] for the mastigonemes (default: same as Ct_f).
        Fm: flexibility number; anything but 0/None raises ValueError (RFT
            here is for rigid hairs only).

    Per phase the work is one small dense solve of size n_r (1 or 3); the
    counters are ``nassemble`` (resistance assemblies) and ``nsolve``.
    """

    def __init__(
        self,
        params: SwimmerParams,
        Cn_over_Ct: float = 2.0,
        Ct: float = CT_FLAGELLUM,
        hair_Cn_over_Ct: float | None = None,
        hair_Ct: float | None = None,
        *,
        Fm: float | None = None,
    ):
        if not isinstance(params, SwimmerParams):
            raise ValueError(f"params must be a SwimmerParams, got {type(params).__name__}")
        _reject_flexible(params, Fm, "RFT")
        self.params = params
        self.Ct_f = _check_positive("Ct", Ct)
        self.Cn_f = self.Ct_f * _check_positive("Cn_over_Ct", Cn_over_Ct)
        self.Ct_m = self.Ct_f if hair_Ct is None else _check_positive("hair_Ct", hair_Ct)
        ratio_m = Cn_over_Ct if hair_Cn_over_Ct is None else _check_positive("hair_Cn_over_Ct", hair_Cn_over_Ct)
        self.Cn_m = self.Ct_m * ratio_m
        self.topo = build_topology(params)
        self.periodic = self.topo.period is not None
        n_flag_elems = self.topo.n_flag - (0 if self.periodic else 1)
        self.elem_is_hair = np.zeros(self.topo.elems.shape[0], dtype=bool)
        self.elem_is_hair[n_flag_elems:] = True
        self.nassemble = 0
        self.nsolve = 0

    @property
    def coefficients(self) -> dict:
        """The drag coefficients in use [μ]."""
        return {"Ct_f": self.Ct_f, "Cn_f": self.Cn_f, "Ct_m": self.Ct_m, "Cn_m": self.Cn_m}

    def small_amplitude(self) -> dict:
        """Paper Eqs. (5)-(6) with this solver's coefficients.  Eq. (3) is
        linear in the hair length, so unequal rows enter through their mean
        height (H_top + H_bottom)/2; the closed form gives U only (no Ω)."""
        p = self.params
        H_mean = 0.5 * (p.h_top + p.h_bottom)
        return rft_small_amplitude(
            p.A, H_mean if p.has_hairs else 0.0, p.Nm if p.has_hairs else 0,
            Ct_f=self.Ct_f, Cn_f=self.Cn_f, Ct_m=self.Ct_m, Cn_m=self.Cn_m,
        )

    def center(self, pos: np.ndarray) -> np.ndarray:
        """Rotation centre: the flagellum's node centroid (as in RigidBEM)."""
        return pos[self.topo.flag_nodes].mean(axis=0)

    def resistance(self, pos: np.ndarray):
        """Sparse symmetric (2N × 2N) resistance matrix K (scipy CSR, nodal
        dofs interleaved x, y) with uᵀ K u = ∫ f·u ds for nodal velocities u
        interpolated linearly along each straight element, f = (Ct t tᵀ +
        Cn n nᵀ) u.  K u gives the nodal force weights ∫ N_a f ds [μ λ/T]."""
        topo = self.topo
        a, b = element_endpoints(topo, pos)
        d = b - a
        le = np.linalg.norm(d, axis=1)
        if np.any(le <= 0.0) or not np.all(np.isfinite(le)):
            raise SolverError(f"degenerate element (zero or non-finite length) in the RFT mesh for {self.params}")
        t = d / le[:, None]
        Ct = np.where(self.elem_is_hair, self.Ct_m, self.Ct_f)
        Cn = np.where(self.elem_is_hair, self.Cn_m, self.Cn_f)
        # C_e = Ct t tᵀ + Cn n nᵀ = Cn I + (Ct - Cn) t tᵀ
        C = Cn[:, None, None] * np.eye(2)[None] + (Ct - Cn)[:, None, None] * t[:, :, None] * t[:, None, :]
        i, j = topo.elems[:, 0], topo.elems[:, 1]
        rows, cols, vals = [], [], []
        # consistent mass weights ∫N_a N_b ds: l/3 on the diagonal, l/6 off it
        for ra, rb, w in ((i, i, 1 / 3), (j, j, 1 / 3), (i, j, 1 / 6), (j, i, 1 / 6)):
            blk = (w * le)[:, None, None] * C
            for p in range(2):
                for q in range(2):
                    rows.append(2 * ra + p)
                    cols.append(2 * rb + q)
                    vals.append(blk[:, p, q])
        n2 = 2 * topo.n_nodes
        K = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n2, n2))
        self.nassemble += 1
        return K

    def _solve_xi(self, t: float, pos: np.ndarray, vel_shape: np.ndarray):
        """Rigid-body velocity ξ from zero net force (and torque),
        Rᵀ K (u_s + R ξ) = 0; returns (ξ, lab velocity u, K)."""
        K = self.resistance(pos)
        R = rigid_modes(pos, self.params.mode, self.periodic, self.center(pos))
        us = vel_shape.ravel()
        KR = K @ R  # K is symmetric, so (KR)ᵀ = Rᵀ K
        xi = np.linalg.solve(R.T @ KR, -(KR.T @ us))
        self.nsolve += 1
        if not np.all(np.isfinite(xi)):
            raise SolverError(f"RFT produced a non-finite rigid-body velocity at t={t} for {self.params}", t=t, params=self.params)
        return xi, us + R @ xi, K

    def solve_state(self, t: float, pos: np.ndarray, vel_shape: np.ndarray) -> PhaseResult:
        """Solve at given node positions [λ] and shape velocities [λ/T]
        (body frame).  The PhaseResult's traction is the nodal force per
        length on the fluid, recovered from the force weights by the
        consistent mass matrix (the BEM's linear interpolation)."""
        xi, u, K = self._solve_xi(t, pos, vel_shape)
        fw = K @ u  # nodal force weights ∫ N_a f ds on the fluid
        power = float(u @ fw)
        lu = spla.splu(mass_matrix(self.topo, pos).tocsc())
        fw2 = fw.reshape(-1, 2)
        trac = np.stack([lu.solve(fw2[:, 0]), lu.solve(fw2[:, 1])], axis=1)
        U = float(xi[0])
        V = float(xi[1]) if xi.size > 1 else 0.0
        Om = float(xi[2]) if xi.size > 2 else 0.0
        return PhaseResult(t=t, U=U, V=V, Omega=Om, power=power, traction=trac, pos=pos, vel=u.reshape(-1, 2))

    def solve_phase(self, t: float) -> PhaseResult:
        """Solve at phase t [T]."""
        pos, vel = body_state(self.params, self.topo, t)
        return self.solve_state(t, pos, vel)

    def _phase_velocity(self, t: float):
        """(ξ, power) at phase t without the traction recovery (the cycle's hot path)."""
        pos, vel = body_state(self.params, self.topo, t)
        xi, u, K = self._solve_xi(t, pos, vel)
        return xi, float(u @ (K @ u))

    def cycle(self, progress: bool = False) -> CycleResult:
        """Cycle-averaged U, V [λ/T], Ω [rad/T] and power [μλ²/T²] over
        ``params.phases`` equally spaced phases."""
        p = self.params
        t0 = time.perf_counter()
        it = phase_times(p.phases, progress, desc="phases (rft)")
        U_t = np.zeros(p.phases)
        V_t = np.zeros(p.phases)
        O_t = np.zeros(p.phases)
        P_t = np.zeros(p.phases)
        for k, t in enumerate(it):
            xi, P_t[k] = self._phase_velocity(float(t))
            U_t[k] = xi[0]
            V_t[k] = xi[1] if xi.size > 1 else 0.0
            O_t[k] = xi[2] if xi.size > 2 else 0.0
        return CycleResult.from_phases(p, U_t, V_t, O_t, P_t, time.perf_counter() - t0,
                                       {"nassemble": self.nassemble, "nsolve": self.nsolve})
