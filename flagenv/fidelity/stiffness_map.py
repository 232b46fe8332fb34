"""The swimmer's steady (periodic) gait with flexible mastigonemes,
tabulated over (H, Fm) from the FSI solver.

At each grid node (H [λ], Fm) the table holds the per-phase swimming
velocity ``U_t`` [λ/T] and dissipated power ``power_t`` [μλ²/T²] of the
settled periodic gait: the periodic state at beat phase 0 from
``flagenv.physics.fsi_cache.settled_state`` (the fixed point of the beat map),
advanced one more beat by ``FlexibleFSI.advance(1)``, whose per-step values
(end of step k, t = (k+1)/S) are rolled onto the phases t_j = j/S, S the
steps per beat (``fixed["phases"]``).  The cycle average is the mean over
phases, which is the FSI's own cycle average.  The row H = 0 is the smooth
flagellum (no hairs, Fm has no meaning), solved once by ``RigidBEM`` at the
same S phases and copied along Fm.

**Interpolation.**  Bilinear in (H, log Fm): the gait changes over decades
of Fm (rigid below ~0.1, floppy above ~2), so the Fm axis is a geometric
grid and the interpolation weight along it is (ln Fm − ln Fm_i)/(ln Fm_{i+1}
− ln Fm_i).  At a node it reproduces the FSI to round-off; between nodes it
never overshoots; outside the grid it raises ``OutOfGridError`` (it never
extrapolates).  ``projected(weights)`` contracts the phases with
``surrogate.phase_weights`` (the mean over a fraction of a beat) and returns
a fast 2-D table (``Table2D``) for the environments' hot path, scalar and
batched.

**Builder.**  ``build_stiffness_map`` solves the pending nodes on a Dask
cluster (a ``LocalCluster`` by default, or a scheduler address), appends
every finished node to a JSON-lines store as it arrives and resumes from it
(``_build``), shows a progress bar and records the provenance (source,
resolution, grid, package version, git commit, build command, and the
settling record of every node).  ``scripts/build_stiffness_map.py`` is its
command line.

Importable without gymnasium (and without dask, until a build runs).
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numba as nb
import numpy as np

from . import _build
from .surrogate import DATA_DIR, CycleSurrogate, OutOfGridError

DEFAULT_MAP = DATA_DIR / "stiffness_map.json"
MAP_FORMAT = "flagenv-stiffness-map/1"
STORE_FORMAT = "flagenv-stiffness-map-points/1"
AXES = ("H", "Fm")
MAP_FIELDS = ("U_t", "power_t")
BUILD_COMMAND = "python scripts/build_stiffness_map.py"

# the environments' swimmer with flexible hairs: A* = 0.05, L* = 1, Nm = 16, paper mode, 64 flagellum
# elements per λ, 4 elements per hair (the package default at every H <= 1/8 with Nm = 16, and the
# resolution of the step responses, flagenv/fidelity/step_response.py); 64 FSI steps per beat
DEFAULT_FIXED = dict(A=0.05, L=1.0, Nm=16, mode="paper", domain="finite", n_per_wavelength=64, phases=64,
                     log_length=10.0, n_per_hair=4, fsi={})
# H linear [λ], Fm geometric: (start, stop, count)
DEFAULT_GRID = {"H": (0.0, 0.125, 6), "Fm": (0.01, 10.0, 13)}  # quarter decades: the 5 default stiffness levels are nodes
SWIMMER_KEYS = ("A", "L", "Nm", "mode", "domain", "n_per_wavelength", "phases", "log_length", "n_per_hair")

SOLVER_CALLS = 0  # node solves in this process (the resume test counts them)


class MissingDataError(FileNotFoundError):
    """A data file the stiffness modes need is not there (one line naming
    the file and the command that builds it)."""


def _params(fixed: dict, H: float):
    return CycleSurrogate.params_for({k: fixed[k] for k in SWIMMER_KEYS if k in fixed}, H=float(H))


class Table2D:
    """Bilinear interpolation of one phase-contracted field on a uniform
    grid in (H, ln Fm): the hot path of the environments.  ``__call__``
    takes floats (H [λ], ln Fm); ``batch`` takes arrays.  Both raise
    ``OutOfGridError`` outside the grid."""

    def __init__(self, name: str, H: np.ndarray, lnFm: np.ndarray, values: np.ndarray):
        self.name = name
        self.H0, self.dH, self.nH = float(H[0]), float(H[1] - H[0]), H.size
        self.L0, self.dL, self.nL = float(lnFm[0]), float(lnFm[1] - lnFm[0]), lnFm.size
        if not (np.allclose(np.diff(H), self.dH, rtol=1e-9, atol=1e-12)
                and np.allclose(np.diff(lnFm), self.dL, rtol=1e-9, atol=1e-12)):
            raise ValueError("Table2D needs a uniform grid in H and in ln Fm")
        self.values = np.asarray(values, dtype=float)
        self.H_max = self.H0 + self.dH * (self.nH - 1)
        self.L_max = self.L0 + self.dL * (self.nL - 1)
        self._flat = self.values.ravel()
        self._rows = self.values.tolist()

    def _outside(self, H, lnFm):
        raise OutOfGridError(
            f"(H, Fm)=({H!r}, {math.exp(lnFm) if math.isfinite(lnFm) else lnFm!r}) is outside the stiffness map "
            f"H in [{self.H0}, {self.H_max}], Fm in [{math.exp(self.L0):.6g}, {math.exp(self.L_max):.6g}]",
            point={"H": H, "Fm": math.exp(lnFm) if math.isfinite(lnFm) else lnFm},
            axes={"H": (self.H0, self.H_max), "Fm": (math.exp(self.L0), math.exp(self.L_max))})

    def __call__(self, H: float, lnFm: float) -> float:
        u = (H - self.H0) / self.dH
        v = (lnFm - self.L0) / self.dL
        if not (0.0 <= u <= self.nH - 1 + 1e-9 and -1e-9 <= v <= self.nL - 1 + 1e-9):  # also catches NaN
            self._outside(H, lnFm)
        i = min(int(u), self.nH - 2)
        j = min(max(int(v), 0), self.nL - 2)
        f, g = u - i, v - j
        r0, r1 = self._rows[i], self._rows[i + 1]
        return ((1 - f) * ((1 - g) * r0[j] + g * r0[j + 1]) + f * ((1 - g) * r1[j] + g * r1[j + 1]))

    def batch(self, H: np.ndarray, lnFm: np.ndarray) -> np.ndarray:
        u = (H - self.H0) / self.dH
        v = (lnFm - self.L0) / self.dL
        ok = (u >= 0.0) & (u <= self.nH - 1 + 1e-9) & (v >= -1e-9) & (v <= self.nL - 1 + 1e-9)
        if not ok.all():
            k = int(np.argmin(ok))
            self._outside(float(np.broadcast_to(H, ok.shape)[k]), float(np.broadcast_to(lnFm, ok.shape)[k]))
        i = np.minimum(u.astype(np.int64), self.nH - 2)
        j = np.clip(v.astype(np.int64), 0, self.nL - 2)
        f, g = u - i, v - j
        n = self.nL
        a = i * n + j
        V = self._flat
        return (1 - f) * ((1 - g) * V[a] + g * V[a + 1]) + f * ((1 - g) * V[a + n] + g * V[a + n + 1])


@nb.njit(cache=True)
def _pair_bilinear(H, L, H0, dH, nH, L0, dL, nL, fU, fP):
    """``PairTable2D.batch`` as one compiled loop (the same operations in
    the same order per point, so the same numbers as the numpy version).
    Returns (U, P, inside); ``inside`` is False if any point is off the grid
    (or NaN), and then U, P are not to be used."""
    n = L.size
    U = np.empty(n)
    P = np.empty(n)
    for k in range(n):
        u = (H[k] - H0) / dH
        v = (L[k] - L0) / dL
        if not (u >= 0.0 and u <= nH - 1 + 1e-9 and v >= -1e-9 and v <= nL - 1 + 1e-9):
            return U, P, False
        i = min(int(u), nH - 2)
        j = min(max(int(v), 0), nL - 2)
        f, g = u - i, v - j
        a = i * nL + j
        b = a + nL
        w00, w01, w10, w11 = (1 - f) * (1 - g), (1 - f) * g, f * (1 - g), f * g
        U[k] = w00 * fU[a] + w01 * fU[a + 1] + w10 * fU[b] + w11 * fU[b + 1]
        P[k] = w00 * fP[a] + w01 * fP[a + 1] + w10 * fP[b] + w11 * fP[b + 1]
    return U, P, True


class PairTable2D:
    """U and P together on the grid of ``Table2D`` (one index computation
    for both; the environments' hot path), and ``at_height(H)``: the same
    at a fixed height, as lines in ln Fm (the stiffness mode's H is fixed)."""

    def __init__(self, tU: Table2D, tP: Table2D):
        self.U, self.P = tU, tP
        self.H0, self.dH, self.nH, self.L0, self.dL, self.nL = tU.H0, tU.dH, tU.nH, tU.L0, tU.dL, tU.nL
        self._fU, self._fP = tU._flat, tP._flat
        self._rU, self._rP = tU._rows, tP._rows

    def __call__(self, H: float, lnFm: float):
        u = (H - self.H0) / self.dH
        v = (lnFm - self.L0) / self.dL
        if not (0.0 <= u <= self.nH - 1 + 1e-9 and -1e-9 <= v <= self.nL - 1 + 1e-9):  # also catches NaN
            self.U._outside(H, lnFm)
        i = min(int(u), self.nH - 2)
        j = min(max(int(v), 0), self.nL - 2)
        f, g = u - i, v - j
        a, b = self._rU[i], self._rU[i + 1]
        c, d = self._rP[i], self._rP[i + 1]
        return ((1 - f) * ((1 - g) * a[j] + g * a[j + 1]) + f * ((1 - g) * b[j] + g * b[j + 1]),
                (1 - f) * ((1 - g) * c[j] + g * c[j + 1]) + f * ((1 - g) * d[j] + g * d[j + 1]))

    def batch(self, H: np.ndarray, lnFm: np.ndarray):
        H, L = np.broadcast_arrays(np.asarray(H, float), np.asarray(lnFm, float))
        shape = H.shape
        U, P, inside = _pair_bilinear(np.ascontiguousarray(H).ravel(), np.ascontiguousarray(L).ravel(), self.H0,
                                      self.dH, self.nH, self.L0, self.dL, self.nL, self._fU, self._fP)
        if not inside:  # also catches NaN
            self.U.batch(H, L)  # raises naming the point
        return U.reshape(shape), P.reshape(shape)

    def at_height(self, H: float) -> "PairLine":
        Ls = self.L0 + self.dL * np.arange(self.nL)
        HH = np.full(self.nL, float(H))
        U, P = self.batch(HH, Ls)
        return PairLine(self.L0, self.dL, U, P, self.U, float(H))


class PairLine:
    """U and P along ln Fm at one height (linear), scalar and batched."""

    def __init__(self, L0, dL, U, P, parent: Table2D, H: float):
        self.L0, self.dL, self.n = float(L0), float(dL), len(U)
        self.U, self.P = np.asarray(U, float), np.asarray(P, float)
        self.sU, self.sP = np.diff(self.U), np.diff(self.P)
        self._U, self._P, self._sU, self._sP = self.U.tolist(), self.P.tolist(), self.sU.tolist(), self.sP.tolist()
        self._parent, self.H = parent, H

    def __call__(self, lnFm: float):
        v = (lnFm - self.L0) / self.dL
        if not (-1e-9 <= v <= self.n - 1 + 1e-9):
            self._parent._outside(self.H, lnFm)
        j = min(max(int(v), 0), self.n - 2)
        g = v - j
        return self._U[j] + g * self._sU[j], self._P[j] + g * self._sP[j]

    def batch(self, lnFm: np.ndarray):
        v = (lnFm - self.L0) / self.dL
        if not (v.min() >= -1e-9 and v.max() <= self.n - 1 + 1e-9):
            self._parent.batch(np.full(v.shape, self.H), lnFm)
        j = np.clip(v.astype(np.int64), 0, self.n - 2)
        g = v - j
        return self.U[j] + g * self.sU[j], self.P[j] + g * self.sP[j]


class StiffnessMap(CycleSurrogate):
    """Per-phase U and power of the periodic FSI gait over (H, Fm),
    interpolated bilinearly in (H, ln Fm) (module docstring)."""

    FIELDS = MAP_FIELDS
    FORMAT = MAP_FORMAT

    def __init__(self, axes, fixed, phases, data, provenance):
        super().__init__(axes, fixed, phases, data, provenance)
        if list(self.axes) != list(AXES):
            raise ValueError(f"a stiffness map has axes {list(AXES)}, not {list(self.axes)}")
        if not self.axes["Fm"][0] > 0:
            raise ValueError("a stiffness map's Fm axis must be positive (it is interpolated in ln Fm)")
        self.lnFm = np.log(self.axes["Fm"])

    @classmethod
    def load(cls, path=None) -> "StiffnessMap":
        path = Path(path) if path is not None else DEFAULT_MAP
        if not path.exists():
            raise MissingDataError(f"stiffness map {path} not found: build it with {BUILD_COMMAND} "
                                   f"(or pass stiffness_map=PATH)")
        return super().load(path)

    @staticmethod
    def params_for(fixed: dict, **point):
        return _params(fixed, point.get("H", 0.0))

    def interpolate(self, field: str, **point) -> np.ndarray:
        """Bilinear in (H, ln Fm) of ``field`` at ``point`` (H, Fm: scalars
        or arrays); shape broadcast(point) + (phases,).  An Fm within 1e-12
        (relative) of an end of the axis is that end: exp(ln 10) > 10 in
        floating point, and callers hold Fm as its logarithm."""
        if "Fm" in point:
            Fm = np.asarray(point["Fm"], float)
            F0, F1 = self.axes["Fm"][0], self.axes["Fm"][-1]
            Fm = np.where(np.abs(Fm - F1) <= 1e-12 * F1, F1, np.where(np.abs(Fm - F0) <= 1e-12 * F0, F0, Fm))
            point = {**point, "Fm": Fm if Fm.ndim else float(Fm)}
        self._check_point(point)
        H, Fm = np.broadcast_arrays(np.asarray(point["H"], float), np.asarray(point["Fm"], float))
        out = []
        for ax, x in ((self.axes["H"], H), (self.lnFm, np.log(Fm))):
            i = np.clip(np.searchsorted(ax, x, side="right") - 1, 0, ax.size - 2)
            out.append((i, (x - ax[i]) / (ax[i + 1] - ax[i])))
        (i, f), (j, g) = out
        a = self.data[field]
        f, g = f[..., None], g[..., None]
        return ((1 - f) * ((1 - g) * a[i, j] + g * a[i, j + 1]) + f * ((1 - g) * a[i + 1, j] + g * a[i + 1, j + 1]))

    def projected(self, field: str, weights: np.ndarray) -> Table2D:
        """``field`` contracted over phases with ``weights`` (see
        ``surrogate.phase_weights``), as a fast ``Table2D``."""
        return Table2D(field, self.axes["H"], self.lnFm, self.data[field] @ np.asarray(weights, float))

    def projected_pair(self, weights: np.ndarray) -> PairTable2D:
        """U and power contracted over phases with ``weights``, together."""
        return PairTable2D(self.projected("U_t", weights), self.projected("power_t", weights))

    def solve_source(self, **point) -> dict:
        r = solve_point(self.fixed, {"H": float(point["H"]), "Fm": float(point["Fm"])})
        return {"U": float(np.mean(r["U_t"])), "power": float(np.mean(r["power_t"])),
                "U_t": np.asarray(r["U_t"]), "power_t": np.asarray(r["power_t"]), "source": r["source"]}


def solve_point(fixed: dict, point: dict) -> dict:
    """One node: the settled periodic FSI gait at (H, Fm), per phase (module
    docstring); H = 0 is the smooth flagellum by ``RigidBEM``.  A plain
    picklable function of plain data, for Dask workers."""
    global SOLVER_CALLS
    SOLVER_CALLS += 1
    t0 = time.perf_counter()
    H, Fm = float(point["H"]), float(point["Fm"])
    S = int(fixed["phases"])
    params = _params(fixed, H)
    if H == 0.0:
        from ..physics.bem import RigidBEM

        r = RigidBEM(params).cycle()
        U_t, P_t, settle, source = np.asarray(r.U_t, float), np.asarray(r.power_t, float), {}, "bem"
    else:
        from ..physics.fsi import FlexibleFSI
        from ..physics.fsi_cache import settled_state

        opts = dict(fixed.get("fsi") or {})
        st, settle = settled_state(params, Fm, S, **opts)
        fsi = FlexibleFSI(params, Fm, S, **opts)
        fsi.set_state(st)
        rec = fsi.advance(1.0)
        if rec.U_t.shape != (S,):
            raise ValueError(f"stiffness map node {point}: one beat gave {rec.U_t.shape[0]} steps, not {S}")
        # step k ends at t = (k+1)/S: roll onto the phases t_j = j/S
        U_t, P_t, source = np.roll(rec.U_t, 1), np.roll(rec.power_t, 1), "fsi"
        settle = {k: float(v) for k, v in settle.items()}
        settle["U_next_beat"] = float(rec.U)
    return {"point": {"H": H, "Fm": Fm}, "U_t": U_t.tolist(), "power_t": P_t.tolist(), "source": source,
            "settle": settle, "wall_s": time.perf_counter() - t0}


def make_axes(grid: dict) -> dict:
    """axis -> ascending array: H from (start, stop, count) linearly, Fm
    from (start, stop, count) geometrically, or explicit values."""
    out = {}
    for k in AXES:
        g = grid[k]
        if isinstance(g, tuple):
            a, b, n = float(g[0]), float(g[1]), int(g[2])
            out[k] = np.linspace(a, b, n) if k == "H" else np.geomspace(a, b, n)
        else:
            out[k] = np.asarray(g, float)
    if not out["Fm"][0] > 0:
        raise ValueError(f"grid Fm must be positive (a geometric axis), got {out['Fm']}")
    if not out["H"][0] >= 0:
        raise ValueError(f"grid H must be >= 0, got {out['H']}")
    return out


def node_points(axes: dict) -> list[dict]:
    """The nodes the builder solves: every (H > 0, Fm), and one smooth
    flagellum (H = 0, Fm = 0) when the grid has H = 0."""
    pts = [{"H": float(H), "Fm": float(F)} for H in axes["H"] if H > 0 for F in axes["Fm"]]
    if axes["H"][0] == 0.0:
        pts.insert(0, {"H": 0.0, "Fm": 0.0})
    return pts


def _key(point: dict) -> tuple:
    return _build.point_key(point, AXES)


def solve_points(points, fixed: dict, *, client=None, store=None, progress: bool = True, desc: str = "stiffness map",
                 max_points: int | None = None) -> tuple[dict, dict]:
    """``_build.solve_points`` with this module's solver and store format."""
    return _build.solve_points(points, fixed, solve_point, axes=AXES, store_format=STORE_FORMAT, client=client,
                               store=store, progress=progress, desc=desc, max_points=max_points)


def assemble(axes: dict, fixed: dict, results: dict, provenance: dict) -> StiffnessMap:
    phases = int(fixed["phases"])
    shape = (axes["H"].size, axes["Fm"].size, phases)
    data = {f: np.full(shape, np.nan) for f in MAP_FIELDS}
    for i, H in enumerate(axes["H"]):
        for j, F in enumerate(axes["Fm"]):
            k = _key({"H": 0.0, "Fm": 0.0}) if H == 0.0 else _key({"H": H, "Fm": F})
            if k not in results:
                raise ValueError(f"stiffness map: no result for H={H}, Fm={F}")
            for f in MAP_FIELDS:
                data[f][i, j] = results[k][f]
    return StiffnessMap(axes, fixed, phases, data, provenance)


def held_out_errors(table: StiffnessMap, solved: dict) -> dict:
    """Interpolation error at solved cell centres (midway in H and ln Fm):
    U relative to max(|U|, 0.1 |U_smooth|) (U passes through zero), power
    relative."""
    U0 = abs(float(table.data["U_t"][0, 0].mean())) if table.axes["H"][0] == 0 else 0.0
    rows = []
    for r in solved.values():
        U, P = float(np.mean(r["U_t"])), float(np.mean(r["power_t"]))
        s = table.cycle(**r["point"])
        scale = max(abs(U), 0.1 * U0) if U0 else abs(U)
        rows.append({"point": r["point"], "U": U, "U_map": s["U"], "err_U": abs(s["U"] - U) / scale,
                     "err_power": abs(s["power"] - P) / P})
    return {"points": "cell centres (midway in H and ln Fm)", "count": len(rows),
            "max_rel_err_U": max(r["err_U"] for r in rows), "max_rel_err_power": max(r["err_power"] for r in rows),
            "U_error_definition": "|U_map - U_fsi| / max(|U_fsi|, 0.1 |U_smooth|)", "per_point": rows}


def build_stiffness_map(*, grid: dict | None = None, fixed: dict | None = None, store=None, client=None,
                        progress: bool = True, held_out: int = 0, build_command: str = "",
                        max_points: int | None = None):
    """Build the map (resuming from ``store``), with provenance; optionally
    solve ``held_out`` cell centres to measure the interpolation error.
    ``client``: a Dask client, a scheduler address, or None for a
    LocalCluster (started only when a point is left to solve).  Returns
    (StiffnessMap, or None when ``max_points`` stopped the build early;
    stats)."""
    import datetime as _dt

    import flagenv

    commit, clean = _build.git_commit(), _build.package_tree_clean()  # before the solves
    axes = make_axes(dict(DEFAULT_GRID if grid is None else grid))
    fixed = dict(DEFAULT_FIXED if fixed is None else fixed)
    fixed.setdefault("fsi", {})
    pts = node_points(axes)
    results, stats = solve_points(pts, fixed, client=client, store=store, progress=progress, max_points=max_points)
    stats["nodes"] = len(pts)
    if len(results) < len(pts):
        return None, stats
    walls = [r["wall_s"] for r in results.values()]
    settle = {f"{r['point']['H']:g},{r['point']['Fm']:g}": r["settle"] for r in results.values() if r["settle"]}
    provenance = {
        "source_fidelity": "fsi",
        "source_solver": "flagenv.physics.fsi.FlexibleFSI (settled periodic state, fsi_cache.settled_state, "
                         "then one beat by advance(1)); H = 0: flagenv.physics.bem.RigidBEM",
        "hairs": "flexible (Fm axis); H = 0 smooth",
        "resolution": {k: fixed[k] for k in ("n_per_wavelength", "n_per_hair", "phases") if k in fixed}
        | {"steps_per_cycle": fixed["phases"], "fsi_options": fixed["fsi"]},
        "grid": {"H": {"start": float(axes["H"][0]), "stop": float(axes["H"][-1]), "count": int(axes["H"].size),
                       "spacing": "linear"},
                 "Fm": {"start": float(axes["Fm"][0]), "stop": float(axes["Fm"][-1]),
                        "count": int(axes["Fm"].size), "spacing": "geometric"}},
        "interpolation": "bilinear in (H, ln Fm); refuses outside the grid",
        "units": {"H": "λ", "Fm": "1", "U_t": "λ/T", "power_t": "μλ²/T²"},
        "phase_alignment": "FSI step k ends at t = (k+1)/S and is stored at phase (k+1) mod S",
        "solved_points": len(pts),
        "package_version": flagenv.__version__,
        "git_commit": commit,
        "package_tree_clean": clean,
        "build_command": build_command,
        "built_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "build_wall_s": round(stats["wall_s"], 1),
        "build_points": {"solved_this_run": stats["computed"], "reused_from_store": stats["reused"]},
        "solver_wall_s_total": round(float(np.sum(walls)), 1),
        "median_point_wall_s": float(np.median(walls)),
        "settle": settle,
        "notes": "Each node is the periodic gait at fixed (H, Fm): the quasi-static map. The hairs' transient "
                 "after a switch is not in it (flagenv/fidelity/transient.py).",
    }
    table = assemble(axes, fixed, results, provenance)
    if held_out:
        rng = np.random.default_rng(0)
        Hs = axes["H"][axes["H"] > 0]
        pts_h = []
        for _ in range(held_out):
            i = int(rng.integers(0, Hs.size - 1)) if Hs.size > 1 else 0
            j = int(rng.integers(0, axes["Fm"].size - 1))
            H = 0.5 * (Hs[i] + Hs[min(i + 1, Hs.size - 1)])
            pts_h.append({"H": float(H), "Fm": float(math.sqrt(axes["Fm"][j] * axes["Fm"][j + 1]))})
        solved, st = solve_points(pts_h, fixed, client=client, progress=progress, desc="held-out midpoints")
        table.provenance["validation"] = held_out_errors(table, solved) | {"wall_s": round(st["wall_s"], 1)}
    return table, stats


_DEFAULT: dict = {}


def load_default(path=None) -> StiffnessMap:
    """The shipped map, or the one at ``path`` (cached per process)."""
    key = str(Path(path) if path is not None else DEFAULT_MAP)
    if key not in _DEFAULT:
        _DEFAULT[key] = StiffnessMap.load(key)
    return _DEFAULT[key]


__all__ = ["StiffnessMap", "Table2D", "MissingDataError", "OutOfGridError", "build_stiffness_map", "solve_point",
           "node_points", "make_axes", "assemble", "load_default", "DEFAULT_MAP", "DEFAULT_GRID", "DEFAULT_FIXED"]
