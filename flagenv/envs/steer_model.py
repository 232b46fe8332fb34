"""Body-frame velocities of the two-row swimmer for the 2-D environments.

A model answers ``velocity(h_top, h_bottom, y, theta) -> (U, V, Omega, P)``:
the cycle-averaged body-frame rigid-body velocity U, V [λ/T], Ω [rad/T]
and dissipated power P [μλ²/T²] of the swimmer with rows of heights h_top,
h_bottom [λ] whose centre sits at lateral position y [λ] (0 on the
channel's axis, walls at ±W/2) with body angle θ [rad] (the body's x axis,
along which the wave runs, against the channel's x axis).

**Folding θ.**  Rotating the whole scene by π about the channel's axis maps
the channel onto itself and the swimmer at (y, θ) onto the one at
(−y, θ − π); body-frame velocities are unchanged.  So every heading is
looked up at the folded pose (y', θ') with cos θ' ≥ 0, θ' ∈ [−π/2, π/2].

**The channel map** (``walls="map"``).  The shipped two-row map
(``channel_map_rows_W2.json``, ChannelBEM, layout ``rows_eta``) covers
every pose: θ' ∈ [−π/2, π/2] and the reduced offset η = y'/y_max(θ') ∈
[−1, 1], y_max = W/2 − (L/2)|sin θ'| − r_c|cos θ'| − gap (``channel_map.
y_max``).  Closer to contact than the map's ``gap`` (0.05 λ) — and, for an
env with H_max below the map's, in the band its thinner body adds — η is
clamped to ±1: the velocities there are those at the gap.
A map of the ``rows`` layout (a window in (y0/W, θ), e.g. |y0/W| ≤ 0.24,
|θ| ≤ 0.3) can be passed as ``map_path``: inside its window it is used,
outside the free-space table (``free_rows.json``, RigidBEM: V = 0 by the
fore-aft symmetry of the cycle mean); ``window_jump`` measures the jump at
the window's edge (for W = 2 it is as large as the turning rate itself:
walls at 1 λ from a 1 λ swimmer are not far in 2-D Stokes flow, which is why
the shipped map covers the whole channel).
``walls="free"`` uses the free-space table everywhere (any W; the walls are
then hard stops only).

**Frame and far field.**  Every (U, V) here is in the body frame (the
package's one frame, ``physics.bem.VELOCITY_FRAME``): U along the body's
axis, V toward the upper row; the maps say so in their provenance and are
refused on load otherwise.  The channel solves use the ``closed`` far field
(no net flux through the channel): the envs' channel is closed at both ends
(x = 0 and ℓ are walls), so no fluid can pass a cross-section on average.
An open channel between reservoirs gives a different answer for a swimmer
that pumps (for one row of hairs at y₀ = 0.3, θ = 0.4 in W = 2: U = 0.0125
λ/T closed, 0.0154 open over 8 λ, both body frame: ``flagenv velocity
--domain channel --mode free --Nm 16 --H-top 0.125 --H-bottom 0 --W 2 --y0
0.3 --theta 0.4 [--channel-length 8]``).

Models:
- ``SurrogateModel``: the tables, multilinear, vectorisable numpy
  (``velocity_batch``); outside the tables' row range: OutOfGridError.
- ``BEMModel``: per-call solves (ChannelBEM in the map's window, else
  RigidBEM; with ``walls="free"`` RigidBEM always), cached by bins: rows to
  the nearest ``dH`` [λ], y' to ``dy`` [λ], θ' to ``dtheta`` [rad]; the
  solve is at the bin's centre (nearest-bin, no interpolation), so the
  error is that of moving the pose by at most half a bin
  (scripts/bench_env_2d.py measures it against the unbinned solve).
"""
from __future__ import annotations

import math

import numpy as np

from ..fidelity import channel_map as CM
from ..fidelity.surrogate import OutOfGridError

WALL_MODELS = ("map", "free")
FIELDS4 = ("U_t", "V_t", "Omega_t", "power_t")


def fold(y, theta):
    """(y', θ') with cos θ' ≥ 0: the pose rotated by π when it points
    backwards (scalars or arrays).  θ' ∈ [−π/2, π/2]."""
    th = np.mod(np.asarray(theta, float) + math.pi, 2 * math.pi) - math.pi  # (−π, π]
    back = np.cos(th) < 0
    th = np.where(back, np.where(th > 0, th - math.pi, th + math.pi), th)
    return np.where(back, -np.asarray(y, float), y), th


def _fold1(y: float, theta: float):
    th = math.remainder(theta, 2 * math.pi)
    if math.cos(th) < 0:
        return -y, (th - math.pi if th > 0 else th + math.pi)
    return y, th


class _Uniform:
    """A uniform axis: fractional index of a value (refusing outside)."""

    def __init__(self, name, values):
        v = np.asarray(values, float)
        d = np.diff(v)
        if not np.allclose(d, d[0], rtol=1e-9, atol=1e-12):
            raise ValueError(f"axis {name!r} is not uniform: {v}")
        self.name, self.lo, self.hi, self.d, self.n = name, float(v[0]), float(v[-1]), float(d[0]), v.size

    def inside(self, x) -> bool:
        return self.lo - 1e-12 <= x <= self.hi + 1e-12


class _RigidRows:
    """The ``models.SwimmerModel`` interface of a two-row model of rigid
    hairs: ``substep`` is ``velocity`` at the rows and the pose (cycle means:
    the phase interval does not change them), no hidden state."""

    rows = 2
    flexible = False

    def start(self, H, lnFm, pose) -> None:
        """Rigid hairs: nothing to settle."""

    def substep(self, H, lnFm, pose, key, dt):
        """(U [λ/T], V [λ/T], Ω [rad/T], P [μλ²/T²]), body frame, at rows
        ``H`` = (upper, lower) [λ] and ``pose`` = (y [λ], θ [rad])."""
        return self.velocity(H[0], H[1], pose[0], pose[1])[:4]

    def get_hidden(self):
        return None

    def set_hidden(self, state) -> None:
        if state is not None:
            raise ValueError(f"a model of rigid hairs ({self.fidelity}) has no hidden state to set")

    def hidden(self) -> dict:
        return {}


class SurrogateModel(_RigidRows):
    """The tabulated velocities (see the module docstring)."""

    fidelity = "surrogate"

    def __init__(self, *, walls: str = "map", channel_width: float = 2.0, map_path=None, free_path=None):
        if walls not in WALL_MODELS:
            raise ValueError(f"walls={walls!r} is not one of {WALL_MODELS}")
        self.walls = walls
        self.W = float(channel_width)
        self.free = CM.load_free_rows(free_path)
        self.fixed = dict(self.free.fixed)
        self._F = np.stack([self.free.data[f].mean(axis=-1) for f in FIELDS4], axis=-1)  # (nT, nB, 4)
        self._fax = [_Uniform(k, self.free.axes[k]) for k in CM.FREE_ROWS_AXES]
        self._Fl = self._F.tolist()
        self.map = None
        self.full = False
        if walls == "map":
            self.map = CM.load_rows(map_path)
            for k in ("A", "L", "Nm", "mode"):
                if self.map.fixed[k] != self.free.fixed[k]:
                    raise ValueError(f"the channel map ({k}={self.map.fixed[k]!r}) and the free-space table "
                                     f"({k}={self.free.fixed[k]!r}) are of different swimmers")
            if abs(float(self.map.fixed["W"]) - self.W) > 1e-12:
                raise ValueError(f"channel_width={self.W!r}: the channel map was built for W={self.map.fixed['W']} "
                                 "(build one with scripts/build_channel_map.py --rows --W ..., or pass walls='free')")
            self._C = np.stack([self.map.data[f].mean(axis=-1) for f in FIELDS4], axis=-1)  # (nT, nB, ny, nθ, 4)
            self._cax = [_Uniform(k, self.map.axes[k]) for k in self.map.layout.axes]
            self._Cl = self._C.tolist()
            self.full = self.map.layout.name == "rows_eta"
            if self.full:
                fx = self.map.fixed
                self.y_win = float("inf")
                self.th_win = float("inf")
                self._hw = 0.5 * float(fx["W"])  # [λ]
                self._hl = 0.5 * float(fx["L"])  # [λ]
                self._rc = float(fx["contact_radius"])  # [λ]
                self._gap = float(fx["gap"])  # [λ]
                if abs(self._cax[3].hi - 0.5 * math.pi) > 1e-9:
                    raise ValueError("a rows_eta map must span theta in [-pi/2, pi/2]")
            else:
                self.y_win = self._cax[2].hi * self.W  # [λ] window half-width in y'
                self.th_win = self._cax[3].hi  # [rad]
        self.H_range = (self._fax[0].lo, self._fax[0].hi)

    # -- scalar (the single env's hot path: plain Python on nested lists) -------
    def velocity(self, h_top: float, h_bot: float, y: float, theta: float):
        """(U [λ/T], V [λ/T], Ω [rad/T], P [μλ²/T²], in_window)."""
        yf, tf = _fold1(y, theta)
        fa = self._fax
        a, b = fa[0], fa[1]
        if not (a.lo - 1e-12 <= h_top <= a.hi + 1e-12 and b.lo - 1e-12 <= h_bot <= b.hi + 1e-12):
            raise OutOfGridError(f"rows (H_top={h_top!r}, H_bottom={h_bot!r}) outside the tables' "
                                 f"[{a.lo}, {a.hi}] λ", point={"H_top": h_top, "H_bottom": h_bot},
                                 axes={"H_top": (a.lo, a.hi), "H_bottom": (b.lo, b.hi)})
        if self.map is not None and -self.y_win <= yf <= self.y_win and -self.th_win <= tf <= self.th_win:
            c = self._cax
            if self.full:
                ym = self._hw - self._hl * abs(math.sin(tf)) - self._rc * math.cos(tf) - self._gap
                e = yf / ym
                e = 1.0 if e > 1.0 else (-1.0 if e < -1.0 else e)
            else:
                e = yf / self.W
            return (*_q4(self._Cl, (h_top - c[0].lo) / c[0].d, (h_bot - c[1].lo) / c[1].d,
                         (e - c[2].lo) / c[2].d, (tf - c[3].lo) / c[3].d, c[0].n, c[1].n, c[2].n, c[3].n),
                    True)
        return (*_q2(self._Fl, (h_top - a.lo) / a.d, (h_bot - b.lo) / b.d, a.n, b.n), False)

    # -- batched (the vector env) ---------------------------------------------
    def velocity_batch(self, h_top, h_bot, y, theta):
        """Arrays (U, V, Ω, P, in_window) for arrays of poses and rows."""
        h_top = np.asarray(h_top, float)
        h_bot = np.asarray(h_bot, float)
        yf, tf = fold(y, theta)
        fa = self._fax
        if np.any((h_top < fa[0].lo - 1e-12) | (h_top > fa[0].hi + 1e-12) | (h_bot < fa[1].lo - 1e-12)
                  | (h_bot > fa[1].hi + 1e-12)):
            raise OutOfGridError("rows outside the tables' range", point={}, axes={})
        out = _multilinear(self._F, fa, (h_top, h_bot))
        if self.map is None:
            return out[..., 0], out[..., 1], out[..., 2], out[..., 3], np.zeros(h_top.shape, bool)
        if self.full:
            ym = self._hw - self._hl * np.abs(np.sin(tf)) - self._rc * np.cos(tf) - self._gap
            e = np.clip(yf / ym, -1.0, 1.0)
            out = _multilinear(self._C, self._cax, (h_top, h_bot, e, tf))
            return out[..., 0], out[..., 1], out[..., 2], out[..., 3], np.ones(out.shape[:-1], bool)
        win = (np.abs(yf) <= self.y_win) & (np.abs(tf) <= self.th_win)
        if np.any(win):
            yw = np.clip(yf / self.W, -self._cax[2].hi, self._cax[2].hi)
            tw = np.clip(tf, -self.th_win, self.th_win)
            cm = _multilinear(self._C, self._cax, (h_top, h_bot, yw, tw))
            out = np.where(win[..., None], cm, out)
        return out[..., 0], out[..., 1], out[..., 2], out[..., 3], win

    def U_max(self) -> float:
        """Largest |U| [λ/T] over the row states in free space."""
        return float(np.abs(self._F[..., 0]).max())

    def in_window(self, y: float, theta: float) -> bool:
        """Whether the channel map answers at this pose (else free space)."""
        if self.map is None:
            return False
        yf, tf = _fold1(y, theta)
        return -self.y_win <= yf <= self.y_win and -self.th_win <= tf <= self.th_win

    def diagnostics(self) -> dict:
        return {"backend": "surrogate", "walls": self.walls, "map": None if self.map is None else
                self.map.layout.name}

    def stats(self) -> dict:
        return {}

    def window_jump(self) -> dict:
        """The jump of (U, V, Ω) at the channel map's window edge: the map
        there minus the free-space table, over the window's boundary nodes."""
        if self.map is None or self.full:
            return {}
        C = self._C
        ht, hb = np.meshgrid(self.map.axes["H_top"], self.map.axes["H_bottom"], indexing="ij")
        F = _multilinear(self._F, self._fax, (ht, hb))  # the free-space table at the map's row nodes
        edge = np.zeros(C.shape[:4], bool)
        edge[:, :, [0, -1], :] = True
        edge[:, :, :, [0, -1]] = True
        d = C - F[:, :, None, None, :]
        return {k: float(np.abs(d[..., i][edge]).max()) for i, k in enumerate(("U", "V", "Omega"))}


def _q2(T, u0, u1, n0, n1):
    """Bilinear interpolation of the nested list ``T[i][j] = (4 fields)`` at
    fractional indices (u0, u1) (inside the grid)."""
    i0 = int(u0)
    i0 = n0 - 2 if i0 > n0 - 2 else (0 if i0 < 0 else i0)
    i1 = int(u1)
    i1 = n1 - 2 if i1 > n1 - 2 else (0 if i1 < 0 else i1)
    f0, f1 = u0 - i0, u1 - i1
    g0, g1 = 1.0 - f0, 1.0 - f1
    A, B = T[i0], T[i0 + 1]
    p, q, r, s = A[i1], A[i1 + 1], B[i1], B[i1 + 1]
    w0, w1, w2, w3 = g0 * g1, g0 * f1, f0 * g1, f0 * f1
    return tuple(w0 * p[k] + w1 * q[k] + w2 * r[k] + w3 * s[k] for k in range(4))


def _q4(T, u0, u1, u2, u3, n0, n1, n2, n3):
    """Quadrilinear interpolation of the nested list ``T[i][j][k][l] = (4
    fields)`` at fractional indices (inside the grid)."""
    i0 = int(u0)
    i0 = n0 - 2 if i0 > n0 - 2 else (0 if i0 < 0 else i0)
    i1 = int(u1)
    i1 = n1 - 2 if i1 > n1 - 2 else (0 if i1 < 0 else i1)
    i2 = int(u2)
    i2 = n2 - 2 if i2 > n2 - 2 else (0 if i2 < 0 else i2)
    i3 = int(u3)
    i3 = n3 - 2 if i3 > n3 - 2 else (0 if i3 < 0 else i3)
    f0, f1, f2, f3 = u0 - i0, u1 - i1, u2 - i2, u3 - i3
    g0, g1, g2, g3 = 1.0 - f0, 1.0 - f1, 1.0 - f2, 1.0 - f3
    a0 = a1 = a2 = a3 = 0.0
    for A, wa in ((T[i0], g0), (T[i0 + 1], f0)):
        for B, wb in ((A[i1], wa * g1), (A[i1 + 1], wa * f1)):
            for D, wc in ((B[i2], wb * g2), (B[i2 + 1], wb * f2)):
                v = D[i3]
                w = wc * g3
                a0 += w * v[0]
                a1 += w * v[1]
                a2 += w * v[2]
                a3 += w * v[3]
                v = D[i3 + 1]
                w = wc * f3
                a0 += w * v[0]
                a1 += w * v[1]
                a2 += w * v[2]
                a3 += w * v[3]
    return a0, a1, a2, a3


def _multilinear(table, axes, xs):
    """Multilinear interpolation of ``table`` (axes..., fields) on uniform
    ``axes`` at arrays ``xs`` (broadcast together); returns (..., fields).
    One gather of the 2^d corners from the flattened table, one weighted sum."""
    xs = np.broadcast_arrays(*[np.asarray(x, float) for x in xs])
    shape = xs[0].shape
    nd = len(axes)
    nf = table.shape[-1]
    flat = _field_major(table)  # (fields, nodes), contiguous
    strides = np.cumprod([1] + [a.n for a in axes[::-1]][:-1])[::-1]  # in nodes
    base = np.zeros(xs[0].size, np.int64)
    fr = []
    for a, x, st in zip(axes, xs, strides):
        u = (x.reshape(-1) - a.lo) / a.d
        i = np.clip(u.astype(np.int64), 0, a.n - 2)
        base += i * st
        fr.append(u - i)
    bits = (np.arange(2 ** nd)[:, None] >> np.arange(nd)[None, :]) & 1  # (corners, d)
    offs = bits @ strides
    w = np.ones((xs[0].size, 2 ** nd))
    for d in range(nd):
        f = fr[d][:, None]
        w *= np.where(bits[None, :, d] == 1, f, 1.0 - f)
    idx = base[:, None] + offs[None, :]  # (n, corners)
    out = np.empty((xs[0].size, nf))
    for k in range(nf):  # np.take of one field is ~25x faster than a 2-D fancy gather
        out[:, k] = (w * np.take(flat[k], idx)).sum(axis=1)
    return out.reshape(shape + (nf,))


_FIELD_MAJOR: dict = {}


def _field_major(table):
    """``table`` (..., fields) as a contiguous (fields, nodes) array (cached per table)."""
    key = id(table)
    hit = _FIELD_MAJOR.get(key)
    if hit is None or hit[0] is not table:
        hit = (table, np.ascontiguousarray(table.reshape(-1, table.shape[-1]).T))
        _FIELD_MAJOR[key] = hit
    return hit[1]


class BEMModel(_RigidRows):
    """Per-call boundary-element solves, cached by bins (module docstring).

    ``dH`` [λ], ``dy`` [λ], ``dtheta`` [rad]: the bin sizes.  ``fixed``:
    the swimmer and mesh (default: the channel map's, so that the two
    fidelities solve the same swimmer)."""

    fidelity = "bem"

    def __init__(self, *, walls: str = "map", channel_width: float = 2.0, dH: float = 0.125 / 8, dy: float = 0.05,
                 dtheta: float = 0.05, map_path=None, free_path=None, fixed: dict | None = None):
        if walls not in WALL_MODELS:
            raise ValueError(f"walls={walls!r} is not one of {WALL_MODELS}")
        for name, v in (("bem_dH", dH), ("bem_dy", dy), ("bem_dtheta", dtheta)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r} must be a number > 0")
        self.walls = walls
        self.W = float(channel_width)
        self.dH, self.dy, self.dtheta = float(dH), float(dy), float(dtheta)
        # the window and the swimmer come from the surrogate's tables (which the bem rung reproduces at nodes)
        self._window = SurrogateModel(walls=walls, channel_width=channel_width, map_path=map_path,
                                      free_path=free_path)
        base = dict(self._window.map.fixed if self._window.map is not None else self._window.free.fixed)
        base.pop("contact_radius", None)
        base.pop("gap", None)
        self.fixed = dict(base if fixed is None else fixed)
        self.free_fixed = {k: v for k, v in self.fixed.items() if k not in ("W", "domain")}
        self.free_fixed["domain"] = "finite"
        self.fixed["W"] = self.W
        self.cache: dict = {}
        self.solves = 0
        self.hits = 0
        self.solve_wall_s = 0.0
        self.H_range = self._window.H_range

    def key(self, h_top, h_bot, y, theta):
        yf, tf = _fold1(y, theta)
        win = (self._window.map is not None and abs(yf) <= self._window.y_win and abs(tf) <= self._window.th_win)
        kt, kb = round(h_top / self.dH), round(h_bot / self.dH)
        if not win:
            return (kt, kb)
        return (kt, kb, round(yf / self.dy), round(tf / self.dtheta))

    def bin_pose(self, k) -> tuple:
        """(y' [λ], θ' [rad]) the bin ``k`` is solved at: its centre, held
        ``gap`` off contact as the map is."""
        tf = k[3] * self.dtheta
        yf = k[2] * self.dy
        m = self._window.map
        if m is not None and m.layout.name == "rows_eta":
            ym = float(CM.y_max({**m.fixed, "W": self.W}, tf))
            yf = max(-ym, min(ym, yf))
        return yf, tf

    def velocity(self, h_top: float, h_bot: float, y: float, theta: float):
        import time

        lo, hi = self.H_range
        if not (lo - 1e-12 <= h_top <= hi + 1e-12 and lo - 1e-12 <= h_bot <= hi + 1e-12):
            raise OutOfGridError(f"rows (H_top={h_top!r}, H_bottom={h_bot!r}) outside [{lo}, {hi}] λ",
                                 point={"H_top": h_top, "H_bottom": h_bot}, axes={})
        k = self.key(h_top, h_bot, y, theta)
        hit = self.cache.get(k)
        if hit is not None:
            self.hits += 1
            return hit
        t0 = time.perf_counter()
        point = {"H_top": k[0] * self.dH, "H_bottom": k[1] * self.dH}
        if len(k) == 4:
            yf, tf = self.bin_pose(k)
            point.update(y0_over_W=yf / self.W, theta=tf)
            r = CM.solve_point(self.fixed, point)
        else:
            r = CM.solve_point(self.free_fixed, point)
        out = (float(np.mean(r["U_t"])), float(np.mean(r["V_t"])), float(np.mean(r["Omega_t"])),
               float(np.mean(r["power_t"])), len(k) == 4)
        self.solve_wall_s += time.perf_counter() - t0
        self.solves += 1
        self.cache[k] = out
        return out

    def U_max(self) -> float:
        """Largest |U| [λ/T] over the row states in free space (the tables')."""
        return self._window.U_max()

    def in_window(self, y: float, theta: float) -> bool:
        """Whether the channel solve answers at this pose (else the free-space one)."""
        return self._window.in_window(y, theta)

    def diagnostics(self) -> dict:
        return {"backend": "bem", "walls": self.walls, "bins": {"dH": self.dH, "dy": self.dy, "dtheta": self.dtheta}}

    def stats(self) -> dict:
        return {"solves": self.solves, "cache_hits": self.hits, "cache_size": len(self.cache),
                "solve_wall_s": self.solve_wall_s, "bins": {"dH": self.dH, "dy": self.dy, "dtheta": self.dtheta}}


__all__ = ["SurrogateModel", "BEMModel", "fold", "WALL_MODELS"]
