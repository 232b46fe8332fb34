"""Cycle-averaged surrogate of the swimmer, tabulated from a full solver.

The table holds, on a regular grid over named axes (today only ``H`` [λ], the
mastigoneme height; an ``Fm`` axis from the FSI solver slots in as a second
axis), the per-phase swimming velocity ``U_t`` [λ/T] and dissipated power
``power_t`` [μλ²/T²] at ``phases`` equally spaced phases of the beat.  Cycle
averages are the means over phases (the trapezoid rule on a periodic
function, the same rule the solvers use), so at a grid node the surrogate
reproduces its source to round-off.  Between nodes it interpolates
multilinearly: linear interpolation never overshoots and is cheap enough
for the batched environments.  Outside the grid it raises
``OutOfGridError`` (or, when asked, falls back to the source solver); it
never extrapolates.

The shipped table (``flagenv/fidelity/data/surrogate_rigid_H.json``) is built by
``scripts/build_surrogate.py`` and records its provenance: source fidelity,
resolution, grid, package version, build time and the measured
interpolation error at every cell midpoint.

Importable without gymnasium.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DATA_DIR = Path(__file__).parent / "data"
DEFAULT_TABLE = DATA_DIR / "surrogate_rigid_H.json"
FORMAT = "flagenv-surrogate/1"
FIELDS = ("U_t", "power_t")  # [λ/T], [μλ²/T²], shape axes + (phases,)


class OutOfGridError(ValueError):
    """A point lies outside the surrogate's grid (no silent extrapolation)."""

    def __init__(self, message: str, *, point: dict, axes: dict):
        super().__init__(message)
        self.point = point
        self.axes = axes


@dataclass
class Table1D:
    """Fast scalar and batched linear interpolation of one field along a
    uniform 1-D grid (the hot path of the environments).

    ``values[i]`` is the field at ``x0 + i*dx``.  ``__call__`` takes a Python
    float; ``batch`` takes an array.  Both raise outside [x0, x_max].
    """

    name: str
    x0: float
    dx: float
    values: np.ndarray

    def __post_init__(self):
        self.values = np.asarray(self.values, dtype=float)
        self._vals = self.values.tolist()
        self._n = len(self._vals)
        self.x_max = self.x0 + self.dx * (self._n - 1)
        # slopes per cell, padded so that x == x_max interpolates in the last cell
        v = self._vals
        self._slope = [(v[i + 1] - v[i]) for i in range(self._n - 1)]
        self._slope_arr = np.asarray(self._slope)
        self._vals_arr = np.asarray(self._vals[:-1])

    def _outside(self, x):
        raise OutOfGridError(
            f"{self.name}={x!r} is outside the surrogate grid [{self.x0}, {self.x_max}]",
            point={self.name: x}, axes={self.name: (self.x0, self.x_max)},
        )

    def __call__(self, x: float) -> float:
        u = (x - self.x0) / self.dx
        if not (0.0 <= u <= self._n - 1):  # also catches NaN
            self._outside(x)
        i = int(u)
        if i == self._n - 1:
            i -= 1
        return self._vals[i] + (u - i) * self._slope[i]

    def batch(self, x: np.ndarray) -> np.ndarray:
        u = (np.asarray(x, dtype=float) - self.x0) / self.dx
        if not np.all((u >= 0.0) & (u <= self._n - 1)):
            bad = np.asarray(x)[~((u >= 0.0) & (u <= self._n - 1))]
            self._outside(float(bad.flat[0]))
        i = np.minimum(u.astype(np.int64), self._n - 2)
        return self._vals_arr[i] + (u - i) * self._slope_arr[i]


class CycleSurrogate:
    """A tabulated cycle map over named axes.

    Attributes:
        axes: dict axis name -> 1-D grid (ascending).  Axis names are
            ``SwimmerParams`` fields (``H``) or ``Fm``.
        fixed: the swimmer parameters held fixed over the table
            (A, L, Nm, mode, domain, resolution), as a dict.
        phases: number of phases per beat in ``U_t`` / ``power_t``.
        data: dict field -> array of shape (len(ax) for ax in axes) + (phases,).
        provenance: dict (source fidelity, resolution, package version, ...).

    A subclass may hold other per-phase fields or file format by setting the
    class attributes ``FIELDS`` and ``FORMAT`` (``channel_map.ChannelMap``).
    """

    FIELDS = FIELDS
    FORMAT = FORMAT

    def __init__(self, axes: dict, fixed: dict, phases: int, data: dict, provenance: dict):
        self.axes = {k: np.asarray(v, dtype=float) for k, v in axes.items()}
        for k, v in self.axes.items():
            if v.ndim != 1 or v.size < 2 or not np.all(np.diff(v) > 0):
                raise ValueError(f"surrogate axis {k!r} must be a strictly ascending 1-D grid of >= 2 points")
        self.fixed = dict(fixed)
        self.phases = int(phases)
        shape = tuple(v.size for v in self.axes.values()) + (self.phases,)
        self.data = {}
        for f in self.FIELDS:
            arr = np.asarray(data[f], dtype=float)
            if arr.shape != shape:
                raise ValueError(f"surrogate field {f!r} has shape {arr.shape}, expected {shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"surrogate field {f!r} holds non-finite values")
            self.data[f] = arr
        self.provenance = dict(provenance)

    # -- I/O -------------------------------------------------------------
    @classmethod
    def load(cls, path: str | Path | None = None) -> "CycleSurrogate":
        path = Path(path) if path is not None else DEFAULT_TABLE
        with open(path) as fh:
            d = json.load(fh)
        if d.get("format") != cls.FORMAT:
            raise ValueError(f"{path}: not a {cls.FORMAT} file (format={d.get('format')!r})")
        return cls(d["axes"], d["fixed"], d["phases"], d["fields"], d["provenance"])

    def save(self, path: str | Path) -> None:
        d = {
            "format": self.FORMAT,
            "provenance": self.provenance,
            "fixed": self.fixed,
            "phases": self.phases,
            "axes": {k: v.tolist() for k, v in self.axes.items()},
            "fields": {f: self.data[f].tolist() for f in self.FIELDS},
        }
        with open(path, "w") as fh:
            json.dump(d, fh, indent=None, separators=(",", ":"))
            fh.write("\n")

    # -- evaluation ------------------------------------------------------
    def bounds(self, axis: str) -> tuple[float, float]:
        ax = self.axes[axis]
        return float(ax[0]), float(ax[-1])

    def _check_point(self, point: dict) -> None:
        missing = set(self.axes) - set(point)
        extra = set(point) - set(self.axes)
        # an axis absent from the table is allowed only at the table's fixed value
        for k in list(extra):
            if k == "Fm" and float(point[k]) == 0.0:  # Fm = 0: rigid hairs, what a rigid table holds
                continue
            raise OutOfGridError(
                f"the surrogate has no axis {k!r} (axes: {list(self.axes)}; fixed: {self.fixed}); "
                f"{k}={point[k]!r} needs a table built over {k}",
                point=point, axes={a: self.bounds(a) for a in self.axes},
            )
        if missing:
            raise ValueError(f"surrogate point is missing axes {sorted(missing)}")
        for k, ax in self.axes.items():
            x = np.asarray(point[k], dtype=float)
            if not np.all((x >= ax[0]) & (x <= ax[-1])):
                raise OutOfGridError(
                    f"{k}={point[k]!r} is outside the surrogate grid [{ax[0]}, {ax[-1]}] "
                    f"(source {self.provenance.get('source_fidelity')}); it does not extrapolate",
                    point=point, axes={a: self.bounds(a) for a in self.axes},
                )

    def interpolate(self, field: str, **point) -> np.ndarray:
        """Multilinear interpolation of ``field`` at ``point`` (axis name ->
        scalar or array, broadcast together).  Returns shape
        broadcast(point) + (phases,)."""
        self._check_point(point)
        names = list(self.axes)
        xs = np.broadcast_arrays(*[np.asarray(point[k], dtype=float) for k in names])
        idx, frac = [], []
        for k, x in zip(names, xs):
            ax = self.axes[k]
            i = np.clip(np.searchsorted(ax, x, side="right") - 1, 0, ax.size - 2)
            idx.append(i)
            frac.append((x - ax[i]) / (ax[i + 1] - ax[i]))
        arr = self.data[field]
        out = np.zeros(xs[0].shape + (self.phases,))
        for corner in range(2 ** len(names)):
            w = np.ones(xs[0].shape)
            sel = []
            for d in range(len(names)):
                bit = (corner >> d) & 1
                w = w * (frac[d] if bit else 1.0 - frac[d])
                sel.append(idx[d] + bit)
            out += w[..., None] * arr[tuple(sel)]
        return out

    def cycle(self, *, fallback: bool = False, **point) -> dict:
        """Cycle averages U [λ/T], power [μλ²/T²] and per-phase U_t, power_t
        at one point.  Outside the grid: OutOfGridError, or with
        ``fallback=True`` the source solver at the table's resolution."""
        try:
            U_t = self.interpolate("U_t", **point)
            P_t = self.interpolate("power_t", **point)
        except OutOfGridError:
            if not fallback:
                raise
            return self.solve_source(**point)
        return {"U": float(U_t.mean()), "power": float(P_t.mean()), "U_t": U_t, "power_t": P_t, "source": "table"}

    @staticmethod
    def params_for(fixed: dict, **point):
        """``SwimmerParams`` at ``point`` over the fixed parameters: H = 0 is
        the smooth flagellum (Nm = 0), and the hair resolution, unless fixed,
        is the package default for (H, Nm) (``default_n_per_hair``)."""
        from ..physics.params import SwimmerParams, default_n_per_hair

        kw = {k: v for k, v in fixed.items()}
        kw.update({k: float(v) for k, v in point.items() if k != "Fm"})
        if kw.get("H", 0.0) == 0.0:
            kw["Nm"] = 0
        if "n_per_hair" not in kw:
            kw["n_per_hair"] = default_n_per_hair(kw.get("H", 0.0), kw.get("Nm", 0))
        return SwimmerParams(**kw)

    def source_params(self, **point):
        """The ``SwimmerParams`` the source solver uses at ``point``."""
        return self.params_for(self.fixed, **point)

    def solve_source(self, **point) -> dict:
        """Run the source solver at ``point`` (what the table was built from)."""
        Fm = float(point.get("Fm", 0.0))
        solver = source_solver(self.source_params(**point), self.provenance["source_fidelity"], Fm)
        res = solver.cycle()
        return {"U": res.U, "power": res.power, "U_t": np.asarray(res.U_t), "power_t": np.asarray(res.power_t),
                "source": "fsi" if Fm > 0 else self.provenance["source_fidelity"]}

    def projected_1d(self, field: str, weights: np.ndarray, axis: str = "H") -> Table1D:
        """``field`` contracted over phases with ``weights`` (e.g. the
        average over a fraction of a beat, see ``phase_weights``), as a fast
        1-D table along ``axis``.  Needs a 1-D table on a uniform grid."""
        if list(self.axes) != [axis]:
            raise ValueError(f"projected_1d needs a 1-D table over {axis!r}; this one has axes {list(self.axes)}")
        ax = self.axes[axis]
        dx = (ax[-1] - ax[0]) / (ax.size - 1)
        if not np.allclose(np.diff(ax), dx, rtol=1e-9, atol=1e-12):
            raise ValueError(f"projected_1d needs a uniform grid along {axis!r}")
        vals = self.data[field] @ np.asarray(weights, dtype=float)
        return Table1D(axis, float(ax[0]), float(dx), vals)


def phase_weights(n_phases: int, t0: float, dt: float) -> np.ndarray:
    """Weights w (n_phases,) such that w·f_samples is the mean of the
    trigonometric interpolant of f over [t0, t0 + dt] (times in beats [T]).

    f is sampled at t_j = j/n.  For dt a whole number of beats this is the
    plain mean of the samples (the cycle average).  The interpolant uses
    harmonics |k| < n/2, and the Nyquist harmonic as a cosine for even n.
    """
    n = int(n_phases)
    if not (dt > 0 and math.isfinite(dt) and math.isfinite(t0)):
        raise ValueError(f"phase_weights needs finite t0 and dt > 0, got t0={t0}, dt={dt}")
    if abs(dt - round(dt)) < 1e-12 and round(dt) >= 1:
        return np.full(n, 1.0 / n)
    tj = np.arange(n) / n
    w = np.full(n, 1.0 / n)
    kmax = (n - 1) // 2
    for k in range(1, kmax + 1):
        om = 2.0 * math.pi * k
        # mean over [t0, t0+dt] of cos(om (t - t_j)) = [sin(om(t0+dt-t_j)) - sin(om(t0-t_j))]/(om dt)
        w += (2.0 / n) * (np.sin(om * (t0 + dt - tj)) - np.sin(om * (t0 - tj))) / (om * dt)
    if n % 2 == 0:
        om = math.pi * n
        w += (1.0 / n) * (np.sin(om * (t0 + dt - tj)) - np.sin(om * (t0 - tj))) / (om * dt)
    return w


def load_default() -> CycleSurrogate:
    """The shipped table (cached per process)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = CycleSurrogate.load()
    return _DEFAULT


_DEFAULT: CycleSurrogate | None = None

__all__ = ["CycleSurrogate", "OutOfGridError", "Table1D", "phase_weights", "load_default", "DEFAULT_TABLE"]


def source_solver(params, source_fidelity: str, Fm: float = 0.0):
    """The full solver a table is built from: the rigid BEM, or the FSI when
    the hairs are flexible (Fm > 0).  Taken from ``flagenv.physics``
    directly, so that the surrogate sits below the rung registry
    (``solve.py``) and never imports it."""
    params.require_symmetric_rows("the surrogate's source solver (its tables are over symmetric H)")
    if Fm > 0:
        from ..physics.fsi import FlexibleFSI

        return FlexibleFSI(params, Fm=Fm)
    if source_fidelity != "bem":
        raise ValueError(f"source_fidelity={source_fidelity!r}: a surrogate table is built from 'bem' (or 'fsi' "
                         "with Fm > 0)")
    from ..physics.bem import RigidBEM

    return RigidBEM(params)
