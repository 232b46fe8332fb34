"""Analytic and independent reference solutions used by the tests.

Each function states where its formula comes from.  Units: λ = T = μ = 1.
"""
from __future__ import annotations

import numpy as np

K = 2.0 * np.pi  # wavenumber k [1/λ]
OMEGA = 2.0 * np.pi  # angular frequency ω [1/T]


def rotating_circle_torque(a: float, Omega: float, mu: float = 1.0) -> float:
    """Torque per unit depth exerted on the fluid by a circle of radius a
    rotating at Ω in 2D Stokes flow: 4πμa²Ω (the traction is 2μΩ e_θ)."""
    return 4.0 * np.pi * mu * a * a * Omega


def rotating_circle_flow(a: float, Omega: float, r: np.ndarray) -> np.ndarray:
    """Azimuthal speed u_θ = Ω a² / r outside the rotating circle."""
    return Omega * a * a / r


def taylor_sheet_series(eps: np.ndarray) -> np.ndarray:
    """Taylor's small-amplitude swimming speed |U|/c = ½ (kA)² (leading order)."""
    return 0.5 * np.asarray(eps) ** 2


def sheet_speed_spectral(eps: float, n_modes: int = 40, n_points: int = 400) -> float:
    """U/c of an infinite sheet y = A sin(ωt - kx) whose material points move
    only in y, fluid on one side, by an independent method: the biharmonic
    stream function above the sheet,

        ψ = u_∞ y + Σ_n e^{-nky} [(a_n + b_n y) cos nkx + (c_n + d_n y) sin nkx],

    with u = ψ_y = 0 and v = -ψ_x = Aω cos(kx) imposed in least squares at
    n_points collocation points on the sheet at t = 0 (y = -A sin kx).
    No shear term at infinity means zero net x-force.  Converges spectrally for
    kA below about 0.5.  The sheet swims at U = -u_∞.
    """
    A = eps / K
    x = np.linspace(0.0, 1.0, n_points, endpoint=False)
    y = -A * np.sin(K * x)
    cols_u = [np.ones_like(x)]
    cols_v = [np.zeros_like(x)]
    for n in range(1, n_modes + 1):
        e = np.exp(-n * K * y)
        c, s = np.cos(n * K * x), np.sin(n * K * x)
        for trig, dtrig in ((c, -n * K * s), (s, n * K * c)):
            for lin in (False, True):
                fac = y if lin else 1.0
                dfac = 1.0 if lin else 0.0
                cols_u.append((dfac - n * K * fac) * e * trig)  # ∂ψ/∂y
                cols_v.append(-fac * e * dtrig)  # -∂ψ/∂x
    A_mat = np.vstack([np.array(cols_u).T, np.array(cols_v).T])
    rhs = np.concatenate([np.zeros_like(x), A * OMEGA * np.cos(K * x)])
    sol, *_ = np.linalg.lstsq(A_mat, rhs, rcond=None)
    resid = np.abs(A_mat @ sol - rhs).max()
    if resid > 1e-8 * A * OMEGA:
        raise RuntimeError(f"spectral sheet solution did not converge (residual {resid:.2e})")
    return -float(sol[0])  # U = -u_∞ (< 0: against the wave)


def envelope_U_star(H: float) -> float:
    """Paper Eq. (9): U* = -4π²H*² - 4πH* + 1."""
    return -4.0 * np.pi**2 * H * H - 4.0 * np.pi * H + 1.0
