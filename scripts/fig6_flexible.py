"""Paper Fig. 6 with flexible mastigonemes (issues 3 and 10).

(a) U* = U/U_smooth against H* ∈ [0, 0.25] for Fm ∈ {0.01, 0.1, 1, 2, 10,
    100}, Nm = 8, A* = 0.1, L* = 1; inset: U* against Fm at H* = 1/8.
(b) a snapshot of the deformed hairs on the beating flagellum at t = 0 of
    the settled beat, rigid-like (Fm = 0.01) against floppy (Fm = 10), with
    the rigid shape for reference.

Every point is the periodic gait (``FlexibleFSI.cycle()``: the fixed point
of the beat map, converged on the hair state).  The points run on Dask (a
LocalCluster, or ``--dask ADDRESS``) and each finished one is appended to a
JSON-lines store (runs/fig6/), so a rerun resumes.

    python scripts/fig6_flexible.py             # coarse mesh (32/λ, 3 per hair), 32 steps per beat
    python scripts/fig6_flexible.py --fine      # the solver's default resolution and 64 steps (the committed figures)

Writes docs/figures/fig6a_flexible.png, docs/figures/fig6b_flexible.png and
docs/figures/fig6_flexible.json (all numbers, with each run's cycles and
convergence), and prints the Fm at which the reversal at H* = 1/8 is lost
(U* crossing 0, interpolated in log Fm).

U > 0 is reversed swimming (+x is the wave direction; the smooth flagellum
has U < 0), i.e. U* < 0.  A run that stops with a clear error (hairs that
cross or touch, Newton or cycle non-convergence) is recorded as NaN with its
reason, never as a number.
"""
from __future__ import annotations

import os

# The matrices here are small (a few hundred rows): multithreaded BLAS only
# adds synchronisation, and on a shared machine its spinning threads make a
# 258×258 LU ~70× slower (measured: 1.2 ms on one thread, 86 ms on two under
# load).  One thread unless the caller says otherwise; set before numpy loads.
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from flagenv.fidelity._build import solve_points
from flagenv.physics import SwimmerParams
from flagenv.physics.bem import RigidBEM
from flagenv.physics.errors import NearContactError, SolverError
from flagenv.physics.fsi import FlexibleFSI

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "figures"


def run(p, Fm, S):
    """One periodic gait (``FlexibleFSI.cycle``, the fixed point of the beat
    map): a JSON-ready record, with the node positions at t = 0 of the
    settled beat for panel (b).  A clear solver error is recorded as NaN
    with its reason."""
    t0 = time.perf_counter()
    try:
        r = FlexibleFSI(p, Fm, steps_per_cycle=S).cycle()
    except (NearContactError, SolverError) as exc:
        return {"U": float("nan"), "error": f"{type(exc).__name__}: {str(exc)[:300]}", "wall_s": time.perf_counter() - t0}
    c = r.counters
    return {
        "U": r.U,
        "power": r.power,
        "beats": c.get("beats"),
        "state_residual": c.get("state_residual"),
        "leading_eigenvalue": c.get("leading_eigenvalue"),
        "converged": r.converged,
        "newton_iterations_max": r.newton_iterations_max,
        "tip_deflection_mean": r.tip_deflection_mean,
        "tip_deflection_max": r.tip_deflection_max,
        "pos_t0": r.state.pos.tolist(),
        "wall_s": time.perf_counter() - t0,
    }


def solve_point(fixed, point):
    """One (Fm, H) point for ``fidelity._build.solve_points``."""
    p = SwimmerParams(**{**fixed["base"], "H": float(point["H"])})
    return {"point": dict(point), "H": point["H"], "Fm": point["Fm"], **run(p, float(point["Fm"]), int(fixed["steps_per_cycle"]))}


def run_points(points, base, S, store: Path, dask_address=None):
    """Solve (Fm, H) points on Dask (a LocalCluster unless an address is
    given), resuming from / appending to the JSON-lines ``store``; the
    floppy (slow) points are queued first."""
    pts = [{"Fm": Fm, "H": H} for Fm, H in sorted(dict.fromkeys(points), key=lambda pt: -pt[0])]
    done, _ = solve_points(pts, {"base": base.as_dict(), "steps_per_cycle": S}, solve_point, axes=("Fm", "H"),
                           store_format="flagenv-fig6-points/2", client=dask_address, store=store,
                           desc="Fig. 6 points")
    return {(r["Fm"], r["H"]): r for r in done.values()}


def zero_crossing_log(xs, ys):
    """First x where y changes sign, linear in log x; None if none."""
    for (x0, y0), (x1, y1) in zip(zip(xs, ys), zip(xs[1:], ys[1:])):
        if np.isfinite(y0) and np.isfinite(y1) and y0 < 0 <= y1:
            l0, l1 = math.log(x0), math.log(x1)
            return math.exp(l0 + (0 - y0) * (l1 - l0) / (y1 - y0))
    return None


def figure_record(result: dict, U_smooth: float) -> dict:
    """A point's record in the figure JSON: its solve without the node
    positions, plus U* = U / U_smooth."""
    r = {k: v for k, v in result.items() if k != "pos_t0"}
    r["Ustar"] = r["U"] / U_smooth
    return r


def sweep(results, Fms, Hs, inset_Fm, U_smooth, S, mesh):
    """Fig. 6a data: U* over H* for each Fm, and U* over Fm at H* = 1/8."""
    data = {"U_smooth": U_smooth, "steps_per_cycle": S, "mesh": mesh or "default", "sweep": {}, "inset": {}}

    def rec(Fm, H):
        return figure_record(results[(Fm, H)], U_smooth)

    for Fm in Fms:
        data["sweep"][str(Fm)] = [rec(Fm, H) for H in Hs]
        for r in data["sweep"][str(Fm)]:
            print(f"Fm={Fm:<6g} H*={r['H']:<7g} U*={r['Ustar']:+.4f} beats={r.get('beats')} {r.get('error', '')}")
    for Fm in inset_Fm:
        data["inset"][str(Fm)] = rec(Fm, 0.125)
        r = data["inset"][str(Fm)]
        print(f"inset Fm={Fm:<6g} U*={r['Ustar']:+.4f} beats={r.get('beats')} {r.get('error', '')}")
    data["Fm_reversal_lost"] = zero_crossing_log(inset_Fm, [data["inset"][str(f)]["Ustar"] for f in inset_Fm])
    return data


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--Fm", type=str, default="0.01,0.1,1,2,10,100")
    ap.add_argument("--H", type=str, default="0.03,0.0625,0.09,0.125,0.16,0.2,0.25")
    ap.add_argument("--inset-Fm", type=str, default="0.01,0.03,0.1,0.3,1,2,3,10,30,100")
    ap.add_argument("--dask", default=None, metavar="ADDRESS", help="Dask scheduler (default: a LocalCluster)")
    ap.add_argument("--store", type=Path, default=None, help="JSON-lines store of finished points (resume file)")
    ap.add_argument("--steps-per-cycle", type=int, default=32)
    ap.add_argument("--fine", action="store_true", help="solver default mesh (64/λ, 4 per hair) and 64 steps")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--snapshot-Fm", type=str, default="0.01,10", help="rigid-like and floppy Fm of panel (b)")
    ap.add_argument("--from-json", type=Path, default=None, help="re-plot the sweep from a JSON this script wrote; only (b) is recomputed")
    ap.add_argument("--recompute-failed", action="store_true", help="with --from-json: solve again the points "
                    "that JSON records as failed (NaN) and put the new results in their place")
    args = ap.parse_args(argv)
    if args.recompute_failed and args.from_json is None:
        ap.error("--recompute-failed needs --from-json")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mesh = {} if args.fine else {"n_per_wavelength": 32, "n_per_hair": 3}
    S = 64 if args.fine else args.steps_per_cycle
    base = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8, **mesh)
    U_smooth = RigidBEM(base.smooth()).cycle().U
    Fms = [float(x) for x in args.Fm.split(",")]
    Hs = [float(x) for x in args.H.split(",")]
    inset_Fm = [float(x) for x in args.inset_Fm.split(",")]
    print(f"U_smooth = {U_smooth:.6g} λ/T  (mesh {mesh or 'default'}, steps_per_cycle={S})", flush=True)

    snap_Fm = [float(x) for x in args.snapshot_Fm.split(",")]
    if args.from_json is not None:
        data = json.loads(args.from_json.read_text())
        Fms = [float(k) for k in data["sweep"]]
        Hs = [r["H"] for r in next(iter(data["sweep"].values()))]
        inset_Fm = [float(k) for k in data["inset"]]
        U_smooth = data["U_smooth"]
    points = [(Fm, H) for Fm in Fms for H in Hs] + [(Fm, 0.125) for Fm in inset_Fm + snap_Fm]
    store = args.store or ROOT / "runs" / "fig6" / f"points_{'fine' if args.fine else 'coarse'}_S{S}.jsonl"
    failed = []
    if args.from_json is not None:  # only panel (b) is solved, and the failed points if asked
        points = [(Fm, 0.125) for Fm in snap_Fm]
        if args.recompute_failed:
            failed = [(float(k), r["H"]) for k, rows in data["sweep"].items() for r in rows if not np.isfinite(r["U"])]
            failed += [(float(k), 0.125) for k, r in data["inset"].items() if not np.isfinite(r["U"])]
            failed = list(dict.fromkeys(failed))  # an inset point can be a sweep point too
            print(f"recomputing {len(failed)} failed points: {failed}", flush=True)
    results = run_points(points, base, S, store, args.dask)
    if failed:  # their own store: the main one may hold the failures being retried (delete it to retry again)
        results.update(run_points(failed, base, S, store.with_name(store.stem + "_recomputed.jsonl"), args.dask))
    if args.from_json is None:
        data = sweep(results, Fms, Hs, inset_Fm, U_smooth, S, mesh)
    for Fm, H in failed:
        new = {**figure_record(results[(Fm, H)], U_smooth), "recomputed": "--recompute-failed"}
        rows = data["sweep"].get(str(Fm), [])
        for i, r in enumerate(rows):
            if r["H"] == H:
                rows[i] = new
        if H == 0.125 and str(Fm) in data["inset"]:
            data["inset"][str(Fm)] = new
        print(f"Fm={Fm:<6g} H*={H:<7g} U*={new['Ustar']:+.4f} beats={new.get('beats')} {new.get('error', '')}")
    if failed:
        data["Fm_reversal_lost"] = zero_crossing_log(inset_Fm, [data["inset"][str(f)]["Ustar"] for f in inset_Fm])
    Fm_lost = data["Fm_reversal_lost"]
    print(f"reversal at H*=1/8 lost at Fm ≈ {Fm_lost}", flush=True)
    snaps = {Fm: results[(Fm, 0.125)] for Fm in snap_Fm}

    args.out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for Fm in Fms:
        rows = data["sweep"][str(Fm)]
        Hx = [0.0] + [r["H"] for r in rows]
        Uy = [1.0] + [r["Ustar"] for r in rows]
        failed = [r["H"] for r in rows if not np.isfinite(r["Ustar"])]
        label = f"Fm = {Fm:g}"
        if failed:
            label += f" ({len(failed)}/{len(rows)} stopped)"
        (line,) = ax.plot(Hx, Uy, "o-", label=label)
        ax.plot(failed, [0.0] * len(failed), "x", color=line.get_color(), ms=7)
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("H* = H/λ")
    ax.set_ylabel("U* = U / U_smooth")
    ax.set_title("Flexible mastigonemes, Nm = 8, A* = 0.1, L* = 1")
    ax.legend(loc="center right", fontsize=7, title="x on U* = 0: run stopped with an error" if any(
        not np.isfinite(r["Ustar"]) for rows in data["sweep"].values() for r in rows) else None, title_fontsize=7)
    ins = ax.inset_axes([0.1, 0.1, 0.34, 0.3])
    ins.semilogx(inset_Fm, [data["inset"][str(f)]["Ustar"] for f in inset_Fm], "ks-", ms=3)
    ins.axhline(0, color="k", lw=0.5)
    ins.set_xlabel("Fm", fontsize=7)
    ins.set_ylabel("U* (H* = 1/8)", fontsize=7)
    ins.tick_params(labelsize=6)
    fig.tight_layout()
    fig.savefig(args.out / "fig6a_flexible.png", dpi=150)
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(7.0, 5.0), sharex=True)
    for axb, Fm in zip(axes, snap_Fm):
        r = snaps[Fm]
        axb.set_aspect("equal")
        if "pos_t0" not in r:
            axb.set_title(f"Fm = {Fm:g} (failed: {r.get('error', '')[:60]})", fontsize=9)
            continue
        pos = np.asarray(r["pos_t0"])  # the settled state at t = 0 (mod 1)
        f = FlexibleFSI(base, Fm, steps_per_cycle=S)
        rig = f.rigid_positions(0.0)
        topo = f.topo
        fl = topo.flag_nodes
        axb.plot(pos[fl, 0], pos[fl, 1], "k-", lw=2)
        for j in range(topo.hair_nodes.shape[0]):
            for side in range(2):
                ids = topo.hair_nodes[j, side]
                axb.plot(rig[ids, 0], rig[ids, 1], ":", color="0.6", lw=1)
                axb.plot(pos[ids, 0], pos[ids, 1], "-", color="C0" if Fm < 1 else "C3", lw=1.5)
        U = r["U"]
        axb.set_title(f"Fm = {Fm:g}:  U* = {U / U_smooth:+.2f}, swims {'-x (not reversed)' if U < 0 else '+x (reversed)'}", fontsize=9)
        x0 = 0.12
        axb.annotate("", xy=(x0 - 0.08 if U < 0 else x0 + 0.08, 0.9), xytext=(x0, 0.9), xycoords="axes fraction",
                     arrowprops=dict(arrowstyle="->", lw=1.5))
    axes[-1].set_xlabel("x/λ (body frame), t = 0; dotted: rigid hairs")
    fig.tight_layout()
    fig.savefig(args.out / "fig6b_flexible.png", dpi=150)
    plt.close(fig)

    with open(args.out / "fig6_flexible.json", "w") as fh:
        json.dump(data, fh, indent=1, default=float)
    print(f"wrote {os.path.relpath(args.out / 'fig6a_flexible.png', ROOT)}, fig6b_flexible.png, fig6_flexible.json")


if __name__ == "__main__":
    main()
