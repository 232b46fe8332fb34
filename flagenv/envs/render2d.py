"""Top-down frames of the 2-D scene (matplotlib, off-screen Agg canvas).

Drawn to scale on λ axes (x along the channel, y across it, ticks every
1 λ and 0.5 λ): the channel's side walls and ends, the background flow as a
colour field of its speed u(y) [λ/T] with a colour bar (and arrows, length
∝ u(y)), the target (a circle of the tolerance, or the goal line of Transit),
the trail of the body centre, and the swimmer at its pose: the flagellum as
the travelling wave y_b = A sin(2π t − k x_b) at the current beat phase,
with the upper row's hairs (height H_top, on the body's +y side, orange) and
the lower row's (H_bottom, −y side, blue) drawn normal to the body axis at
the Nm-per-λ spacing.  A legend above the channel names the two rows'
colours with each row's current height [λ].  Frames are ``FRAME_SHAPE``
(height, width, 3) uint8.
"""
from __future__ import annotations

import math

import numpy as np

from .rendering import ChannelRenderer

WIDTH_PX, HEIGHT_PX, DPI = 720, 300, 90
FRAME_SHAPE = (HEIGHT_PX, WIDTH_PX, 3)

UPPER_COLOUR, LOWER_COLOUR = "#e67e22", "#2e86c1"  # H_top (+y side), H_bottom (-y side)
TARGET_COLOUR = "#c0392b"
# layout [px]: margins round the channel's axes (ticks and labels left and below, title and legend above),
# and the flow's colour bar (with its ticks and label) to the right of the channel
_LEFT, _BOTTOM, _TOP, _RIGHT = 48, 40, 58, 10
_CBAR_GAP, _CBAR_W, _CBAR_LABELS = 14, 10, 58


def _layout(length: float, width: float, flow: bool):
    """Figure-fraction rects (axes, colour bar or None) that hold the channel at equal aspect, centred."""
    room_w = WIDTH_PX - _LEFT - _RIGHT - (_CBAR_GAP + _CBAR_W + _CBAR_LABELS if flow else 0)
    room_h = HEIGHT_PX - _BOTTOM - _TOP
    span_x, span_y = length + 0.2, width + 0.2  # the limits: 0.1 λ beyond the ends and the walls
    px = min(room_w / span_x, room_h / span_y)  # pixels per λ
    w, h = px * span_x, px * span_y
    x0 = _LEFT + 0.5 * (room_w - w)
    y0 = _BOTTOM + 0.5 * (room_h - h)
    ax = (x0 / WIDTH_PX, y0 / HEIGHT_PX, w / WIDTH_PX, h / HEIGHT_PX)
    if not flow:
        return ax, None
    cb = ((x0 + w + _CBAR_GAP) / WIDTH_PX, (y0 + 0.1 * px) / HEIGHT_PX, _CBAR_W / WIDTH_PX, (h - 0.2 * px) / HEIGHT_PX)
    return ax, cb

def _flow_cmap():
    """A light colour map (white at rest → green at the fastest), leaving the rows' orange and blue legible."""
    from matplotlib.colors import LinearSegmentedColormap

    return LinearSegmentedColormap.from_list("flagenv_flow", ["#ffffff", "#cfe9d2", "#8ccf97"])


class PoseRenderer(ChannelRenderer):
    """The 2-D scene's frames; the window (``show``, ``close``) is the 1-D
    renderer's."""

    def __init__(self, env):  # noqa: D107 (its own canvas; the 1-D renderer's geometry caches are not used)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.env = env
        self.fig = Figure(figsize=(WIDTH_PX / DPI, HEIGHT_PX / DPI), dpi=DPI)
        self.canvas = FigureCanvasAgg(self.fig)
        flow = env.flow is not None and abs(env.flow.u_c) > 0
        ax_rect, cb_rect = _layout(env.length, env.W, flow)
        self.ax = self.fig.add_axes(ax_rect)
        self.cax = self.fig.add_axes(cb_rect) if flow else None
        self._title = self.fig.text(0.5, 0.975, "", ha="center", va="top", fontsize=8.5)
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

    def legend_labels(self):
        """The legend's two row entries, each with the row's current height [λ]
        (the stiffness mode: the row's material Fm at the fixed height)."""
        env = self.env
        if getattr(env, "_stiff", False):
            return (f"upper row (body +y side) Fm = {math.exp(env.S_top):.3g}, H = {env.H_top:.3f} λ",
                    f"lower row (−y side) Fm = {math.exp(env.S_bot):.3g}, H = {env.H_bot:.3f} λ")
        return (f"upper row H_top (body +y side) = {env.H_top:.3f} λ",
                f"lower row H_bottom (−y side) = {env.H_bot:.3f} λ")

    def _draw_flow(self, ell, hw):
        """The flow's speed u(y) as a colour field with its colour bar, and arrows (length ∝ u)."""
        env, ax = self.env, self.ax
        flow = env.flow
        if flow is None or self.cax is None:
            ax.fill_between([0, ell], -hw, hw, color="#eaf3fb", zorder=0)
            return
        ys = np.linspace(-hw, hw, 201)
        us = flow.u(ys)
        lo_u, hi_u = min(0.0, flow.u_c), max(0.0, flow.u_c)
        cmap = _flow_cmap() if flow.u_c > 0 else _flow_cmap().reversed()  # the fastest is always the greenest
        im = ax.imshow(us[:, None], extent=(0, ell, -hw, hw), origin="lower", aspect="auto", cmap=cmap,
                       vmin=lo_u, vmax=hi_u, interpolation="bilinear", zorder=0)
        self.cax.clear()
        cb = self.fig.colorbar(im, cax=self.cax)
        cb.set_label("flow u(y) [λ/T]", fontsize=7.5, labelpad=2)
        cb.set_ticks([lo_u, 0.5 * (lo_u + hi_u), hi_u])
        cb.ax.tick_params(labelsize=7, length=2, pad=1)
        cb.outline.set_linewidth(0.5)
        ya, ua = flow.arrows(7)
        scale = 0.6 / max(abs(flow.u_c), 1e-12)  # [λ per λ/T]: the centreline arrow is 0.6 λ long
        for xa in np.linspace(0.5, ell - 0.5, 5):
            ax.quiver(np.full_like(ya, xa), ya, ua * scale, np.zeros_like(ya), angles="xy", scale_units="xy",
                      scale=1.0, color="#5f8f6a", alpha=0.8, width=0.0025, zorder=1)

    def frame(self) -> np.ndarray:
        from matplotlib.lines import Line2D
        from matplotlib.ticker import MultipleLocator

        env = self.env
        ax = self.ax
        ax.clear()
        ell, hw = env.length, 0.5 * env.W
        self._draw_flow(ell, hw)
        for yy in (-hw, hw):
            ax.plot([0, ell], [yy, yy], color="#444", lw=2.5)
        for xx in (0, ell):
            ax.plot([xx, xx], [-hw, hw], color="#999", lw=1.5, ls=":")
        tx, ty = env.target
        if hasattr(env, "tolerance"):
            ax.add_patch(_circle((tx, ty), env.tolerance))
            ax.plot([tx], [ty], marker="x", color=TARGET_COLOUR, ms=7, zorder=3)
            target = Line2D([], [], color=TARGET_COLOUR, lw=1.2, ls="--", marker="x", ms=5,
                            label=f"target (r = {env.tolerance:g} λ)")
        else:
            ax.plot([tx, tx], [-hw, hw], color=TARGET_COLOUR, lw=1.5, ls="--", zorder=2)
            target = Line2D([], [], color=TARGET_COLOUR, lw=1.5, ls="--", label=f"goal x = {tx:g} λ")
        if len(env.trail) > 1:
            tr = np.asarray(env.trail)
            ax.plot(tr[:, 0], tr[:, 1], color="#888", lw=1.0, zorder=2)
        body, up, lo = self.swimmer_lines()
        for h in up:
            ax.plot(h[:, 0], h[:, 1], color=UPPER_COLOUR, lw=1.0, zorder=4)
        for h in lo:
            ax.plot(h[:, 0], h[:, 1], color=LOWER_COLOUR, lw=1.0, zorder=4)
        ax.plot(body[:, 0], body[:, 1], color="#111", lw=2.0, zorder=5)
        ax.set_xlim(-0.1, ell + 0.1)
        ax.set_ylim(-hw - 0.1, hw + 0.1)
        ax.set_aspect("equal", adjustable="box")
        ax.xaxis.set_major_locator(MultipleLocator(1.0))
        ax.yaxis.set_major_locator(MultipleLocator(0.5))
        ax.tick_params(labelsize=7, length=2.5, pad=1.5)
        ax.set_xlabel("x [λ] (along the channel)", fontsize=7.5, labelpad=1)
        ax.set_ylabel("y [λ]", fontsize=7.5, labelpad=1)
        for side in ("top", "right"):
            ax.spines[side].set_visible(False)
        up_lbl, lo_lbl = self.legend_labels()
        handles = [Line2D([], [], color=UPPER_COLOUR, lw=2.0, label=up_lbl),
                   Line2D([], [], color=LOWER_COLOUR, lw=2.0, label=lo_lbl),
                   target, Line2D([], [], color="#888", lw=1.0, label="trail")]
        ax.legend(handles=handles, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=4, frameon=False,
                  fontsize=7, handlelength=1.4, handletextpad=0.4, columnspacing=1.0, borderaxespad=0.2)
        st = env._last
        contact = "   wall contact" if st is not None and st["contacts"] else ""
        self._title.set_text(f"{env.spec.id if env.spec else type(env).__name__}   "
                             f"t = {env.n_steps * env.step_beats:.0f} T   x = {env.x:.2f} λ   y = {env.y:+.2f} λ   "
                             f"θ = {math.degrees(env.theta):.0f}°{contact}   [{env.fidelity}]")
        self.canvas.draw()
        buf = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(buf[..., :3])


def _circle(centre, radius):
    from matplotlib.patches import Circle

    return Circle(centre, radius, fill=False, ec="#c0392b", lw=1.2, ls="--", zorder=3)


__all__ = ["PoseRenderer", "FRAME_SHAPE"]
