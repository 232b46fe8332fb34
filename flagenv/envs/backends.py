"""The one solver interface the environments use.

A backend answers one question: with the hair state held at H [λ] over the
phase interval [t0, t0 + dt] of the beat (t in beat periods T), what are the
mean swimming velocity U [λ/T] and the mean dissipated power P [μλ²/T²]?

    U, P = backend.rates(H, t0_phase, dt)

With rigid hairs and a steady gait the swimmer's shape repeats every beat, so
each backend needs only the per-phase velocity U_t and power P_t over one
beat at each hair state; the mean over a fraction of a beat is the mean of
their trigonometric interpolant (``flagenv.fidelity.surrogate.phase_weights``), and
over whole beats it is exactly the solver's cycle average.

* ``SurrogateBackend`` -- the shipped table (``flagenv.fidelity.surrogate``), linear
  in H; microseconds per call, and batched over many envs (``rates_batch``).
* ``SolverBackend`` -- any rung of ``flagenv.fidelity.solve.make_solver``
  (``bem``, ``rft``, ``fsi``).  One full cycle per distinct hair state, cached
  for the life of the env: a steady rigid gait repeats every cycle.  The
  solver runs only at the nodes H = q · ``hair_quantum`` [λ] (the env picks
  the quantum so that its discrete levels are nodes); between nodes, during
  a switching transient, the two neighbouring cycles are mixed linearly.
  ``info["solver"]["H_solved"]`` reports the node(s) used.

For action_mode "stiffness" and "both" (flexible hairs whose shape lags
their material) see the second half of this module: ``TableHairBackend``
(the transient and quasi-static reduced models over the (H, Fm) table) and
``FSILoopBackend`` (FlexibleFSI in the loop), made by ``make_flex_backend``.

The quasi-static approximation: the hair height H(t) changes slowly
(``switch_time`` is a beat or more), and at each instant the swimmer moves
as a swimmer with fixed hairs of height H(t) would.  The extension rate of
the hairs is not a boundary velocity here.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..physics.errors import SolverError
from ..physics.fsi import STEPS_PER_CYCLE
from ..fidelity.surrogate import CycleSurrogate, OutOfGridError, load_default, phase_weights

_KEY_DIGITS = 9  # phases are rounded to 1e-9 T to share weight vectors


def phase_key(t0: float, dt: float) -> tuple:
    """Cache key of a phase interval: (start phase mod 1, duration), rounded."""
    return (round(t0 % 1.0, _KEY_DIGITS) % 1.0, round(dt, _KEY_DIGITS))


class SurrogateBackend:
    """Rates from the tabulated cycle map (default fidelity)."""

    fidelity = "surrogate"

    def __init__(self, table: CycleSurrogate | None = None, *, Fm: float = 0.0):
        self.table = table if table is not None else load_default()
        if list(self.table.axes) != ["H"]:
            raise ValueError(f"the environments need a table over H only; this one has axes {list(self.table.axes)}")
        if Fm:
            raise OutOfGridError(
                f"Fm={Fm}: the shipped surrogate is built from rigid hairs (source "
                f"{self.table.provenance.get('source_fidelity')!r}) and has no Fm axis; flexible hairs need an "
                "FSI-derived table (scripts/build_surrogate.py over Fm) or fidelity='fsi'",
                point={"Fm": Fm}, axes={"H": self.table.bounds("H")},
            )
        self.phases = self.table.phases
        self.H_range = self.table.bounds("H")
        self.fixed = dict(self.table.fixed)
        self._tables: dict = {}

    def tables(self, key: tuple):
        """(U table, P table) for the phase interval ``key`` (see phase_key)."""
        tb = self._tables.get(key)
        if tb is None:
            w = phase_weights(self.phases, key[0], key[1])
            tb = (self.table.projected_1d("U_t", w), self.table.projected_1d("power_t", w))
            if len(self._tables) > 4096:  # an irrational step length would grow it forever
                self._tables.clear()
            self._tables[key] = tb
        return tb

    def rates(self, H: float, key: tuple):
        return self.rate_fn(key)(H)

    def rate_fn(self, key: tuple):
        """A function H -> (U, P) for the phase interval ``key``: the scalar
        hot path, the same arithmetic as ``rates_batch`` (a second argument,
        the ln Fm of ``models.AxisModel.axis_fns``, is ignored: rigid hairs)."""
        tU, tP = self.tables(key)
        vU, sU, vP, sP = tU._vals, tU._slope, tP._vals, tP._slope
        x0, dx, last = tU.x0, tU.dx, tU._n - 1

        def rate(H, lnFm=None):
            u = (H - x0) / dx
            if not (0.0 <= u <= last):  # also catches NaN
                tU(H)  # raises OutOfGridError naming the value
            i = int(u)
            if i == last:
                i -= 1
            f = u - i
            return vU[i] + f * sU[i], vP[i] + f * sP[i]

        return rate

    def rates_batch(self, H: np.ndarray, key: tuple):
        """Batched ``rates`` (one index computation for both fields)."""
        tU, tP = self.tables(key)
        u = (H - tU.x0) / tU.dx
        if not (u.min() >= 0.0 and u.max() <= tU._n - 1):  # also catches NaN
            tU.batch(H)  # raises OutOfGridError naming the offending value
        i = u.astype(np.int64)
        np.minimum(i, tU._n - 2, out=i)
        f = u - i
        return tU._vals_arr[i] + f * tU._slope_arr[i], tP._vals_arr[i] + f * tP._slope_arr[i]

    def cycle_average(self, H: float):
        """Cycle-averaged (U [λ/T], power [μλ²/T²]) at height H."""
        return self.rates(H, (0.0, 1.0))

    def stats(self) -> dict:
        return {"tables": len(self._tables)}

    def diagnostics(self) -> dict:
        return {"backend": "surrogate", "phases": self.phases,
                "source_fidelity": self.table.provenance.get("source_fidelity"),
                "table_version": self.table.provenance.get("package_version")}


class SolverBackend:
    """Rates from a full solver rung, one cycle per distinct hair state."""

    def __init__(self, fidelity: str, fixed: dict, *, Fm: float = 0.0, hair_quantum: float = 0.003125,
                 H_range: tuple = (0.0, 0.25), fsi_steps_per_cycle: int = STEPS_PER_CYCLE):
        from ..fidelity.solve import FIDELITIES

        if fidelity not in FIDELITIES or fidelity == "envelope":
            raise ValueError(f"fidelity={fidelity!r}: the environments take 'surrogate', 'rft', 'bem' or 'fsi'")
        if fidelity == "fsi" and not Fm > 0:
            raise ValueError("fidelity='fsi' needs flexible hairs, Fm > 0 (Fm = 0 is rigid: use 'bem')")
        if fidelity != "fsi" and Fm:
            raise ValueError(f"Fm={Fm}: fidelity {fidelity!r} has rigid hairs; flexible hairs need fidelity='fsi'")
        if not hair_quantum > 0:
            raise ValueError(f"hair_quantum={hair_quantum!r} must be > 0 [λ]")
        self.fidelity = fidelity
        self.fixed = dict(fixed)
        self.Fm = float(Fm)
        self.hair_quantum = float(hair_quantum)
        # FSI records one sample per time step; its smooth (H = 0) node is
        # solved by RigidBEM at the same number of phases
        self.phases = int(fsi_steps_per_cycle) if fidelity == "fsi" else int(self.fixed["phases"])
        self.fixed["phases"] = self.phases
        self.H_range = tuple(H_range)
        self._cycles: dict = {}  # quantised H index -> (U_t, P_t)
        self._weights: dict = {}
        self.hits = 0
        self.misses = 0
        self.solve_wall_s = 0.0
        self.last_H_solved = None

    def params_at(self, H: float):
        """The swimmer at height H [λ], with the surrogate's resolution rule."""
        return CycleSurrogate.params_for(self.fixed, H=float(H))

    def node_arrays(self, q: int):
        """(U_t, P_t) per phase at the node H = q · hair_quantum, solved once."""
        got = self._cycles.get(q)
        if got is not None:
            self.hits += 1
            return got
        from ..fidelity.solve import make_solver

        Hq = q * self.hair_quantum
        fid, opts = self.fidelity, {}
        if fid == "fsi":
            if Hq == 0.0:
                fid = "bem"  # a smooth flagellum has no hairs to bend
            else:
                opts = {"Fm": self.Fm, "steps_per_cycle": self.phases}
        t0 = time.perf_counter()
        res = make_solver(self.params_at(Hq), fid, **opts).cycle()
        self.solve_wall_s += time.perf_counter() - t0
        U_t = np.asarray(res.U_t, dtype=float)
        P_t = np.asarray(res.power_t, dtype=float)
        if fid == "fsi":
            # FlexibleFSI records step k at its end, t = (k+1)/S; align with t_j = j/S
            U_t, P_t = np.roll(U_t, 1), np.roll(P_t, 1)
        if U_t.shape != (self.phases,) or not (np.all(np.isfinite(U_t)) and np.all(np.isfinite(P_t))):
            raise SolverError(f"{self.fidelity} returned a bad cycle at H={Hq}", H=Hq, fidelity=self.fidelity)
        self.misses += 1
        self._cycles[q] = (U_t, P_t)
        return U_t, P_t

    def cycle_arrays(self, H: float):
        """(U_t, P_t) at height H [λ]: the solver's own cycle when H is a node
        of the hair_quantum grid, else linear between the two nodes around it."""
        u = H / self.hair_quantum
        q = int(math.floor(u + 1e-9))
        f = u - q
        if f <= 1e-9:
            self.last_H_solved = (q * self.hair_quantum,)
            return self.node_arrays(q)
        self.last_H_solved = (q * self.hair_quantum, (q + 1) * self.hair_quantum)
        U0, P0 = self.node_arrays(q)
        U1, P1 = self.node_arrays(q + 1)
        return U0 + f * (U1 - U0), P0 + f * (P1 - P0)

    def _w(self, key):
        w = self._weights.get(key)
        if w is None:
            w = phase_weights(self.phases, key[0], key[1])
            self._weights[key] = w
        return w

    def rates(self, H: float, key: tuple):
        U_t, P_t = self.cycle_arrays(H)
        w = self._w(key)
        return float(w @ U_t), float(w @ P_t)

    def rate_fn(self, key: tuple):
        return lambda H, lnFm=None: self.rates(H, key)

    def cycle_average(self, H: float):
        U_t, P_t = self.cycle_arrays(H)
        return float(U_t.mean()), float(P_t.mean())

    def diagnostics(self) -> dict:
        """Diagnostics of the last call that depend only on the trajectory
        (so that ``info`` is reproducible): the node height(s) solved."""
        return {"backend": self.fidelity, "H_solved": self.last_H_solved, "hair_quantum": self.hair_quantum,
                "phases": self.phases}

    def stats(self) -> dict:
        """Work counters over the env's life (they depend on what the cache
        already held, so they are kept out of ``info``)."""
        return {"cache_hits": self.hits, "cycles_solved": self.misses, "cached_states": len(self._cycles),
                "solve_wall_s": self.solve_wall_s}


def make_backend(fidelity: str, *, Fm: float = 0.0, hair_quantum: float = 0.003125, surrogate_path=None):
    """The backend for ``fidelity``; the solver rungs use the surrogate's
    reference swimmer and resolution so that every fidelity steers the same
    swimmer."""
    table = CycleSurrogate.load(surrogate_path) if surrogate_path is not None else load_default()
    if fidelity == "surrogate":
        return SurrogateBackend(table, Fm=Fm)
    return SolverBackend(fidelity, table.fixed, Fm=Fm, hair_quantum=hair_quantum, H_range=table.bounds("H"))


# --------------------------------------------------------------------------
# flexible hairs: action_mode "stiffness" and "both"
# --------------------------------------------------------------------------
#
# These backends answer a different question from the rigid ones above: the
# hairs have a hidden shape that lags the material's rigidity, so a backend
# carries that state and advances it substep by substep:
#
#     backend.start(H, Fm)                        settled gait at (H, Fm)
#     U, P = backend.substep(H_mid, lnFm_mid, key, dt)
#
# with H_mid [λ] the substep's mean height and lnFm_mid the ln Fm the
# *material* has at that height (the env's material lag and the
# fixed-material rule Fm = Fm_ref (H/H_ref)^3 are the env's business, in
# base.py); how the hairs answer is the backend's physics.

FLEX_FIDELITIES = ("transient", "quasistatic", "fsi")


class TableHairBackend:
    """The steady (H, Fm) table with the hidden hair state φ
    (``flagenv.fidelity.transient``): ``model="transient"`` relaxes φ at the
    calibrated rates and adds the hairs' rate term, ``"quasistatic"`` sets
    φ to the material's ln Fm at once.  Batched over envs (``substep_batch``)."""

    def __init__(self, table, model: str, params=None, rigid_table: CycleSurrogate | None = None):
        from ..fidelity.transient import HairModel

        self.hair = HairModel(table, model, params)
        self.table = table
        self.fidelity = model
        self.model = model
        self.phases = table.phases
        self.fixed = {k: v for k, v in table.fixed.items() if k != "fsi"}  # the swimmer (SwimmerParams fields)
        self.H_range = table.bounds("H")
        self.Fm_range = table.bounds("Fm")
        self._rigid = rigid_table
        self._tables: dict = {}
        self._H_fixed = None
        self.phi = self.hair.lnFm_lo
        self._lo = self.hair.lnFm_lo

    def tables(self, key: tuple):
        """(U, P) together for the phase interval ``key``: a ``PairTable2D``,
        or with ``fix_height`` a ``PairLine`` in ln Fm at that height."""
        tb = self._tables.get(key)
        if tb is None:
            w = phase_weights(self.phases, key[0], key[1])
            tb = self.table.projected_pair(w)
            if self._H_fixed is not None:
                tb = tb.at_height(self._H_fixed)
            if len(self._tables) > 4096:
                self._tables.clear()
            self._tables[key] = tb
        return tb

    def fix_height(self, H: float | None) -> None:
        """Answer at this height only (action_mode "stiffness"): the table
        becomes lines in ln Fm, and ``substep`` ignores its H argument."""
        self._H_fixed = None if H is None else float(H)
        self._tables.clear()

    def cycle_average(self, H: float):
        """(U [λ/T], power [μλ²/T²]) of the steady gait at H and the table's
        stiffest Fm (at H = 0, the smooth flagellum, for the power scale);
        from the rigid table when this one does not reach H."""
        if self.H_range[0] <= H <= self.H_range[1]:
            c = self.table.cycle(H=H, Fm=self.Fm_range[0])
            return c["U"], c["power"]
        c = self._rigid.cycle(H=H)
        return c["U"], c["power"]

    def start(self, H: float, lnFm: float) -> None:
        """The settled gait: the hairs look like their material."""
        self.phi = float(self.hair.target(lnFm))

    def substep(self, H_mid: float, lnFm_mid: float, key: tuple, dt: float):
        """(U, P) over one substep: the steady gait at the material's ln Fm
        plus the hairs' rate term (``transient.HairModel.step``)."""
        tb = self._tables.get(key) or self.tables(key)
        tgt = lnFm_mid if lnFm_mid > self._lo else self._lo
        dU, self.phi = self.hair.step(self.phi, tgt, dt)
        U, P = tb(tgt) if self._H_fixed is not None else tb(H_mid, tgt)
        return U + dU, P

    def substep_batch(self, phi: np.ndarray, H_mid: np.ndarray, lnFm_mid: np.ndarray, key: tuple, dt: float):
        """Batched ``substep``: returns (U, P, φ at the end)."""
        tb = self._tables.get(key) or self.tables(key)
        tgt = np.maximum(lnFm_mid, self._lo)
        dU, end = self.hair.step(phi, tgt, dt)
        U, P = tb.batch(tgt) if self._H_fixed is not None else tb.batch(H_mid, tgt)
        return U + dU, P, end

    def hidden(self) -> dict:
        return {"Fm_eff": math.exp(self.phi)}

    def get_hidden(self):
        return self.phi

    def set_hidden(self, phi) -> None:
        self.phi = float(phi)

    def diagnostics(self) -> dict:
        d = {"backend": "table", "model": self.model, "phases": self.phases,
             "table_commit": self.table.provenance.get("git_commit")}
        if self.hair.params is not None:
            d["transient_model"] = self.hair.params.provenance.get("path", "")
        return d

    def stats(self) -> dict:
        return {"tables": len(self._tables)}


class FSILoopBackend:
    """``FlexibleFSI`` in the loop: one FSI state carried across env steps
    and advanced by each substep's beat time; no cycle tables.  ``start``
    restores the settled periodic state at (H, Fm) (``fsi_cache``, cached);
    a new material rigidity is ``set_Fm`` on the current shape; a height
    change is ``with_height(H, keep="EI")`` (the fixed material: Fm ∝ H³),
    at heights quantised to ``hair_quantum`` [λ] so that a lagging height
    does not rebuild the solver every substep."""

    fidelity = "fsi"
    model = "fsi"

    def __init__(self, fixed: dict, *, steps_per_cycle: int = STEPS_PER_CYCLE, hair_quantum: float = 0.003125,
                 options: dict | None = None, H_ref: float = 0.125):
        self.fixed = dict(fixed)
        self.steps_per_cycle = int(steps_per_cycle)
        self.phases = self.steps_per_cycle
        self.hair_quantum = None if hair_quantum is None else float(hair_quantum)
        self.options = dict(options or {})
        self.H_ref = float(H_ref)
        self.solver = None
        self._start_state = None
        self._P_smooth = None
        self.wall_s = 0.0
        self.substeps = 0
        self.fsi_steps = 0
        self.starts = 0

    def params_at(self, H: float):
        return CycleSurrogate.params_for(self.fixed, H=float(H))

    def quantise(self, H: float) -> float:
        """H on the hair_quantum grid (H itself when the quantum is None: a fixed height)."""
        return H if self.hair_quantum is None else round(H / self.hair_quantum) * self.hair_quantum

    def cycle_average(self, H: float):
        if H != 0.0:
            raise ValueError("FSILoopBackend.cycle_average is the smooth flagellum's (H = 0) only")
        if self._P_smooth is None:
            from ..physics.bem import RigidBEM

            r = RigidBEM(self.params_at(0.0)).cycle()
            self._P_smooth = (float(r.U), float(r.power))
        return self._P_smooth

    def start(self, H: float, lnFm: float) -> None:
        from ..physics.fsi_cache import settled_solver

        t0 = time.perf_counter()
        Hq = self.quantise(H)
        if not Hq > 0:
            raise ValueError(f"H={H!r}: fidelity 'fsi' needs hairs (H > 0 on the hair_quantum grid, "
                             f"{self.hair_quantum} λ)")
        self.solver = settled_solver(self.params_at(Hq), math.exp(lnFm), self.steps_per_cycle, **self.options)
        self.solver.t = 0.0  # the env's clock; the settled state is at beat phase 0
        self.starts += 1
        self.wall_s += time.perf_counter() - t0

    def begin_step(self) -> None:
        """Remember the state at the start of an env step (to reproduce a failure)."""
        self._start_state = self.solver.get_state()

    def substep(self, H_mid: float, lnFm_mid: float, key: tuple, dt: float):
        t0 = time.perf_counter()
        s = self.solver
        Hq = self.quantise(H_mid)
        if Hq != s.params.H:
            s = self.solver = s.with_height(Hq, keep="EI")
        # the material's Fm at the solved height: ln Fm(H_mid) + 3 ln(Hq / H_mid)
        Fm = math.exp(lnFm_mid) * (Hq / H_mid) ** 3 if H_mid > 0 else math.exp(lnFm_mid)
        if Fm != s.Fm:
            s.set_Fm(Fm)
        n0 = s.nsteps
        rec = s.advance(dt)
        self.fsi_steps += s.nsteps - n0
        self.substeps += 1
        self.wall_s += time.perf_counter() - t0
        return rec.U, rec.power

    def hidden(self) -> dict:
        s = self.solver
        return {"Fm_solver": s.Fm, "H_solved": s.params.H, "tip_deflection": float(s.tip_deflection())}

    def get_hidden(self):
        return self.solver.get_state()

    def set_hidden(self, state) -> None:
        from ..physics.fsi import FlexibleFSI

        self.solver = FlexibleFSI(state.params, state.Fm, self.steps_per_cycle, **self.options)
        self.solver.set_state(state)

    def failure_state(self):
        """The FSI state at the start of the failed env step (``FSIState``)."""
        return self._start_state

    def diagnostics(self) -> dict:
        return {"backend": "fsi", "model": "fsi", "steps_per_cycle": self.steps_per_cycle,
                "H_solved": None if self.solver is None else self.solver.params.H}

    def stats(self) -> dict:
        return {"fsi_wall_s": self.wall_s, "substeps": self.substeps, "fsi_steps": self.fsi_steps,
                "starts": self.starts}


def make_flex_backend(fidelity: str, *, stiffness_map=None, transient_model=None, hair_quantum: float | None = 0.003125,
                      fsi_options: dict | None = None, H_ref: float = 0.125, surrogate_path=None):
    """The backend of action_mode "stiffness"/"both": ``transient`` (the
    default once its data ship), ``quasistatic`` or ``fsi``.  A missing data
    file raises ``MissingDataError`` naming it and the command that builds it."""
    from ..fidelity import stiffness_map as SM

    if fidelity not in FLEX_FIDELITIES:
        raise ValueError(f"fidelity={fidelity!r}: action modes 'stiffness' and 'both' take {FLEX_FIDELITIES}")
    rigid = CycleSurrogate.load(surrogate_path) if surrogate_path is not None else load_default()
    if fidelity == "fsi":
        # the stiffness map's swimmer and resolution (stiffness_map.DEFAULT_FIXED), so that fsi in the loop
        # is the truth the tables are built from; fsi_options may change the mesh and the steps per beat
        opts = dict(fsi_options or {})
        fixed = {k: v for k, v in SM.DEFAULT_FIXED.items() if k != "fsi"}
        for k in ("n_per_wavelength", "n_per_hair", "Nm", "A", "L"):
            if k in opts:
                fixed[k] = opts.pop(k)
        steps = int(opts.pop("steps_per_cycle", SM.DEFAULT_FIXED["phases"]))
        fixed["phases"] = steps
        return FSILoopBackend(fixed, steps_per_cycle=steps, hair_quantum=hair_quantum, options=opts, H_ref=H_ref)
    table = SM.load_default(stiffness_map)
    params = None
    if fidelity == "transient":
        from ..fidelity.transient import load_transient_model

        params = load_transient_model(transient_model)
        _check_same_swimmer(params.provenance.get("swimmer") or {}, table.fixed, params.provenance["path"])
    return TableHairBackend(table, fidelity, params, rigid_table=rigid)


def _check_same_swimmer(swimmer: dict, fixed: dict, path: str) -> None:
    """The transient model must be calibrated on the table's swimmer (A, L, Nm, mode)."""
    for k in ("A", "L", "Nm", "mode"):
        if k in swimmer and k in fixed and swimmer[k] != fixed[k]:
            raise ValueError(f"transient_model={path}: its swimmer has {k}={swimmer[k]!r}, the stiffness map's "
                             f"{k}={fixed[k]!r}; calibrate on the map's swimmer")
