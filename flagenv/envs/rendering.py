"""Frames of the channel scene (matplotlib, off-screen Agg canvas).

Drawn: the channel walls and end stops, the stations and the current target,
the swimmer's actual shape at the current beat phase with its mastigonemes at
their current height (``physics.geometry.body_state``), and an arrow for the
velocity over the last step.  The vertical scale is exaggerated ×1 (lengths
in λ on both axes).
"""
from __future__ import annotations

import math

import numpy as np

from ..physics.geometry import body_state, build_topology
from ..physics.params import H_MIN
from ..fidelity.surrogate import CycleSurrogate

WIDTH_PX, HEIGHT_PX, DPI = 720, 270, 90
CHANNEL_HALF_WIDTH = 0.45  # [λ] drawn only: the channel's side walls are not hydrodynamic yet


class ChannelRenderer:
    def __init__(self, env):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.env = env
        self.fig = Figure(figsize=(WIDTH_PX / DPI, HEIGHT_PX / DPI), dpi=DPI)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes([0.02, 0.14, 0.96, 0.74])
        self._geom = {}
        self._flow_solvers = {}
        self._window = None

    def _shape(self, H: float, t: float):
        """Body-frame node positions and the hair node chains at height H."""
        Hq = 0.0 if H < H_MIN else round(H, 4)
        g = self._geom.get(Hq)
        if g is None:
            p = CycleSurrogate.params_for(self.env.backend.fixed, H=Hq)
            g = (p, build_topology(p))
            if len(self._geom) > 256:
                self._geom.clear()
            self._geom[Hq] = g
        p, topo = g
        pos, _ = body_state(p, topo, t)
        return pos, topo

    def frame(self) -> np.ndarray:
        env = self.env
        ax = self.ax
        ax.clear()
        L = env.config["channel_length"]
        w = CHANNEL_HALF_WIDTH
        t = env.n_steps * env.step_beats
        # channel
        ax.fill_between([0, L], -w, w, color="#eaf3fb", zorder=0)
        ax.plot([0, L], [w, w], color="#555", lw=2)
        ax.plot([0, L], [-w, -w], color="#555", lw=2)
        ax.plot([0, 0], [-w, w], color="#555", lw=3)
        ax.plot([L, L], [-w, w], color="#555", lw=3)
        # stations and target
        for s in getattr(env, "stations", [])[:]:
            ax.plot([s, s], [-w, -0.8 * w], color="#999", lw=1)
        for name in ("station_A", "station_B"):
            if hasattr(env, name):
                s = getattr(env, name)
                ax.plot([s, s], [-w, -0.8 * w], color="#999", lw=1)
                ax.text(s, -0.95 * w, name[-1], ha="center", va="bottom", fontsize=8, color="#666")
        tol = env.config["tolerance"]
        ax.axvspan(env.target - tol, env.target + tol, color="#7ccf7c", alpha=0.35, zorder=1)
        ax.axvline(env.target, color="#2e8b2e", lw=1.5, ls="--", zorder=1)
        # swimmer
        pos, topo = self._shape(env.H, t)
        x0 = env.x - 0.5 * env.body_length
        X = pos[:, 0] + x0
        Y = pos[:, 1]
        f = topo.flag_nodes
        ax.plot(X[f], Y[f], color="#1f3b73", lw=2, zorder=3)
        if topo.hair_nodes.size:
            segs = []
            for side in range(2):
                ids = topo.hair_nodes[:, side, :]
                segs.extend(np.stack([X[ids], Y[ids]], axis=-1))
            from matplotlib.collections import LineCollection

            ax.add_collection(LineCollection(segs, colors="#c0504d", linewidths=1.0, zorder=2))
        if env.render_flow:
            self._draw_flow(ax, x0, t)
        # velocity arrow (length 10 T of travel at the last step's velocity)
        v = env.v_last
        if v != 0.0:
            ax.annotate("", xy=(env.x + 10.0 * v, 0.75 * w), xytext=(env.x, 0.75 * w),
                        arrowprops=dict(arrowstyle="->", color="#d98c00", lw=2), zorder=4)
        extra = ""
        if hasattr(env, "carrying"):
            extra = f"   cargo {'on board' if env.carrying else 'waiting'}   deliveries {env.deliveries}"
        ax.set_title(f"t = {t:6.2f} T   x = {env.x:5.3f} λ   H = {env.H:5.3f} λ (cmd {env.H_cmd:5.3f})   "
                     f"v = {v:+.4f} λ/T   [{env.fidelity}]" + extra, fontsize=8)
        ax.set_xlim(-0.05, L + 0.05)
        ax.set_ylim(-w - 0.05, w + 0.05)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xticks(np.arange(0, math.floor(L) + 1))
        ax.set_yticks([])
        ax.set_xlabel("x [λ]", fontsize=8, labelpad=1)
        ax.tick_params(labelsize=7)
        self.canvas.draw()
        buf = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(buf[..., :3], dtype=np.uint8)

    def _draw_flow(self, ax, x0: float, t: float) -> None:
        """Fluid velocity around the swimmer at this instant (fidelity bem):
        the single-layer flow of the RigidBEM tractions at the node height
        nearest H, plus the drift.  Lab frame, fluid at rest far away."""
        from ..physics.bem import RigidBEM

        env = self.env
        q = env.config["hair_quantum"]
        Hq = round(env.H / q) * q
        solver = self._flow_solvers.get(Hq)
        if solver is None:
            solver = RigidBEM(CycleSurrogate.params_for(env.backend.fixed, H=Hq))
            if len(self._flow_solvers) > 64:
                self._flow_solvers.clear()
            self._flow_solvers[Hq] = solver
        ph = solver.solve_phase(t % 1.0)
        L = env.body_length
        gx, gy = np.meshgrid(np.linspace(-0.4, L + 0.4, 26), np.linspace(-0.8 * CHANNEL_HALF_WIDTH,
                                                                         0.8 * CHANNEL_HALF_WIDTH, 9))
        pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
        d = np.min(np.linalg.norm(pts[:, None, :] - ph.pos[None, :, :], axis=2), axis=1)
        pts = pts[d > 0.03]  # off the body: the field quadrature needs clearance
        u = solver.field_velocity(ph, pts)
        u[:, 0] += env.drift_at(t)
        ax.quiver(pts[:, 0] + x0, pts[:, 1], u[:, 0], u[:, 1], color="#7a8ca8", alpha=0.8, width=0.002,
                  scale=2.0, scale_units="xy", angles="xy", zorder=1.5)

    def show(self, frame: np.ndarray) -> None:
        import matplotlib.pyplot as plt

        if self._window is None:
            plt.ion()
            fig, ax = plt.subplots(figsize=(WIDTH_PX / DPI, HEIGHT_PX / DPI), dpi=DPI)
            ax.axis("off")
            self._window = (fig, ax.imshow(frame))
        else:
            self._window[1].set_data(frame)
        plt.pause(1.0 / self.env.metadata["render_fps"])

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None
