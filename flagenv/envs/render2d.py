"""Top-down frames of the 2-D scene (matplotlib, off-screen Agg canvas).

Drawn to scale (λ on both axes): the channel's side walls and ends, the
background flow as arrows (length ∝ u(y)), the target (a circle of the
tolerance, or the goal line of Transit), the trail of the body centre, and
the swimmer at its pose: the flagellum as the travelling wave
y_b = A sin(2π t − k x_b) at the current beat phase, with the upper row's
hairs (height H_top, on the body's +y side, orange) and the lower row's
(H_bottom, −y side, blue) drawn normal to the body axis at the Nm-per-λ
spacing.  Frames are ``FRAME_SHAPE`` (height, width, 3) uint8.
"""
from __future__ import annotations

import math

import numpy as np

from .rendering import ChannelRenderer

WIDTH_PX, HEIGHT_PX, DPI = 720, 300, 90
FRAME_SHAPE = (HEIGHT_PX, WIDTH_PX, 3)


class PoseRenderer(ChannelRenderer):
    """The 2-D scene's frames; the window (``show``, ``close``) is the 1-D
    renderer's."""

    def __init__(self, env):  # noqa: D107 (its own canvas; the 1-D renderer's geometry caches are not used)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.env = env
        self.fig = Figure(figsize=(WIDTH_PX / DPI, HEIGHT_PX / DPI), dpi=DPI)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes([0.01, 0.1, 0.98, 0.8])
        self._window = None

    def swimmer_lines(self):
        """Lab-frame polylines: (flagellum (n, 2), upper hairs [(2, 2)], lower hairs [(2, 2)])."""
        env = self.env
        fx = env.model.fixed
        A, L, Nm = float(fx["A"]), float(fx["L"]), int(fx["Nm"])
        t = env.n_steps * env.step_beats
        xb = np.linspace(-0.5 * L, 0.5 * L, 81)
        yb = A * np.sin(2 * math.pi * t - 2 * math.pi * xb)
        c, s = math.cos(env.theta), math.sin(env.theta)

        def lab(px, py):
            return np.stack([env.x + c * px - s * py, env.y + s * px + c * py], axis=-1)

        body = lab(xb, yb)
        # hair roots at Nm per λ; normal of the wave at each root
        n_h = max(1, int(round(Nm * L)))
        xr = -0.5 * L + (np.arange(n_h) + 0.5) * L / n_h
        yr = A * np.sin(2 * math.pi * t - 2 * math.pi * xr)
        slope = -2 * math.pi * A * np.cos(2 * math.pi * t - 2 * math.pi * xr)
        nx, ny = -slope / np.hypot(1, slope), 1 / np.hypot(1, slope)
        up = [lab(np.array([a, a + env.H_top * u]), np.array([b, b + env.H_top * v]))
              for a, b, u, v in zip(xr, yr, nx, ny)] if env.H_top > 1e-4 else []
        lo = [lab(np.array([a, a - env.H_bot * u]), np.array([b, b - env.H_bot * v]))
              for a, b, u, v in zip(xr, yr, nx, ny)] if env.H_bot > 1e-4 else []
        return body, up, lo

    def frame(self) -> np.ndarray:
        env = self.env
        ax = self.ax
        ax.clear()
        ell, hw = env.length, 0.5 * env.W
        ax.fill_between([0, ell], -hw, hw, color="#eaf3fb", zorder=0)
        for yy in (-hw, hw):
            ax.plot([0, ell], [yy, yy], color="#444", lw=2.5)
        for xx in (0, ell):
            ax.plot([xx, xx], [-hw, hw], color="#999", lw=1.5, ls=":")
        if env.flow is not None:
            ys, us = env.flow.arrows(7)
            scale = 0.6 / max(abs(env.flow.u_c), 1e-12)  # [λ per λ/T]: the centreline arrow is 0.6 λ long
            for xa in np.linspace(0.5, ell - 0.5, 5):
                ax.quiver(np.full_like(ys, xa), ys, us * scale, np.zeros_like(ys), angles="xy", scale_units="xy",
                          scale=1.0, color="#7fa7c9", width=0.003, zorder=1)
        tx, ty = env.target
        if hasattr(env, "tolerance"):
            ax.add_patch(_circle((tx, ty), env.tolerance))
            ax.plot([tx], [ty], marker="x", color="#c0392b", ms=8, zorder=3)
        else:
            ax.plot([tx, tx], [-hw, hw], color="#c0392b", lw=1.5, ls="--", zorder=2)
        if len(env.trail) > 1:
            tr = np.asarray(env.trail)
            ax.plot(tr[:, 0], tr[:, 1], color="#888", lw=1.0, zorder=2)
        body, up, lo = self.swimmer_lines()
        for h in up:
            ax.plot(h[:, 0], h[:, 1], color="#e67e22", lw=1.0, zorder=4)
        for h in lo:
            ax.plot(h[:, 0], h[:, 1], color="#2e86c1", lw=1.0, zorder=4)
        ax.plot(body[:, 0], body[:, 1], color="#111", lw=2.0, zorder=5)
        ax.set_xlim(-0.1, ell + 0.1)
        ax.set_ylim(-hw - 0.1, hw + 0.1)
        ax.set_aspect("equal", adjustable="box")
        ax.axis("off")
        st = env._last
        contact = " contact" if st is not None and st["contacts"] else ""
        ax.set_title(f"t = {env.n_steps * env.step_beats:.0f} T   rows (top, bottom) = ({env.H_top:.3f}, "
                     f"{env.H_bot:.3f}) λ   θ = {math.degrees(env.theta):.0f}°{contact}   [{env.fidelity}]",
                     fontsize=9)
        self.canvas.draw()
        buf = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(buf[..., :3])


def _circle(centre, radius):
    from matplotlib.patches import Circle

    return Circle(centre, radius, fill=False, ec="#c0392b", lw=1.2, ls="--", zorder=3)


__all__ = ["PoseRenderer", "FRAME_SHAPE"]
