"""The swimmer's cycle map between channel walls, tabulated over
(H, y0/W, θ) for the 2-D environments.

At each grid node the table holds the per-phase rigid-body velocity
``U_t``, ``V_t`` [λ/T], ``Omega_t`` [rad/T] and dissipated power ``power_t``
[μλ²/T²] of the swimmer at fixed lateral offset y0 = (y0/W)·W and body
angle θ in a channel of width W (``ChannelBEM``, rigid hairs, free mode),
sampled at ``phases`` equally spaced phases of the beat.  It is a
``CycleSurrogate`` with three named axes (``H``, ``y0_over_W``, ``theta``)
and two more fields: multilinear interpolation between nodes, the source
reproduced to round-off at a node, and ``OutOfGridError`` outside the grid;
it never extrapolates.

**Mirror symmetry.**  Reflecting the scene in the channel's axis
(y → −y) maps the swimmer at (y0, θ) to the one at (−y0, −θ); the reflected
wave −A sin(ωt − kx) is the original half a beat later.  So at phase j the
mirrored swimmer has U and power of the original at phase j + phases/2, and
V, Ω of opposite sign.  The builder solves only the half y0 ≥ 0 (on y0 = 0,
θ ≥ 0) and fills the rest; ``test_channel_map.py`` checks the rule against
the solver.

**Builder.**  ``build_channel_map`` solves the pending nodes on a Dask
cluster (a ``LocalCluster`` by default, or a scheduler address), appends
every finished node to a JSON-lines store as it arrives, and on a rerun
reads the store and solves only what is missing, so an interrupted build
resumes.  ``scripts/build_channel_map.py`` is its command line.

Importable without gymnasium (and without dask, until a build runs).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from . import _build
from ._build import point_key
from .surrogate import DATA_DIR, CycleSurrogate, OutOfGridError

DEFAULT_MAP = DATA_DIR / "channel_map_W2.json"
MAP_FORMAT = "flagenv-channel-map/1"
STORE_FORMAT = "flagenv-channel-map-points/1"
AXES = ("H", "y0_over_W", "theta")
MAP_FIELDS = ("U_t", "V_t", "Omega_t", "power_t")
MIRROR_SIGN = {"U_t": 1.0, "V_t": -1.0, "Omega_t": -1.0, "power_t": 1.0}

# the environments' swimmer (A* = 0.05, L* = 1, Nm = 16, free mode) in W = 2 λ, at the
# default resolution of the channel solver
DEFAULT_FIXED = dict(A=0.05, L=1.0, Nm=16, mode="free", domain="channel", W=2.0, n_per_wavelength=64, phases=16)
DEFAULT_GRID = {"H": (0.0, 0.125, 5), "y0_over_W": (-0.24, 0.24, 7), "theta": (-0.3, 0.3, 7)}

SOLVER_CALLS = 0  # source solves in this process (the resume test counts them)


class ChannelMap(CycleSurrogate):
    """Per-phase U, V, Ω and power over (H, y0_over_W, theta)."""

    FIELDS = MAP_FIELDS
    FORMAT = MAP_FORMAT

    def __init__(self, axes, fixed, phases, data, provenance):
        super().__init__(axes, fixed, phases, data, provenance)
        if list(self.axes) != list(AXES):
            raise ValueError(f"a channel map has axes {list(AXES)}, not {list(self.axes)}")

    @classmethod
    def load(cls, path=None) -> "ChannelMap":
        return super().load(path if path is not None else DEFAULT_MAP)

    def cycle(self, *, fallback: bool = False, **point) -> dict:
        """Cycle averages U, V [λ/T], Omega [rad/T], power [μλ²/T²] and the
        per-phase fields at ``point`` (H, y0_over_W, theta).  Outside the
        grid: ``OutOfGridError``, or with ``fallback=True`` the source
        solver (``ChannelBEM``) at the table's resolution."""
        try:
            per = {f: self.interpolate(f, **point) for f in self.FIELDS}
        except OutOfGridError:
            if not fallback:
                raise
            return self.solve_source(**point)
        out = {f[:-2]: float(v.mean()) if v.ndim == 1 else v.mean(axis=-1) for f, v in per.items()}
        return {**out, **per, "source": "table"}

    def at(self, params) -> dict:
        """The table's answer for a ``SwimmerParams`` in a channel: its fixed
        parameters (A, L, Nm unless smooth, mode, W) must be the table's."""
        for k in ("A", "L", "Nm", "mode", "W", "domain"):
            want, have = self.fixed[k], getattr(params, k)
            if k == "Nm" and not params.has_hairs:
                continue
            same = want == have if isinstance(want, str) else abs(float(want) - float(have)) <= 1e-12
            if not same:
                raise OutOfGridError(f"the channel map was built for {k}={want!r}, not {k}={have!r}; build one "
                                     "for this swimmer (scripts/build_channel_map.py)", point={k: have},
                                     axes={a: self.bounds(a) for a in self.axes})
        return self.cycle(H=params.H, y0_over_W=params.y0 / params.W, theta=params.theta)

    @staticmethod
    def params_for(fixed: dict, **point):
        return map_params(fixed, point)

    def solve_source(self, **point) -> dict:
        r = solve_point(self.fixed, {k: float(point[k]) for k in AXES})
        return {**{f[:-2]: float(np.mean(r[f])) for f in MAP_FIELDS}, **{f: np.asarray(r[f]) for f in MAP_FIELDS},
                "source": "bem"}


def map_params(fixed: dict, point: dict):
    """``SwimmerParams`` at a map point: y0 = y0_over_W · W; H = 0 is the
    smooth flagellum (Nm = 0); the hair resolution is ``fixed["n_per_hair"]``
    or the package default for (H, Nm)."""
    from ..physics.params import SwimmerParams, default_n_per_hair

    kw = dict(fixed)
    kw["H"] = float(point["H"])
    kw["y0"] = float(point["y0_over_W"]) * float(kw["W"])
    kw["theta"] = float(point["theta"])
    if kw["H"] == 0.0:
        kw["Nm"] = 0
    if "n_per_hair" not in kw:
        kw["n_per_hair"] = default_n_per_hair(kw["H"], kw.get("Nm", 0))
    return SwimmerParams(**kw)


def solve_point(fixed: dict, point: dict) -> dict:
    """Solve one map point with ``ChannelBEM`` (rigid hairs).  A plain
    picklable function of plain data, for Dask workers."""
    global SOLVER_CALLS
    from ..physics.channel import ChannelBEM

    SOLVER_CALLS += 1
    t0 = time.perf_counter()
    r = ChannelBEM(map_params(fixed, point)).cycle()
    return {"point": {k: float(point[k]) for k in AXES}, "U_t": np.asarray(r.U_t, float).tolist(),
            "V_t": np.asarray(r.V_t, float).tolist(), "Omega_t": np.asarray(r.Omega_t, float).tolist(),
            "power_t": np.asarray(r.power_t, float).tolist(), "method": getattr(r, "method", None),
            "wall_s": time.perf_counter() - t0}


# --------------------------------------------------------------------------
# the grid and its mirror half
# --------------------------------------------------------------------------


def make_axes(grid: dict) -> dict:
    """axis -> ascending array, from (start, stop, count) or explicit values."""
    out = {}
    for k in AXES:
        g = grid[k]
        arr = np.linspace(float(g[0]), float(g[1]), int(g[2])) if isinstance(g, tuple) else np.asarray(g, float)
        out[k] = arr
    for k in ("y0_over_W", "theta"):
        if not np.allclose(out[k], -out[k][::-1], rtol=0, atol=1e-12):
            raise ValueError(f"axis {k!r} must be symmetric about 0 (the builder fills the mirror half): {out[k]}")
        out[k] = 0.5 * (out[k] - out[k][::-1])  # exactly symmetric
    return out


def _key(point: dict) -> tuple:
    return point_key(point, AXES)


def half_points(axes: dict) -> list[dict]:
    """The nodes the builder solves: y0 > 0, and on y0 = 0 the θ ≥ 0 half
    (the others are their mirrors)."""
    ny, nt = axes["y0_over_W"].size, axes["theta"].size
    pts = []
    for H in axes["H"]:
        for j in range(ny):
            for k in range(nt):
                if (j, k) >= (ny - 1 - j, nt - 1 - k):  # the lexicographically larger of the pair (or itself)
                    pts.append({"H": float(H), "y0_over_W": float(axes["y0_over_W"][j]),
                                "theta": float(axes["theta"][k])})
    return pts


def mirror(result: dict, phases: int) -> dict:
    """The per-phase fields at (−y0, −θ) from those at (y0, θ): half a beat
    later, V and Ω with opposite sign."""
    if phases % 2:
        raise ValueError("the mirror rule needs an even number of phases (the half-beat shift)")
    return {f: MIRROR_SIGN[f] * np.roll(np.asarray(result[f], float), -phases // 2) for f in MAP_FIELDS}


# --------------------------------------------------------------------------
# the point store (JSON lines) and the Dask builder
# --------------------------------------------------------------------------


def read_store(path: Path, fixed: dict) -> dict:
    """Finished points in the store: key -> result.  A store made for other
    fixed parameters is refused (it would mix two swimmers); see
    ``_build.read_store``."""
    return _build.read_store(path, fixed, STORE_FORMAT, AXES)


def solve_points(points, fixed: dict, *, client=None, store=None, progress: bool = True, desc: str = "channel map",
                 max_points: int | None = None) -> tuple[dict, dict]:
    """Solve ``points`` (dicts over AXES) with the source solver on a Dask
    client (None: a LocalCluster with one single-threaded worker per core).
    With ``store`` (a path), finished points are read from it and skipped,
    and each new one is appended as it arrives.  ``max_points`` stops after
    that many new solves (an interrupted build, for tests); the machinery is
    ``_build.solve_points``.

    Returns (key -> result, stats {"reused", "computed", "wall_s"})."""
    return _build.solve_points(points, fixed, solve_point, axes=AXES, store_format=STORE_FORMAT, client=client,
                               store=store, progress=progress, desc=desc, max_points=max_points)


def assemble(axes: dict, fixed: dict, results: dict, provenance: dict) -> ChannelMap:
    """The full table from the solved half and its mirrors."""
    phases = int(fixed["phases"])
    shape = tuple(axes[k].size for k in AXES) + (phases,)
    data = {f: np.full(shape, np.nan) for f in MAP_FIELDS}
    ny, nt = axes["y0_over_W"].size, axes["theta"].size
    for i, H in enumerate(axes["H"]):
        for j in range(ny):
            for k in range(nt):
                jm, km = ny - 1 - j, nt - 1 - k
                own = {"H": H, "y0_over_W": axes["y0_over_W"][j], "theta": axes["theta"][k]}
                mir = {"H": H, "y0_over_W": axes["y0_over_W"][jm], "theta": axes["theta"][km]}
                if _key(own) in results:
                    vals = {f: np.asarray(results[_key(own)][f], float) for f in MAP_FIELDS}
                elif _key(mir) in results:
                    vals = mirror(results[_key(mir)], phases)
                else:
                    raise ValueError(f"channel map: no result for {own} nor its mirror")
                for f in MAP_FIELDS:
                    data[f][i, j, k] = vals[f]
    return ChannelMap(axes, fixed, phases, data, provenance)


def midpoints(axes: dict, count: int, seed: int = 0) -> list[dict]:
    """``count`` held-out points at cell centres (midway in every axis) of
    randomly drawn cells."""
    rng = np.random.default_rng(seed)
    cells = [rng.integers(0, axes[k].size - 1, count) for k in AXES]
    pts, seen = [], set()
    for c in zip(*cells):
        p = {k: float(0.5 * (axes[k][i] + axes[k][i + 1])) for k, i in zip(AXES, c)}
        if _key(p) not in seen:
            seen.add(_key(p))
            pts.append(p)
    return pts


def held_out_errors(table: ChannelMap, solved: dict) -> dict:
    """Interpolation errors at solved held-out points.  U relative to
    max(|U|, 0.1 |U_smooth|) (U passes through zero near the reversal
    height), power relative; V and Ω absolute, and relative to the largest
    |V|, |Ω| in the table."""
    U_smooth = abs(float(table.data["U_t"][0].mean(axis=-1).mean())) if table.axes["H"][0] == 0 else None
    Vmax = float(np.abs(table.data["V_t"].mean(axis=-1)).max())
    Wmax = float(np.abs(table.data["Omega_t"].mean(axis=-1)).max())
    rows = []
    for r in solved.values():
        ref = {f[:-2]: float(np.mean(r[f])) for f in MAP_FIELDS}
        s = table.cycle(**r["point"])
        scale = max(abs(ref["U"]), 0.1 * U_smooth) if U_smooth else abs(ref["U"])
        rows.append({"point": r["point"], "U": ref["U"], "U_map": s["U"], "err_U": abs(s["U"] - ref["U"]) / scale,
                     "err_power": abs(s["power"] - ref["power"]) / ref["power"],
                     "abs_err_V": abs(s["V"] - ref["V"]), "abs_err_Omega": abs(s["Omega"] - ref["Omega"])})
    return {
        "points": "cell centres (midway in H, y0/W and θ) of randomly drawn cells",
        "count": len(rows),
        "max_rel_err_U": max(r["err_U"] for r in rows),
        "max_rel_err_power": max(r["err_power"] for r in rows),
        "max_abs_err_V": max(r["abs_err_V"] for r in rows),
        "max_abs_err_Omega": max(r["abs_err_Omega"] for r in rows),
        "max_abs_V_in_table": Vmax,
        "max_abs_Omega_in_table": Wmax,
        "U_error_definition": "|U_map - U_bem| / max(|U_bem|, 0.1 |U_smooth|)",
        "per_point": rows,
    }


def build_channel_map(*, grid: dict | None = None, fixed: dict | None = None, store=None, client=None,
                      progress: bool = True, held_out: int = 0, build_command: str = "",
                      max_points: int | None = None):
    """Build the map: solve the mirror half (resuming from ``store``), fill
    the rest, record provenance, and optionally solve ``held_out`` cell
    centres to measure the interpolation error.  ``client``: a Dask client,
    a scheduler address, or None for a LocalCluster (started only when a
    point is left to solve).  Returns (ChannelMap, or None when
    ``max_points`` stopped the build early; stats)."""
    import datetime as _dt

    import flagenv
    from ..physics.params import default_n_per_hair

    grid = dict(DEFAULT_GRID if grid is None else grid)
    axes = make_axes(grid)
    fixed = dict(DEFAULT_FIXED if fixed is None else fixed)
    if int(fixed["phases"]) % 2:
        raise ValueError("the channel map needs an even number of phases (mirror symmetry)")
    # one hair resolution over the table (as the H surrogate): the default of the tallest hair
    fixed.setdefault("n_per_hair", default_n_per_hair(float(axes["H"][-1]), int(fixed["Nm"])))
    pts = half_points(axes)
    results, stats = solve_points(pts, fixed, client=client, store=store, progress=progress,
                                  max_points=max_points)
    stats["half_points"] = len(pts)
    if len(results) < len(pts):
        return None, stats
    walls = [r["wall_s"] for r in results.values()]
    commit = _build.git_commit()
    provenance = {
        "source_fidelity": "bem",
        "source_solver": "flagenv.physics.channel.ChannelBEM",
        "hairs": "rigid",
        "resolution": {"n_per_wavelength": fixed["n_per_wavelength"], "n_per_hair": fixed["n_per_hair"],
                       "n_per_hair_rule": "default_n_per_hair(H_max of the grid, Nm), held fixed over the grid",
                       "phases": fixed["phases"], "walls": "ChannelBEM defaults (16 elements/λ under the "
                       "swimmer, graded; closed far field; method auto)"},
        "grid": {k: {"start": float(axes[k][0]), "stop": float(axes[k][-1]), "count": int(axes[k].size)}
                 for k in AXES},
        "units": {"H": "λ", "y0_over_W": "1 (y0 in λ = y0_over_W · W)", "theta": "rad", "U_t": "λ/T",
                  "V_t": "λ/T", "Omega_t": "rad/T", "power_t": "μλ²/T²"},
        "symmetry": "solved y0 >= 0 (theta >= 0 on y0 = 0); (y0, theta) -> (-y0, -theta) filled as half a "
                    "beat later with V, Omega negated",
        "solved_points": len(pts),
        "table_points": int(np.prod([axes[k].size for k in AXES])),
        "package_version": flagenv.__version__,
        "git_commit": commit,
        "build_command": build_command,
        "built_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "build_wall_s": round(stats["wall_s"], 1),
        "build_points": {"solved_this_run": stats["computed"], "reused_from_store": stats["reused"],
                         "note": "build_wall_s is this run's; solver_wall_s_total sums every point's solve"},
        "solver_wall_s_total": round(float(np.sum(walls)), 1),
        "median_point_wall_s": float(np.median(walls)),
        "methods": sorted({str(r.get("method")) for r in results.values()}),
        "notes": "H = 0 is the smooth flagellum (Nm = 0). Cycle averages are means over the phases. The swimmer "
                 "is held at fixed (y0, theta): the map is the quasi-static velocity field an environment "
                 "integrates.",
    }
    table = assemble(axes, fixed, results, provenance)
    if held_out:
        solved, st = solve_points(midpoints(axes, held_out), fixed, client=client, progress=progress,
                                  desc="held-out midpoints")
        table.provenance["validation"] = held_out_errors(table, solved)
        table.provenance["validation"]["wall_s"] = round(st["wall_s"], 1)
    return table, stats


_DEFAULT: ChannelMap | None = None


def load_default() -> ChannelMap:
    """The shipped map (cached per process)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = ChannelMap.load()
    return _DEFAULT


__all__ = ["ChannelMap", "OutOfGridError", "build_channel_map", "solve_points", "half_points", "mirror", "assemble",
           "load_default", "DEFAULT_MAP", "DEFAULT_GRID", "DEFAULT_FIXED"]
