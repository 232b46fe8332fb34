"""Turning by rows of different rigidity (issue 13, section 1): the figure.

    python scripts/fig_turning_fm.py [--quick] [--out docs/figures] [--dask ADDRESS]

The environments' swimmer (A* = 0.05, L* = 1, Nm = 16, H* = 1/8 on both
rows) in free space, free mode (force- and torque-free), through the FSI
(``FlexibleFSI``, default mesh and 64 steps per beat): the upper row stiff
(Fm_top = 0.01, practically rigid) and the lower row's flexibility number
Fm_bottom on a grid from 0.01 (both stiff: Ω = 0 by the mirror symmetry) to
30.  Each point is the periodic gait (the fixed point of the beat map,
state residual < 1e-7), solved as one Dask task (a LocalCluster by default,
``--dask ADDRESS`` for a running scheduler); finished points go to a
JSON-lines store (``--store``), so an interrupted run resumes.  One extra
point, the rows swapped (Fm_top = 10, Fm_bottom = 0.01), checks the mirror
symmetry: U the same, V and Ω of opposite sign.

Writes
  turning_fm.png        Ω [rad/T] and the turning radius U/Ω [λ] against Fm_bottom
  turning_fm_data.json  every point, the mirror check, the commit and the command

Signs as in ``fig_turning.py``: Ω > 0 is counter-clockwise in the body frame
(+x the wave's direction, +y the upper row's side).
"""
from __future__ import annotations

import argparse
import json
import time

from _common import FIG_DIR, pyplot  # puts the repo on sys.path
from flagenv.fidelity._build import git_commit, package_tree_clean, solve_points
from flagenv.physics import SwimmerParams

BASE = dict(A=0.05, L=1.0, H=0.125, Nm=16, mode="free")
QUICK = dict(BASE, Nm=8, A=0.1, n_per_wavelength=32, n_per_hair=3)
FM_STIFF = 0.01
FM_GRID = [0.01, 0.03, 0.1, 0.3, 1.0, 2.0, 3.0, 10.0, 30.0]
MIRROR = (10.0, 0.01)
AXES = ("Fm_top", "Fm_bottom")


def solve(fixed: dict, point: dict) -> dict:
    """One periodic gait (a Dask task): U, V, Ω, power and the solve's record."""
    import os

    for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        os.environ.setdefault(v, "1")
    from flagenv.physics.fsi import FlexibleFSI

    p = SwimmerParams(**{k: v for k, v in fixed.items() if k != "steps_per_cycle"})
    t0 = time.perf_counter()
    r = FlexibleFSI(p, point["Fm_top"], fixed["steps_per_cycle"], Fm_bottom=point["Fm_bottom"]).cycle()
    return {"point": point, "U": r.U, "V": r.V, "Omega": r.Omega, "power": r.power, "beats": r.cycles,
            "state_residual": r.state_residual, "leading_eigenvalue": r.leading_eigenvalue,
            "wall_s": time.perf_counter() - t0}


def radius(U: float, Om: float) -> float:
    """Turning radius U/Ω [λ], nan where the swimmer goes straight (|Ω| at round-off)."""
    return U / Om if abs(Om) > 1e-8 else float("nan")


def plot(rows, fixed, path):
    plt = pyplot()
    line = sorted((r for r in rows if r["point"]["Fm_top"] == FM_STIFF), key=lambda r: r["point"]["Fm_bottom"])
    F = [r["point"]["Fm_bottom"] for r in line]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    axes[0].semilogx(F, [r["U"] for r in line], "o-", color="tab:purple")
    axes[0].set_ylabel("U [λ/T] (+x = wave direction)")
    axes[1].semilogx(F, [r["Omega"] for r in line], "o-", color="tab:red")
    axes[1].axhline(0.0, color="0.6", lw=0.8)
    axes[1].set_ylabel("turning rate Ω [rad/T] (> 0 counter-clockwise)")
    R = [radius(r["U"], r["Omega"]) for r in line]
    axes[2].semilogx(F, R, "o-", color="tab:green")
    axes[2].set_ylabel("turning radius U/Ω [λ] (clipped at ±8)")
    axes[2].set_ylim(-8, 8)
    for ax in axes:
        ax.set_xlabel(f"Fm_bottom (lower row); upper row Fm_top = {FM_STIFF:g}")
        ax.grid(alpha=0.3)
    fig.suptitle(f"FSI, free space, free mode: A* = {fixed['A']}, L* = {fixed['L']:g}, Nm = {fixed['Nm']}, "
                 f"H* = {fixed['H']} both rows, {fixed['steps_per_cycle']} steps per beat, periodic gaits", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="the coarse test swimmer (Nm = 8, 32/λ), 3 points, 32 steps")
    ap.add_argument("--out", default=str(FIG_DIR))
    ap.add_argument("--store", default=None, help="JSON-lines point store (default runs/turning_fm/points[_quick].jsonl)")
    ap.add_argument("--dask", default=None, help="scheduler address (default: a LocalCluster)")
    ap.add_argument("--replot", action="store_true", help="redraw the figure from OUT/turning_fm_data.json")
    args = ap.parse_args()
    if args.replot:
        with open(f"{args.out}/turning_fm_data.json") as fh:
            d = json.load(fh)
        plot(d["rows"], d["fixed"], f"{args.out}/turning_fm.png")
        return
    fixed = dict(QUICK if args.quick else BASE, steps_per_cycle=32 if args.quick else 64)
    grid = [0.01, 1.0, 10.0] if args.quick else FM_GRID
    points = [{"Fm_top": FM_STIFF, "Fm_bottom": F} for F in grid] + [dict(zip(AXES, MIRROR))]
    store = args.store or f"runs/turning_fm/points{'_quick' if args.quick else ''}.jsonl"
    commit, clean = git_commit(), package_tree_clean()
    done, stats = solve_points(points, fixed, solve, axes=AXES, store_format="turning_fm-v1", client=args.dask,
                               store=store, desc="periodic gaits")
    rows = sorted(done.values(), key=lambda r: (r["point"]["Fm_top"], r["point"]["Fm_bottom"]))
    for r in rows:
        print(f"Fm_top={r['point']['Fm_top']:g} Fm_bottom={r['point']['Fm_bottom']:g}: U={r['U']:+.6f} λ/T "
              f"V={r['V']:+.2e} Ω={r['Omega']:+.6f} rad/T U/Ω={radius(r['U'], r['Omega']):+.3g} λ "
              f"({r['beats']} beats, residual {r['state_residual']:.1e}, ρ={r['leading_eigenvalue']:.3f})")
    by = {(r["point"]["Fm_top"], r["point"]["Fm_bottom"]): r for r in rows}
    a, b = by[MIRROR[::-1]], by[MIRROR]
    mirror = {"dU": abs(a["U"] - b["U"]), "sum_V": abs(a["V"] + b["V"]), "sum_Omega": abs(a["Omega"] + b["Omega"])}
    plot(rows, fixed, f"{args.out}/turning_fm.png")
    with open(f"{args.out}/turning_fm_data.json", "w") as fh:
        json.dump({"fixed": fixed, "rows": rows, "mirror": mirror, "stats": stats,
                   "commit": commit, "package_tree_clean": clean,
                   "command": "python scripts/fig_turning_fm.py" + (" --quick" if args.quick else "")}, fh, indent=1)
    print(f"mirror check (Fm_top, Fm_bottom) = {MIRROR[::-1]} vs {MIRROR}: |ΔU| = {mirror['dU']:.1e} λ/T, "
          f"|V + V'| = {mirror['sum_V']:.1e} λ/T, |Ω + Ω'| = {mirror['sum_Omega']:.1e} rad/T")
    print(f"wrote {args.out}/turning_fm.png and turning_fm_data.json ({stats['computed']} solved, "
          f"{stats['reused']} from the store, {stats['wall_s']:.0f} s)")


if __name__ == "__main__":
    main()
