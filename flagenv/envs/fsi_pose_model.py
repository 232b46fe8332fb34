"""The 2-D stiffness mode's truth: ``FlexibleFSI`` in the channel in the
loop, behind ``models.SwimmerModel`` (fidelity ``"fsi"``).

``FSIPoseModel`` steps one FSI swimmer (the environments' swimmer: A* =
0.05, L* = 1, Nm = 16, both rows at H* = 1/8, free mode, at the FSI's
default mesh and 64 steps per beat, the resolution the channel stiffness
model was measured on) between the channel's walls (W = ``channel_width``,
closed far field), and answers each substep's **body-frame** means (U, V
[λ/T], Ω [rad/T], P [μλ²/T²]) of ``FlexibleFSI.advance`` over the substep.

* **The pose.**  The FSI holds the pose fixed (the channel's operator is
  built at one (y₀, θ)); the env moves it between control steps.  At the
  start of each control step (``begin_step(pose)``) the solver is carried
  to the step's starting pose by ``FlexibleFSI.moved`` (the hair state is in
  the body frame and is kept; only the walls move relative to the body) and
  stays there for the whole step: the quasi-steady assumption of the
  channel maps, at the control step's length.  Without ``begin_step`` the
  first substep's pose is taken.
* **The rows' rigidity.**  Each substep sets the rows' flexibility numbers
  (Fm_top, Fm_bottom) = exp(lnFm) on the current hair shape
  (``FlexibleFSI.set_Fm``: the new rigidity acts from the next FSI step
  on), as the 1-D ``backends.FSILoopBackend`` does: ``lnFm`` is the rows'
  mean *material* over the substep (the env's lag of time
  ``stiffness_time``, ``actuators.Actuators``); the hairs' own lag behind
  their material is the FSI's physics, not a model.
* **The hidden state** is the ``FSIState`` (``get_hidden`` / ``set_hidden``),
  carried across steps.
* **Reset** (``start``) restores a settled periodic gait at the rows'
  (Fm_top, Fm_bottom), solved once per (Fm pair, pose bucket) by
  ``fsi_cache.settled_state`` (in-memory LRU; on disk with ``cache_dir`` or
  FLAGENV_FSI_CACHE) at the bucket's pose and moved to the exact pose:
  ``pose_bucket`` = (Δy [λ], Δθ [rad]) (None: settle at the exact pose).
  The bucket's pose is y rounded toward the axis and θ rounded to the
  nearest multiple, so it fits wherever the exact pose does except near a
  corner of the window; there the exact pose is settled.
* **Where the FSI fits.**  The env's contact rectangle (half-thickness
  A + H_max) lets the centre come nearer a wall than the FSI's channel
  operator allows (``ChannelBEM`` with bending hairs checks the whole
  beat's envelope, every hair's reach H round its root, against the
  walls).  The FSI is solved at the *solved pose*: y clamped into the range
  where that envelope keeps ``FIT_GAP`` [λ] from both walls at the body's
  θ (``fit_range``), θ itself; the quasi-static model clamps its map the
  same way.  ``info["hidden"]["pose_solved"]`` reports it.
* **Failures.**  A step whose Newton solve does not converge raises
  ``ConvergenceError`` (a ``SolverError``), a pose where the swimmer does
  not fit between the walls ``NearContactError``, a non-finite mean
  ``SolverError``: the env turns each into ``EnvSolverError`` and restores
  the state at the start of the step (never a NaN).

The tables of the quasi-static model (``stiff_model.RowStiffnessModel``) are
kept for what the env reads beside the physics: the power scale of the
reward (the bare flagellum on the axis), the headway check (``U_max``), the
Fm range and the map window (``in_window``).
"""
from __future__ import annotations

import math
import time

from ..physics.errors import NearContactError, SolverError
from .stiff_model import RowStiffnessModel

# the mesh keys of fsi_options (SwimmerParams fields); the rest are FlexibleFSI keywords
_MESH_KEYS = ("n_per_wavelength", "n_per_hair", "Nm", "A", "L")
DEFAULT_POSE_BUCKET = (0.1, math.pi / 16)  # (Δy [λ], Δθ [rad]) of the settled-gait cache
FIT_GAP = 0.05  # [λ] the least gap between the walls and the swimmer's padded beat envelope at a solved pose


class FSIPoseModel:
    """FlexibleFSI in the channel in the loop (module docstring).

    ``fsi_options``: mesh overrides (``n_per_wavelength``, ``n_per_hair``,
    ``Nm``, ``A``, ``L``), ``steps_per_cycle`` and any ``FlexibleFSI``
    keyword.  ``pose_bucket``: (Δy [λ], Δθ [rad]) of the settled-gait cache,
    or None.  ``cache_dir``: the on-disk cache of settled gaits."""

    fidelity = "fsi"
    rows = 2
    flexible = True

    def __init__(self, *, walls: str = "map", channel_width: float = 2.0, map_path=None, free_path=None,
                 stiffness_model=None, fsi_options: dict | None = None, pose_bucket=DEFAULT_POSE_BUCKET,
                 cache_dir=None):
        if walls != "map":
            raise ValueError(f"walls={walls!r}: fidelity 'fsi' solves the walls themselves (walls='map' only)")
        self.table = RowStiffnessModel(walls=walls, channel_width=channel_width, map_path=map_path,
                                       free_path=free_path, stiffness_model=stiffness_model)
        t = self.table
        self.H, self.H_range, self.Fm_range, self.lnFm_range = t.H, t.H_range, t.Fm_range, t.lnFm_range
        self.walls, self.W, self.fixed, self.map, self.full = walls, float(channel_width), t.fixed, t.map, t.full
        opts = dict(fsi_options or {})
        fx = {k: v for k, v in t.csm.spec["fixed"].items() if k in ("A", "L", "H", "Nm", "mode")}
        self.steps_per_cycle = int(opts.pop("steps_per_cycle", t.csm.spec["fixed"].get("steps_per_cycle", 64)))
        for k in _MESH_KEYS:
            if k in opts:
                fx[k] = opts.pop(k)
        self.swimmer = dict(fx, domain="channel", W=self.W)
        self.options = opts
        if pose_bucket is not None:
            dy, dth = (float(v) for v in pose_bucket)
            if not (dy > 0 and dth > 0):
                raise ValueError(f"pose_bucket={pose_bucket!r}: (Δy [λ], Δθ [rad]) must be > 0, or None")
            pose_bucket = (dy, dth)
        self.pose_bucket = pose_bucket
        self.cache_dir = cache_dir
        self.solver = None
        self._held = None
        self._fit, self._topo = {}, None  # the pose (y, θ) held over the current control step
        self.wall_s = 0.0  # [s] in the FSI (steps and moves)
        self.move_wall_s = 0.0  # [s] of it in moving the solver (new channel operators)
        self.start_wall_s = 0.0
        self.substeps = self.fsi_steps = self.moves = self.starts = 0

    # -- the swimmer ---------------------------------------------------------------
    def params_at(self, y: float, theta: float):
        from ..physics.params import SwimmerParams

        return SwimmerParams(**self.swimmer, y0=float(y), theta=float(theta))

    def fit_range(self, theta: float):
        """(y_lo, y_hi) [λ]: the centre offsets at body angle θ [rad] where
        the padded beat envelope (``ChannelBEM._sweep_positions`` with
        bending hairs) keeps ``FIT_GAP`` from both walls."""
        got = self._fit.get(theta)
        if got is None:
            from ..physics.channel import beat_positions
            from ..physics.geometry import build_topology

            p = self.params_at(0.0, 0.0)
            topo = self._topo if self._topo is not None else build_topology(p)
            self._topo = topo
            env = beat_positions(p, topo, 0.0, theta)
            flag = beat_positions(p, topo, 0.0, theta, nodes=topo.flag_nodes)
            y_hi = max(env[:, 1].max(), flag[:, 1].max() + p.H)
            y_lo = min(env[:, 1].min(), flag[:, 1].min() - p.H)
            got = (-0.5 * self.W + FIT_GAP - y_lo, 0.5 * self.W - FIT_GAP - y_hi)
            if len(self._fit) > 4096:
                self._fit.clear()
            self._fit[theta] = got
        return got

    def solved_pose(self, y: float, theta: float):
        """The pose the FSI is solved at for the env's (y [λ], θ [rad]):
        y clamped into ``fit_range(θ)``."""
        lo, hi = self.fit_range(float(theta))
        if not lo <= hi:
            raise NearContactError(f"fidelity 'fsi': at theta={theta!r} the swimmer's beat envelope does not fit "
                                   f"the channel (W={self.W}) with a gap of {FIT_GAP} λ")
        return min(max(float(y), lo), hi), float(theta)

    def bucket(self, y: float, theta: float):
        """The settled-gait cache's pose for (y [λ], θ [rad]): y rounded
        toward the axis, θ to the nearest multiple of Δθ."""
        if self.pose_bucket is None:
            return float(y), float(theta)
        dy, dth = self.pose_bucket
        yb = math.copysign(math.floor(abs(y) / dy + 1e-9) * dy, y)
        return (0.0 if yb == 0 else yb), round(theta / dth) * dth

    def _move(self, y: float, theta: float) -> None:
        s = self.solver
        if (s.params.y0, s.params.theta) == (y, theta):
            return
        t0 = time.perf_counter()
        try:
            self.solver = s.moved(y, theta)
        except NearContactError:
            raise
        except ValueError as exc:  # the clearance check of the channel operator at the pose
            raise NearContactError(f"fidelity 'fsi': the swimmer does not fit the channel at y={y!r}, "
                                   f"theta={theta!r}: {exc}") from exc
        dt = time.perf_counter() - t0
        self.move_wall_s += dt
        self.wall_s += dt
        self.moves += 1

    # -- models.SwimmerModel -------------------------------------------------------
    def start(self, H, lnFm, pose) -> None:
        """The settled gait of rows of material ``lnFm`` = (ln Fm_top,
        ln Fm_bottom) at ``pose`` = (y, θ), at beat phase 0 (the env's
        clock starts there)."""
        from ..physics.fsi import FlexibleFSI
        from ..physics.fsi_cache import settled_state

        t0 = time.perf_counter()
        Ft, Fb = math.exp(lnFm[0]), math.exp(lnFm[1])
        y, th = self.solved_pose(pose[0], pose[1])
        opts = dict(self.options, Fm_bottom=Fb)
        st = None
        yb, tb = self.bucket(y, th)
        yb = self.solved_pose(yb, tb)[0]
        for py, pt in ((yb, tb), (y, th)) if (yb, tb) != (y, th) else ((y, th),):
            try:
                pb = self.params_at(py, pt)
                st, _ = settled_state(pb, Ft, self.steps_per_cycle, cache_dir=self.cache_dir, **opts)
                break
            except ValueError as exc:  # the bucket's pose does not fit (near a corner): the exact one
                err = exc
        if st is None:
            raise NearContactError(f"fidelity 'fsi': the swimmer does not fit the channel at y={y!r}, "
                                   f"theta={th!r}: {err}") from err
        try:
            p = self.params_at(y, th)
            f = FlexibleFSI(p, Ft, self.steps_per_cycle, **opts)
        except ValueError as exc:
            raise NearContactError(f"fidelity 'fsi': the swimmer does not fit the channel at y={y!r}, "
                                   f"theta={th!r}: {exc}") from exc
        st.params = p
        f.set_state(st)
        f.t = 0.0  # the env's clock; the settled state is at beat phase 0
        self.solver = f
        self._held = None
        self.starts += 1
        self.start_wall_s += time.perf_counter() - t0

    def begin_step(self, pose) -> None:
        """Hold ``pose`` = (y [λ], θ [rad]) (its solved pose) over the coming
        control step and carry the solver there (``FlexibleFSI.moved``)."""
        self._require()
        self._held = self.solved_pose(pose[0], pose[1])
        self._move(*self._held)

    def substep(self, H, lnFm, pose, key, dt):
        """(U, V [λ/T], Ω [rad/T], P [μλ²/T²]), body frame, the FSI's
        time-weighted means over ``dt`` [T] at the rows' mean material
        ``lnFm`` and the held pose (``begin_step``; else ``pose``)."""
        s = self._require()
        if self._held is None:
            self._held = self.solved_pose(pose[0], pose[1])
            self._move(*self._held)
            s = self.solver
        t0 = time.perf_counter()
        Ft, Fb = math.exp(lnFm[0]), math.exp(lnFm[1])
        if (Ft, Fb) != (s.Fm, s.Fm_bottom if s.Fm_bottom is not None else s.Fm):
            s.set_Fm(Ft, Fb)
        n0 = s.nsteps
        rec = s.advance(dt)
        out = (rec.U, rec.V, rec.Omega, rec.power)
        self.fsi_steps += s.nsteps - n0
        self.substeps += 1
        self.wall_s += time.perf_counter() - t0
        if not all(math.isfinite(v) for v in out):
            raise SolverError(f"fidelity 'fsi': non-finite means over a substep (U, V, Omega, P = {out})")
        return out

    def end_step(self) -> None:
        """The control step is over: the next ``substep`` without
        ``begin_step`` takes its own pose."""
        self._held = None

    def get_hidden(self):
        return self._require().get_state()

    def set_hidden(self, state) -> None:
        """Continue from an ``FSIState`` (at its own pose: the solver is
        rebuilt there when the pose differs)."""
        from ..physics.fsi import FlexibleFSI
        from ..physics.fsi_state import FSIState

        if not isinstance(state, FSIState):
            raise ValueError(f"the fsi model's hidden state is an FSIState, got {type(state).__name__}")
        s = self.solver
        if s is None or state.params != s.params:
            s = FlexibleFSI.from_state(state, self.steps_per_cycle, **self.options)
        else:
            s.set_state(state)
        self.solver = s
        self._held = None

    def hidden(self) -> dict:
        s = self._require()
        return {"mode": "fsi", "Fm_top": s.Fm, "Fm_bottom": s.Fm if s.Fm_bottom is None else s.Fm_bottom,
                "pose_solved": (s.params.y0, s.params.theta), "tip_deflection": float(s.tip_deflection())}

    def _require(self):
        if self.solver is None:
            raise RuntimeError("FSIPoseModel: call start() (the env's reset) first")
        return self.solver

    # -- what the env reads beside the physics (the quasi-static model's tables) ----------
    def velocity(self, h_top: float, h_bot: float, y: float, theta: float):
        return self.table.velocity(h_top, h_bot, y, theta)

    def in_window(self, y: float, theta: float) -> bool:
        return self.table.in_window(y, theta)

    def U_max(self) -> float:
        return self.table.U_max()

    def diagnostics(self) -> dict:
        return {"backend": "fsi", "steps_per_cycle": self.steps_per_cycle, "pose_bucket": self.pose_bucket,
                "hidden_state": "fsi"}

    def stats(self) -> dict:
        return {"fsi_wall_s": self.wall_s, "move_wall_s": self.move_wall_s, "start_wall_s": self.start_wall_s,
                "substeps": self.substeps, "fsi_steps": self.fsi_steps, "moves": self.moves, "starts": self.starts}


__all__ = ["FSIPoseModel", "DEFAULT_POSE_BUCKET"]
