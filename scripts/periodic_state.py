"""The periodic gait of flexible mastigonemes: the fixed point of the beat map
solved directly (Anderson, the default of ``FlexibleFSI.cycle()``) against
long marching until the hair state is truly periodic (issue 10, section 2).

    python scripts/periodic_state.py                      # Fm = 0.1 1 2 10 100
    python scripts/periodic_state.py --Fm 10 --json out.json
    python scripts/periodic_state.py --Fm 100 --max-periodic 400 --check-beats 40   # is the gait stable?
    python scripts/periodic_state.py --Fm 2 --anderson-depth 1 2 4 8 16             # the mixing depth

Scene: the paper's Fig. 6 swimmer, A* = 0.1, L* = 1, H* = 1/8, Nm = 8, at
the default mesh (64 elements per wavelength, 4 per hair) and 64 steps per
beat.  Both runs start from straight hairs at t = 0 and use the same beat
map Φ (``flagenv.physics.periodic``); both stop when the state residual
‖Φ(x) − x‖_∞ (hair positions in H, angles in rad, in the root frames) is
below the tolerance (default 1e-7 for both).

Columns: U of the periodic solve and of marching [λ/T], |ΔU|, beats used by
each (and their ratio), the final state residual of each, the leading
eigenvalue of Φ estimated from the Anderson history (Rayleigh–Ritz on its
secant pairs) and from marching (the mean ratio of its last five
residuals), the settling time −1/ln ρ [beats], and the wall times.
"""
from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import json
import math
import time
import warnings

from flagenv.physics import SwimmerParams
from flagenv.physics.errors import NearContactError, SolverError
from flagenv.physics.fsi import FlexibleFSI
from flagenv.physics.periodic import BeatMap, march_fixed_point, state_vector


def periodic_solve(p, Fm, S, tol, max_beats, check_beats=0, depth=None):
    """The Anderson solve; with ``check_beats`` > 0 also that many plain
    beats marched on from its state (U and the state residual per beat): a
    stable gait stays, an unstable one drifts away."""
    t0 = time.perf_counter()
    # the Anderson solve alone: cycle()'s periodic fallback (a march where the solve fails or lands on an
    # unstable gait) would mix the two methods this script compares
    fsi = FlexibleFSI(p, Fm, steps_per_cycle=S, state_tol=tol, max_cycles=max_beats, strict=False,
                      periodic_fallback=False, **({} if depth is None else {"anderson_depth": depth}))
    r = fsi.cycle()
    c = r.counters
    out = {"U": r.U, "beats": c["beats"], "residual": c["state_residual"], "converged": r.converged,
           "eig": c["leading_eigenvalue"], "restarts": c["restarts"], "wall_s": time.perf_counter() - t0}
    if check_beats > 0:  # plain marching (tol 0: every one of the beats)
        ck = march_fixed_point(BeatMap(fsi), state_vector(fsi, r.state), tol=0.0, max_beats=check_beats)
        out["check"] = {"U_beats": [float(u) for u in ck.U_beats], "residuals": [float(x) for x in ck.residuals],
                        "rate": float(abs(ck.leading_eigenvalue))}
    return out


def long_march(p, Fm, S, tol, max_beats):
    t0 = time.perf_counter()
    fsi = FlexibleFSI(p, Fm, steps_per_cycle=S)
    fsi.reset(0.0)
    sol = march_fixed_point(BeatMap(fsi), state_vector(fsi), tol=tol, max_beats=max_beats)
    return {"U": sol.record.U, "beats": sol.beats, "residual": sol.residual, "converged": sol.converged,
            "eig": sol.spectral_radius, "wall_s": time.perf_counter() - t0,
            "U_beats": [float(u) for u in sol.U_beats], "residuals": [float(x) for x in sol.residuals]}


def _cell(d, k, fmt):
    return "-" if d is None or k not in d else format(d[k], fmt)


def print_row(Fm, depth, a, m):
    """The table row of one periodic solve ``a`` against the march ``m`` (either may hold an error)."""
    dU = abs(a["U"] - m["U"]) if (m and "U" in m and "U" in a) else float("nan")
    ratio = (a["beats"] / m["beats"]) if (m and "beats" in m and "beats" in a) else float("nan")
    rho = (m or {}).get("eig", a.get("eig", float("nan")))
    settle = -1.0 / math.log(rho) if 0 < rho < 1 else float("nan")
    g = _cell
    print(f"| {Fm:g}{'' if depth is None else f' (depth {depth})'} | {g(a, 'U', '.7f')} | {g(m, 'U', '.7f')} | {dU:.1e} "
          f"| {g(a, 'beats', 'd')} | {g(m, 'beats', 'd')} | {ratio:.2f} | {g(a, 'residual', '.1e')} "
          f"| {g(m, 'residual', '.1e')} | {g(a, 'eig', '.4f')} | {g(m, 'eig', '.4f')} | {settle:.1f} "
          f"| {g(a, 'wall_s', '.0f')} / {g(m, 'wall_s', '.0f')} |", flush=True)
    for d in (a, m):
        if d and "error" in d:
            print(f"    {d['error']}", flush=True)
    if "check" in a:
        ck = a["check"]
        print(f"    marched on from the periodic state, {len(ck['U_beats'])} beats: U {ck['U_beats'][0]:.7f} → "
              f"{ck['U_beats'][-1]:.7f} λ/T (max |U − U_periodic| {max(abs(u - a['U']) for u in ck['U_beats']):.1e}), "
              f"residual {ck['residuals'][0]:.1e} → {ck['residuals'][-1]:.1e} (last rate per beat {ck['rate']:.3f})",
              flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--Fm", type=float, nargs="+", default=[0.1, 1.0, 2.0, 10.0, 100.0])
    ap.add_argument("--H", type=float, default=0.125)
    ap.add_argument("--Nm", type=int, default=8)
    ap.add_argument("--A", type=float, default=0.1)
    ap.add_argument("--steps-per-cycle", type=int, default=64)
    ap.add_argument("--tol", type=float, default=1e-7, help="state residual of both runs [H, rad]")
    ap.add_argument("--max-periodic", type=int, default=200)
    ap.add_argument("--max-march", type=int, default=3000)
    ap.add_argument("--no-march", action="store_true")
    ap.add_argument("--anderson-depth", type=int, nargs="+", default=[None], metavar="M",
                    help="Anderson mixing depth(s) of the periodic solve (default: FlexibleFSI's, 4); several "
                         "give a row each (the march runs once per Fm)")
    ap.add_argument("--check-beats", type=int, default=0,
                    help="march this many beats on from the periodic solve's state and print U and the residual "
                         "(is that gait stable?)")
    ap.add_argument("--json", default=None, help="write every number (and the march's history) here")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", RuntimeWarning)
    p = SwimmerParams(A=args.A, L=1.0, H=args.H, Nm=args.Nm)
    S = args.steps_per_cycle
    print(f"periodic_state: {p}, steps_per_cycle={S}, tol={args.tol:g}", flush=True)
    print("| Fm | U periodic [λ/T] | U march [λ/T] | abs ΔU | beats periodic | beats march | ratio | residual periodic "
          "| residual march | ρ (Anderson) | ρ (march) | settle −1/ln ρ [beats] | wall periodic / march [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    rows = []
    for Fm in args.Fm:
        m = None
        for k_depth, depth in enumerate(args.anderson_depth):
            row = {"Fm": Fm, **({} if depth is None else {"anderson_depth": depth})}
            try:
                row["periodic"] = a = periodic_solve(p, Fm, S, args.tol, args.max_periodic, args.check_beats, depth)
            except (NearContactError, SolverError) as exc:
                row["periodic"] = a = {"error": f"{type(exc).__name__}: {str(exc)[:200]}"}
            if not args.no_march and k_depth == 0:
                try:
                    m = long_march(p, Fm, S, args.tol, args.max_march)
                except (NearContactError, SolverError) as exc:
                    m = {"error": f"{type(exc).__name__}: {str(exc)[:200]}"}
            if m is not None:
                row["march"] = m
            rows.append(row)
            print_row(Fm, depth, a, m)
            if args.json:
                with open(args.json, "w") as fh:
                    json.dump({"params": p.as_dict(), "steps_per_cycle": S, "tol": args.tol, "rows": rows}, fh, indent=1)


if __name__ == "__main__":
    main()
