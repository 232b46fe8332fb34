"""Plane Poiseuille flow along the channel, and what it does to the swimmer.

The background flow between the walls y = ±W/2 is

    u(y) = u_c (1 − (2y/W)²),   v = 0            [λ/T]

with centreline speed ``u_c`` (signed: > 0 flows toward +x).  Its shear
rate is γ̇(y) = du/dy = −8 u_c y / W² [1/T] and its vorticity
ω_z = −γ̇ = 8 u_c y / W² [rad/T].

The swimmer is a force- and torque-free Stokes swimmer, so (linearity of
Stokes flow) its motion is its own swimming velocity plus the motion of a
passive body of its shape in the background flow.  The model used here
(``rate``):

- advection by the local flow at the body's centre, ẋ += u(y_c);
- rotation by half the local vorticity plus Jeffery's strain term for a body
  of Bretherton parameter B (0 ≤ B < 1; B = 0 a disc, B → 1 a slender rod):

      θ̇ = ω_z/2 + B (γ̇/2) cos 2θ = −(γ̇/2)(1 − B cos 2θ).

  B = 0 (the default, ``flow_alignment=0``) is "rotated by half its
  vorticity"; B > 0 adds the alignment of an elongated body with the shear
  (for B → 1 it rotates as θ̇ = −γ̇ sin²θ and comes to rest along the flow).
  An ellipse of aspect ratio r has B = (r² − 1)/(r² + 1); the swimmer's
  envelope (L = 1 λ long, 2(A + H) ≈ 0.35 λ thick) is r ≈ 2.9, B ≈ 0.79,
  but its hairs are not an ellipse: B is a model parameter, not a result.

Neglected: the curvature of the profile across the body (u'' = −8u_c/W² is
uniform, it adds a drift ∝ u'' × (body size)², about (L/2)²/W² ≈ 6 % of u_c
for L = 1, W = 2), the walls' effect on the passive part, and the flow's
effect on the beat.
"""
from __future__ import annotations

import math

import numpy as np


class PoiseuilleFlow:
    """u(y) = u_c (1 − (2y/W)²) between y = ±W/2 (module docstring)."""

    def __init__(self, u_c: float, W: float, alignment: float = 0.0):
        self.u_c, self.W, self.B = float(u_c), float(W), float(alignment)

    def u(self, y):
        """Flow speed [λ/T] at lateral position y [λ]."""
        s = 2.0 * np.asarray(y, float) / self.W
        return self.u_c * (1.0 - s * s)

    def shear(self, y):
        """γ̇ = du/dy [1/T]."""
        return -8.0 * self.u_c * np.asarray(y, float) / (self.W * self.W)

    def vorticity(self, y):
        """ω_z = ∂v/∂x − ∂u/∂y [rad/T]."""
        return -self.shear(y)

    def rate(self, y: float, theta: float):
        """(ẋ, ẏ, θ̇) of a passive body at (y, θ): advection by u(y), rotation
        −(γ̇/2)(1 − B cos 2θ) [λ/T, λ/T, rad/T] (scalar fast path)."""
        s = 2.0 * y / self.W
        g = -8.0 * self.u_c * y / (self.W * self.W)
        return self.u_c * (1.0 - s * s), 0.0, -0.5 * g * (1.0 - self.B * math.cos(2.0 * theta))

    def rate_batch(self, y, theta):
        y = np.asarray(y, float)
        s = 2.0 * y / self.W
        g = -8.0 * self.u_c * y / (self.W * self.W)
        return self.u_c * (1.0 - s * s), -0.5 * g * (1.0 - self.B * np.cos(2.0 * np.asarray(theta, float)))

    def arrows(self, n: int = 9):
        """(y, u) at ``n`` lateral stations, for drawing."""
        y = np.linspace(-0.5 * self.W, 0.5 * self.W, n + 2)[1:-1]
        return y, self.u(y)


__all__ = ["PoiseuilleFlow"]
