"""The ``surrogate`` rung of the fidelity ladder: the cycle map tabulated
from a full solver (``flagenv.fidelity.surrogate``), behind the same ``cycle()``
interface as the solvers.

It answers only for swimmers the table was built for: the table's fixed
physical parameters (A*, L*, Nm, mode, domain, log_length) must match, and
the point (H*, and Fm where the table has that axis) must lie inside the
grid.  Anything else raises ``OutOfGridError``, or with ``fallback=True``
runs the source solver.  It never extrapolates.
"""
from __future__ import annotations

import time

import numpy as np

from ..physics.bem import CycleResult
from ..physics.params import SwimmerParams

PHYSICAL_KEYS = ("A", "L", "Nm", "mode", "domain", "log_length")


class SurrogateSolver:
    """Cycle averages from the shipped (or a given) surrogate table."""

    def __init__(self, params: SwimmerParams, *, Fm: float | None = None, fallback: bool = False, table=None):
        from .surrogate import OutOfGridError, load_default

        # the tables are over one height H for both rows (no V, no Ω)
        params.require_symmetric_rows("the surrogate (its tables are over symmetric H)")
        self.params = params
        self.table = table if table is not None else load_default()
        self.fallback = fallback
        fixed = self.table.fixed
        self._mismatch = None  # set when the swimmer is not the table's and fallback is allowed
        for key in PHYSICAL_KEYS:
            if key not in fixed:
                continue
            want, have = fixed[key], getattr(params, key)
            if key == "Nm" and not params.has_hairs:
                continue  # the smooth flagellum is the table's H = 0 row
            same = want == have if isinstance(want, str) else abs(float(want) - float(have)) <= 1e-12
            if not same:
                if fallback:
                    self._mismatch = f"{key}={have!r}"
                    break
                raise OutOfGridError(
                    f"the surrogate was built for {key}={want!r}, not {key}={have!r} (fixed: {fixed}); "
                    "build a table for this swimmer (scripts/build_surrogate.py) or use a solver fidelity",
                    point={key: have}, axes={a: self.table.bounds(a) for a in self.table.axes},
                )
        self.point = {"H": params.H}
        if Fm:
            self.point["Fm"] = float(Fm)
        self.counters = {"table_lookups": 0}
        # the swimmer the answer is for: the table's own (its resolution), or
        # this one where the source solver runs it instead
        self.used_params = params if self._mismatch is not None else self.table.source_params(H=params.H)

    def cycle(self, progress: bool = False) -> CycleResult:
        t0 = time.perf_counter()
        if self._mismatch is not None:  # not this table's swimmer: fall back to the source solver
            from .surrogate import source_solver

            solver = source_solver(self.params, self.table.provenance["source_fidelity"], self.point.get("Fm", 0.0))
            return solver.cycle(progress=progress)
        out = self.table.cycle(fallback=self.fallback, **self.point)
        self.counters["table_lookups"] += 1
        zeros = np.zeros_like(np.asarray(out["U_t"]))
        return CycleResult.from_phases(self.used_params, out["U_t"], zeros, zeros, out["power_t"],
                                       time.perf_counter() - t0,
                                       {**self.counters, "source": out.get("source", "table")})
