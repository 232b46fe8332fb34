"""Step responses of the flexible hairs: what a switch of rigidity (or of
height, for a hair of fixed material) does to the swimmer over time
(issue 10, section 4).  The environments' stiffness transients are
calibrated from the table this module builds (``data/step_response.json``).

Units: lengths [λ], times [T] (beats), velocities [λ/T].

One step response
-----------------
Start from the settled periodic state at (H_a, Fm_a) at beat phase 0
(``flagenv.physics.fsi_cache.settled_state``: the fixed point of the
one-beat map, solved to the FSI's ``state_tol``), switch the hairs to
(H_b, Fm_b) at t = 0, and advance beat by beat.  A change of Fm acts on the
current shape (``FlexibleFSI.set_Fm``); a change of H stretches each hair's
current shape along its length (``FlexibleFSI.with_height``) and, for a
hair of fixed material (``keep="EI"``), Fm scales as H³ (Fm = μ k A ω H³ /
EI, paper "Dimensional analysis").  Recorded per beat n = 1, 2, ...:

* ``U_beat[n-1]``: the cycle-mean U of beat n [λ/T];
* ``state_dist[n-1]``: the distance of the hair state after beat n from the
  settled state at b, ‖x_n − x_b‖∞ (``periodic.state_vector``: positions in
  H, angles in rad), the quantity that decides "settled" (a U that stopped
  changing can hide a slow drift of the shape; the state cannot);

and per FSI step over the first ``per_step_beats`` beats, ``U_step`` (the
end-of-step U) with its times ``t_step`` [T].
The response stops when ``state_dist`` < ``settle_tol`` or after
``max_beats`` beats (``settled`` says which).

What is tabulated from it
-------------------------
* ``beats_to_90``: the first beat n after which U stays within 10 % of the
  jump, |U_beat[m] − U_b| ≤ 0.1 |U_b − U_a| for every m ≥ n (U_b the
  settled U at b; a response that never leaves the band gets 1; a record
  that stopped because the state settled continues at U_b).  Where the jump
  in U is small (1 → 10, 2 → 10) U can overshoot and settle in a few beats
  while the hair shape still relaxes for tens: read ``rate`` for the shape;
* ``rate``: the per-beat contraction ρ of the state distance, a least-squares
  fit of ln state_dist over the second half of the record (where the
  slowest mode dominates; ``rate_fit_beats`` counts the beats used), and
  ``tau_beats`` = −1/ln ρ, its e-folding time in beats;
* ``rate_U``: the same fit to |U_beat − U_b| (NaN when the jump is below
  ``U_JUMP_MIN``, where the U error is round-off);
* ``leading_eigenvalue_b``: the periodic solver's estimate of the slowest
  mode of the beat map at b, which ``rate`` should approach.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..physics.fsi import STEPS_PER_CYCLE

FORMAT = "flagenv-step-response/1"
SETTLE_TOL = 1e-3  # [H, rad] state distance to the settled gait at b that counts as settled
MAX_BEATS = 60
PER_STEP_BEATS = 2
U_JUMP_MIN = 1e-4  # [λ/T] a smaller jump in U is not fitted (rate_U = NaN)

# the environments' swimmer (issue 10, section 4)
ENV_SWIMMER = dict(A=0.05, L=1.0, Nm=16, H=0.125)
FM_LEVELS = (0.01, 0.1, 1.0, 2.0, 10.0)
# the stiffness action's five discrete levels (flagenv.envs.base: ln-uniform over 0.01 … 10), the
# switches the environments actually make; the transient model is calibrated on them too
ENV_FM_LEVELS = tuple(float(10.0 ** e) for e in np.linspace(-2.0, 1.0, 5))


def _params(swimmer: dict, H: float):
    from ..physics.params import SwimmerParams

    return SwimmerParams(**{**swimmer, "H": float(H)})


def beats_to_fraction(U_beat, U_a: float, U_b: float, fraction: float = 0.9) -> float:
    """First beat n (1-based) after which U stays within (1 − fraction) of
    the jump |U_b − U_a| around U_b; NaN if the record never settles there."""
    U = np.asarray(U_beat, float)
    band = (1.0 - fraction) * abs(U_b - U_a)
    outside = np.nonzero(np.abs(U - U_b) > band)[0]
    if outside.size == 0:
        return 1.0
    n = int(outside[-1]) + 2  # the beat after the last one outside the band
    return float(n) if n <= U.size else float("nan")


def beats_to_90(U_beat, U_a: float, U_b: float, settled: bool) -> float:
    """``beats_to_fraction`` at 90 %, where a record that ended because the
    hair state settled continues at U_b (the beats after it repeat the
    settled gait b)."""
    return beats_to_fraction(list(U_beat) + ([U_b] if settled else []), U_a, U_b, 0.9)


def fit_rate(dist, lo: float) -> tuple[float, int]:
    """Per-beat contraction ρ of a decaying record's tail: least squares of
    ln d_n against n over the second half of the record, where d_n > lo
    (the slowest mode dominates there).  Returns (ρ, beats used); (NaN, n)
    with fewer than 3 beats."""
    d = np.asarray(dist, float)
    n = np.arange(1, d.size + 1)
    use = (n > d.size // 2) & (d > lo) & np.isfinite(d)
    if use.sum() < 3:
        return float("nan"), int(use.sum())
    slope = np.polyfit(n[use], np.log(d[use]), 1)[0]
    return float(math.exp(slope)), int(use.sum())


def run_step(swimmer: dict, row: dict, *, steps_per_cycle: int = STEPS_PER_CYCLE, settle_tol: float = SETTLE_TOL,
             max_beats: int = MAX_BEATS, per_step_beats: int = PER_STEP_BEATS, cache_dir=None,
             **fsi_options) -> dict:
    """One step response (module docstring).  ``row``: {"kind": "Fm" or "H",
    "H_a", "Fm_a", "H_b", "Fm_b"} (for kind "H", Fm_b must equal Fm_a
    (H_b/H_a)³, the fixed-material rule).  ``cache_dir``: the settled
    states' disk cache (``fsi_cache``).  Returns the row with the record
    and its fits added."""
    from ..physics.fsi_cache import settled_state
    from ..physics.fsi import FlexibleFSI
    from ..physics.periodic import state_vector

    t0 = time.perf_counter()
    kind = row["kind"]
    H_a, H_b, Fm_a, Fm_b = (float(row[k]) for k in ("H_a", "H_b", "Fm_a", "Fm_b"))
    if kind == "Fm" and H_a != H_b:
        raise ValueError(f"an Fm step keeps H, got H_a={H_a} H_b={H_b}")
    if kind == "H" and not math.isclose(Fm_b, Fm_a * (H_b / H_a) ** 3, rel_tol=1e-12):
        raise ValueError(f"an H step keeps the material: Fm_b must be Fm_a (H_b/H_a)^3 = {Fm_a * (H_b / H_a) ** 3}")
    p_a, p_b = _params(swimmer, H_a), _params(swimmer, H_b)
    st_a, info_a = settled_state(p_a, Fm_a, steps_per_cycle, cache_dir=cache_dir, **fsi_options)
    st_b, info_b = settled_state(p_b, Fm_b, steps_per_cycle, cache_dir=cache_dir, **fsi_options)
    fsi = FlexibleFSI(p_a, Fm_a, steps_per_cycle, **fsi_options)
    fsi.set_state(st_a)
    if kind == "Fm":
        fsi.set_Fm(Fm_b)
    else:
        fsi = fsi.with_height(H_b, keep="EI")
    x_b = state_vector(fsi, st_b)
    U_beat, dist, U_step, t_step = [], [], [], []
    settled = False
    for n in range(1, max_beats + 1):
        rec = fsi.advance(1.0)
        U_beat.append(rec.U)
        if n <= per_step_beats:
            U_step.extend(rec.U_t.tolist())
            t_step.extend(rec.t.tolist())
        d = float(np.max(np.abs(state_vector(fsi) - x_b)))
        dist.append(d)
        if not all(math.isfinite(v) for v in (rec.U, d)):
            raise FloatingPointError(f"step response {row}: non-finite U or state at beat {n}")
        if d < settle_tol:
            settled = True
            break
    U_a, U_b = float(info_a["U"]), float(info_b["U"])
    rho, n_fit = fit_rate(dist, lo=settle_tol)
    err_U = np.abs(np.asarray(U_beat) - U_b)
    rho_U, _ = fit_rate(err_U, lo=1e-6) if abs(U_b - U_a) > U_JUMP_MIN else (float("nan"), 0)
    out = dict(row)
    out.update({
        "max_beats": max_beats,
        "direction": "softening" if Fm_b > Fm_a else "stiffening",
        "U_a": U_a, "U_b": U_b, "U_beat": U_beat, "state_dist": dist,
        "t_step": t_step, "U_step": U_step,
        "beats": len(U_beat), "settled": settled,
        "beats_to_90": beats_to_90(U_beat, U_a, U_b, settled),
        "rate": rho, "rate_fit_beats": n_fit,
        "tau_beats": (-1.0 / math.log(rho)) if 0 < rho < 1 else float("nan"),
        "rate_U": rho_U,
        "leading_eigenvalue_a": float(info_a["leading_eigenvalue"]),
        "leading_eigenvalue_b": float(info_b["leading_eigenvalue"]),
        "settled_beats_solve_b": int(info_b["beats"]),
        "final_U_error": float(err_U[-1]),
        "wall_s": round(time.perf_counter() - t0, 1),
    })
    return out


def default_rows(swimmer: dict | None = None) -> list[dict]:
    """The table's switches at the environments' swimmer: Fm steps at H*
    = 1/8 from the stiff end (0.01) to 1 and 10, and 0.1 ↔ 2, 1 ↔ 10, 2 ↔ 10
    (every level of 0.01 … 10 appears), both directions; every ordered pair
    of the environments' five stiffness levels ``ENV_FM_LEVELS``; and H
    steps for a hair of fixed material (Fm ∝ H³), H* = 1/8 ↔ 1/16 with
    Fm(1/8) = 1 and 10, both directions.  Fm = 100 is left out: at this swimmer its periodic
    gait is not found (``cycle()`` raises ConvergenceError after 200 beats,
    state residual 0.18), and the environments' Fm range ends at 10."""
    sw = dict(ENV_SWIMMER if swimmer is None else swimmer)
    H = sw["H"]
    pairs = [(0.01, 1.0), (0.01, 10.0), (0.1, 2.0), (1.0, 10.0), (2.0, 10.0)]
    rows = []
    for a, b in pairs:
        rows.append({"kind": "Fm", "H_a": H, "H_b": H, "Fm_a": a, "Fm_b": b})
        rows.append({"kind": "Fm", "H_a": H, "H_b": H, "Fm_a": b, "Fm_b": a})
    have = {(r["Fm_a"], r["Fm_b"]) for r in rows}
    for a in ENV_FM_LEVELS:
        for b in ENV_FM_LEVELS:
            if a != b and not any(math.isclose(a, x, rel_tol=1e-9) and math.isclose(b, y, rel_tol=1e-9)
                                  for x, y in have):
                rows.append({"kind": "Fm", "H_a": H, "H_b": H, "Fm_a": a, "Fm_b": b})
    for Fm_top in (1.0, 10.0):
        lo = H / 2
        Fm_lo = Fm_top * (lo / H) ** 3
        rows.append({"kind": "H", "H_a": H, "H_b": lo, "Fm_a": Fm_top, "Fm_b": Fm_lo})
        rows.append({"kind": "H", "H_a": lo, "H_b": H, "Fm_a": Fm_lo, "Fm_b": Fm_top})
    return rows


AXES = ("H_a", "H_b", "Fm_a", "Fm_b")  # a switch's coordinates in the builder's point store


def solve_point(fixed: dict, point: dict) -> dict:
    """One switch for the Dask builder (``fidelity._build.solve_points``):
    ``fixed`` = {"swimmer", "steps_per_cycle", "max_beats", "cache_dir"},
    ``point`` over AXES (an H step when H_a != H_b)."""
    from ..physics.errors import NearContactError, SolverError

    row = {"kind": "H" if point["H_a"] != point["H_b"] else "Fm", **{k: float(point[k]) for k in AXES}}
    try:
        out = run_step(fixed["swimmer"], row, steps_per_cycle=int(fixed["steps_per_cycle"]),
                       max_beats=int(fixed["max_beats"]), cache_dir=fixed.get("cache_dir"))
    except (SolverError, NearContactError, FloatingPointError) as exc:  # recorded with its reason, never as numbers
        out = {**row, "error": f"{type(exc).__name__}: {str(exc)[:300]}"}
    return {"point": dict(point), **out}


def settle_point(fixed: dict, point: dict) -> dict:
    """The settled gait at one end point {"H", "Fm"}, into the disk cache
    ``fixed["cache_dir"]`` (so that the switches sharing it do not solve it
    twice)."""
    from ..physics.errors import NearContactError, SolverError
    from ..physics.fsi_cache import settled_state

    try:
        _, info = settled_state(_params(fixed["swimmer"], point["H"]), float(point["Fm"]), int(fixed["steps_per_cycle"]),
                                cache_dir=fixed.get("cache_dir"))
    except (SolverError, NearContactError) as exc:
        info = {"error": f"{type(exc).__name__}: {str(exc)[:300]}"}
    return {"point": dict(point), **info}


def load(path=None) -> dict:
    """The shipped step-response table (``data/step_response.json``)."""
    import json

    from .surrogate import DATA_DIR

    path = DATA_DIR / "step_response.json" if path is None else path
    with open(path) as fh:
        table = json.load(fh)
    if table.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} table (format {table.get('format')!r})")
    return table
