"""Envelope theory for a flagellum with rigid mastigonemes, paper Eqs. (7)-(9).

The idea (paper, "Mastigonemes work as metachronic cilia"): a densely haired
flagellum looks like a thick one, and the envelope of the hair tips is a
surface whose points move on ellipses, like the tips of metachronal cilia.
The small-amplitude envelope model of Blake / Brennen & Winet (1977) for such
a surface gives the swimming velocity

    Eq. (7)  U = ½ k ω (At² + An²) { √(1 - β²) + β },   β = (At² - An²)/(At² + An²)

with An the normal (transverse) and At the tangential amplitude of a surface
point.  Since (At² + An²)β = At² - An² and (At² + An²)√(1 - β²) = 2 At An,
Eq. (7) is the same as U = ½ k ω (At² + 2 At An - An²).  A smooth thin
flagellum (At = 0, β = -1) gives Taylor's sheet, U_f = -½ k ω An².

    Eq. (8)  U* = U / U_f = -{(At/An)² + 1} { √(1 - β²) + β }

For a flagellum with hairs of height H each side, a hair tip traces an
ellipse of semi-axes A (normal) and H sin(arctan(kA)) ≈ k A H (tangential),
paper Fig. 8b; with An = A and At = k A H = 2π An H*:

    Eq. (9)  U* = 1 - 4π H* - 4π² H*²

The swimmer reverses (U* = 0) at the positive root

    H*_rev = (√2 - 1) / (2π) ≈ 0.065925          (``REVERSAL_H_STAR``)

Units: lengths [λ], times [T]; with λ = T = 1, k = ω = 2π, so
U_f = -½ k ω A² = -2π² A*² [λ/T] (velocities in wave speeds c = λ/T).

Dimensionless groups: A* (amplitude), H* (hair height).  The model has no
Nm, L*, mode or domain: it is an infinite, densely haired sheet at small
amplitude.  It ignores the hair spacing (valid as Nm → ∞, the paper compares
with Nm = 16), end effects (L* → ∞), hydrodynamic detail inside the hair
layer, and the O(A*⁴) terms.  Flexible hairs are outside it (their tips do not
trace the rigid ellipse) and raise ValueError.

Power
-----
To first order in the amplitude, a flat surface of 2D Stokes flow moving
with a travelling-wave velocity u_s ∝ exp(i(kx - ωt)) exerts the traction
2μ|k| u_s on the fluid on its side, for normal and tangential motion alike
(the Stokes half-space solution, ψ ∝ (1 + ky)e^{-ky} for the normal and
ψ ∝ y e^{-ky} for the tangential component).  The rate of working per unit
area of one face is therefore 2μk⟨|u_s|²⟩, and for a two-sided sheet

    P / L = 4 μ k ⟨|u_s|²⟩ = 2 μ k ω² (An² + At²)      [μ λ²/T² per λ of length]

For the smooth sheet (At = 0) this is 2μω²kA², twice Taylor's (1951)
μω²kA² per face: the exact small-amplitude dissipation of Taylor's
two-sided swimming sheet.  With hairs it is the dissipation of the
impermeable tip envelope, which leaves out the work done on the fluid inside
the hair layer; it is an envelope-level estimate, not a bound, and is
reported per swimmer as P = L* · (P/L).  Against ``RigidBEM`` (A* = 0.05,
L* = 1, Nm = 16, default resolution) it is within 2 % for the smooth
flagellum but low by ×1.9 at H* = 1/8 and ×4.9 at H* = 3/16: do not use it
as a power cost for tall hairs.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..physics.bem import CycleResult
from ..physics.geometry import K_WAVE, OMEGA
from ..physics.params import SwimmerParams

MU = 1.0  # viscosity μ

#: Positive root of Eq. (9), 4π²H*² + 4πH* - 1 = 0:  H* = (√2 - 1)/(2π).
REVERSAL_H_STAR = (math.sqrt(2.0) - 1.0) / (2.0 * math.pi)


def _real(name: str, value, *, lo: float = 0.0, strict: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value < lo or (strict and value == lo):
        rel = ">" if strict else ">="
        raise ValueError(f"{name} must be finite and {rel} {lo}, got {value!r}")
    return value


def envelope_velocity(At: float, An: float) -> float:
    """Paper Eq. (7): swimming velocity U [λ/T] of a two-sided envelope whose
    points move with tangential amplitude At [λ] and normal amplitude An [λ]
    (k = ω = 2π).  Written as ½kω(At² + 2AtAn - An²), which equals
    ½kω(At² + An²){√(1 - β²) + β}."""
    At = _real("At", At)
    An = _real("An", An)
    return 0.5 * K_WAVE * OMEGA * (At * At + 2.0 * At * An - An * An)


def envelope_beta(At: float, An: float) -> float:
    """β = (At² - An²)/(At² + An²) of Eq. (7)."""
    At = _real("At", At)
    An = _real("An", An)
    if At == 0.0 and An == 0.0:
        raise ValueError("At and An are both zero: β is undefined")
    return (At * At - An * An) / (At * At + An * An)


def envelope_u_star_eq8(At: float, An: float) -> float:
    """Paper Eq. (8): U* = U/U_f = -{(At/An)² + 1}{√(1 - β²) + β}."""
    An = _real("An", An, strict=True)
    beta = envelope_beta(At, An)
    return -((At / An) ** 2 + 1.0) * (math.sqrt(max(0.0, 1.0 - beta * beta)) + beta)


def u_star(H_star: float) -> float:
    """Paper Eq. (9): U* = 1 - 4πH* - 4π²H*² (rigid hairs of height H* [λ])."""
    H_star = _real("H_star", H_star)
    return 1.0 - 4.0 * math.pi * H_star - 4.0 * math.pi**2 * H_star**2


def smooth_velocity(A: float) -> float:
    """Taylor's small-amplitude sheet, U_f = -½ k ω A² [λ/T] (A in [λ])."""
    A = _real("A", A, strict=True)
    return -0.5 * K_WAVE * OMEGA * A * A


def power_per_length(A: float, H_star: float = 0.0) -> float:
    """Dissipation per unit length [μ λ²/T² per λ], two-sided sheet,
    P/L = 2μkω²(An² + At²) with An = A, At = kAH* (see module docstring).
    H_star = 0 gives Taylor's 2μω²kA² exactly."""
    A = _real("A", A, strict=True)
    H_star = _real("H_star", H_star)
    At = K_WAVE * A * H_star
    return 2.0 * MU * K_WAVE * OMEGA**2 * (A * A + At * At)


class EnvelopeModel:
    """The envelope rung of the fidelity ladder, ``cycle() -> CycleResult``.

    U = U*(H*) · U_f(A*) from Eqs. (7)-(9); V = Ω = 0; power from
    ``power_per_length`` times L*.  The model is steady, so the per-phase
    arrays are constant.  Smooth flagella and rigid hairs only: anything
    flexible (an ``Fm`` argument or field other than 0) raises ValueError.
    Nm, mode and domain are ignored (dense-hair, infinite-sheet theory); with
    ``strict=True`` the model raises instead where it is known to be poor:
    sparse hairs (Nm < 8) or amplitudes outside the small-amplitude range
    (k A* > 0.5).
    """

    def __init__(self, params: SwimmerParams, *, Fm: float | None = None, strict: bool = False):
        if not isinstance(params, SwimmerParams):
            raise ValueError(f"params must be a SwimmerParams, got {type(params).__name__}")
        # Eq. (9) is for one hair height both sides; unequal rows turn the
        # swimmer, which a cycle-averaged envelope speed does not describe.
        params.require_symmetric_rows("envelope theory (paper Eq. (9), one height H both sides)")
        if Fm is not None and Fm != 0:
            raise ValueError(
                f"Fm={Fm!r}: envelope theory (paper Eqs. (7)-(9)) covers smooth and rigid-hair flagella only; "
                "use fidelity 'fsi' for flexible mastigonemes"
            )
        for name in ("Fm", "flexibility"):
            val = getattr(params, name, None)
            if val is not None and val != 0 and params.has_hairs:
                raise ValueError(
                    f"{name}={val!r}: envelope theory covers smooth and rigid-hair flagella only; use fidelity 'fsi'"
                )
        if getattr(params, "flexible", False) and params.has_hairs:
            raise ValueError("flexible=True: envelope theory covers smooth and rigid-hair flagella only; use fidelity 'fsi'")
        if strict:
            if params.has_hairs and params.Nm < 8:
                raise ValueError(f"Nm={params.Nm}: envelope theory assumes densely packed hairs (strict mode needs Nm >= 8)")
            if K_WAVE * params.A > 0.5:
                raise ValueError(f"A={params.A}: kA = {K_WAVE * params.A:.3f} > 0.5 is outside the small-amplitude theory (strict mode)")
        self.params = params
        self.neval = 0

    @property
    def H_star(self) -> float:
        """Effective hair height H* [λ] (0 for a smooth flagellum)."""
        return float(self.params.H) if self.params.has_hairs else 0.0

    def cycle(self, progress: bool = False) -> CycleResult:
        p = self.params
        t0 = time.perf_counter()
        Us = u_star(self.H_star)
        U_f = smooth_velocity(p.A)
        U = Us * U_f
        P = power_per_length(p.A, self.H_star) * p.L
        self.neval += 1
        n = p.phases
        wall = time.perf_counter() - t0
        return CycleResult(
            params=p,
            U=float(U),
            V=0.0,
            Omega=0.0,
            power=float(P),
            U_t=np.full(n, U),
            V_t=np.zeros(n),
            Omega_t=np.zeros(n),
            power_t=np.full(n, P),
            wall_time_s=wall,
            counters={"neval": self.neval},
        )
