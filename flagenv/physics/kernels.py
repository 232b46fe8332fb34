"""2D Stokeslets: the Green's functions of Stokes flow, one class per domain.

Every kernel returns the three independent components (K_xx, K_xy, K_yy) of
4πμ G_ij at separations (dx, dy) = x - x' [λ]; the factor 1/(4πμ) is applied
by the quadrature.  Each also returns its *regular part*, the kernel minus the
free-space Stokeslet, which is smooth at zero separation; the quadrature
integrates the free-space singular part in closed form and the regular part by
Gauss quadrature.

Free space (paper Eq. (A9)):

    4πμ G_ij = -ln(R/λ) δ_ij + R_i R_j / R²

The length inside the logarithm is λ (= 1 in these units).  With zero net
force it drops out; in ``paper`` mode the y-force is not balanced, so results
there are for this choice.

Periodic (a row of Stokeslets with period a along x, k_a = 2π/a).  With

    Φ = ½ ln[2 (cosh k_a y - cos k_a x)]        (Σ_n ln|r - n a e_x| + const)

the periodic sum of the free-space kernel is, up to a constant in K_xx,

    K_xx = -Φ - y ∂Φ/∂y + 1,   K_xy = y ∂Φ/∂x,   K_yy = -Φ + y ∂Φ/∂y.

(The first follows from (x+na)²/r_n² = 1 - y²/r_n²; the Σ 1 it leaves is the
divergent constant, which multiplies the net x-force and so drops out when that
force is balanced.)  As |y| → ∞, K_yy → 0 and K_xy → 0, so a net y-force per
period leaves the fluid at infinity at rest: no Stokes paradox in y.
"""
from __future__ import annotations

import math

import numpy as np


def free_space(dx: np.ndarray, dy: np.ndarray):
    """4πμ G of the free-space 2D Stokeslet, paper Eq. (A9)."""
    r2 = dx * dx + dy * dy
    log_r = 0.5 * np.log(r2)
    inv = 1.0 / r2
    return -log_r + dx * dx * inv, dx * dy * inv, -log_r + dy * dy * inv


class FreeSpaceKernel:
    """Unbounded fluid at rest at infinity."""

    period = None
    name = "finite"

    def evaluate(self, dx, dy):
        return free_space(dx, dy)

    def regular_part(self, dx, dy):
        return None  # the kernel is its own singular part

    def wrap(self, dx):
        return dx


class PeriodicKernel:
    """Infinite row of Stokeslets, period ``a`` [λ] along x."""

    name = "periodic"

    def __init__(self, period: float):
        if not (period > 0 and math.isfinite(period)):
            raise ValueError(f"period={period!r} must be positive and finite")
        self.period = float(period)
        self.k = 2.0 * math.pi / self.period

    def wrap(self, dx):
        """Nearest periodic image of a separation along x."""
        return dx - self.period * np.round(dx / self.period)

    def _phi(self, dx, dy):
        """Φ, ∂Φ/∂x, ∂Φ/∂y, written without cancellation near r = 0 and
        without overflow at large |y|: with q = exp(-k|y|),
        2(cosh ky - cos kx) = e^{k|y|} [(1-q)² + 4 q sin²(kx/2)]."""
        k = self.k
        ay = np.abs(k * dy)
        q = np.exp(-ay)
        one_m_q = -np.expm1(-ay)
        sh = np.sin(0.5 * k * dx)
        den = one_m_q * one_m_q + 4.0 * q * sh * sh
        phi = 0.5 * ay + 0.5 * np.log(den)
        phi_x = k * q * np.sin(k * dx) / den
        phi_y = 0.5 * k * np.sign(dy) * (1.0 - q * q) / den
        return phi, phi_x, phi_y

    def evaluate(self, dx, dy):
        phi, phi_x, phi_y = self._phi(dx, dy)
        return -phi - dy * phi_y + 1.0, dy * phi_x, -phi + dy * phi_y

    def regular_part(self, dx, dy):
        kxx, kxy, kyy = self.evaluate(dx, dy)
        gxx, gxy, gyy = free_space(dx, dy)
        return kxx - gxx, kxy - gxy, kyy - gyy


def make_kernel(period: float | None):
    return FreeSpaceKernel() if period is None else PeriodicKernel(period)
