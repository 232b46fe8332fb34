"""How the cost of a rigid phase and of an FSI step grows with the unknowns
N: the LU path, the reuse path and a bare LU of the same matrix, from
N ≈ 400 to N ≈ 6,100.

    python scripts/bench_scaling.py [--phases-per-row 9] [--fsi-steps 4] [--out docs/figures/scaling.png]

One BLAS thread and one numba thread (set before numpy loads).  Scenes:
A* = 0.05, H* = 1/8, paper mode, 64 elements per λ, 32 phases per beat,
in two families: the env swimmer's (Nm = 16, 4 elements per hair) at
L* = 1, 2, 4, 6, and the big-scene family (Nm = 32, 7 elements per hair,
the fewest that ``check_hair_resolution`` allows) at L* = 1, 2, 3, 4, 6
(``--max-L 4`` leaves out the last, N = 6,147: minutes on its own).

For each scene and each phase t_k = k/32 (k = 1 … --phases-per-row), in
alternation in one process:

* LU path: ``RigidBEM(reuse=False).solve_phase(t_k)`` (assembly, LU, solve);
* reuse path: ``RigidBEM(reuse=True).solve_phase(t_k)`` on one solver that
  has solved the phases before it (steady state: ``linsolve.MAX_DEPTH`` + 1
  phases per refactorisation, so the default 9 phases hold one
  refactorisation);
* bare LU: ``scipy.linalg.lu_factor`` of a copy of the phase's system matrix.

and, for the FSI (``measure_fsi``; ``--fsi-steps 0`` leaves it out), one
step of ``FlexibleFSI(p, Fm=1, 64 steps per beat)`` on its LU path
(``linear="lu"``: a fresh LU of every Newton matrix) and on its reuse path
(``linear="reuse"``: ``linsolve.ReusedLU`` with the FSI's settings), in
alternation, --fsi-steps steps each after two warm-up steps: the LU path's
median, the reuse path's mean (its refactorisations included), LUs per
step and FGMRES iterations per solve, and max |U_reuse − U_LU|.

Reported: medians of the LU path and the bare LU; for the reuse path the
MEAN over the phases (the refactorising phase included, i.e. the amortised
cost) and its median; the ratio "steady phase / bare LU" is the reuse mean
over the bare-LU median.  Also |U_reuse − U_LU| [λ/T] at every measured
phase, and the bound ‖A⁻ᵀ e_U‖₂ ‖b‖₂ rtol of ``linsolve`` at the last one.
Writes a log-log plot with N³ and N² slopes drawn.
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy.linalg as sla  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from flagenv.physics import linsolve  # noqa: E402
from flagenv.physics.bem import REUSE_MIN_UNKNOWNS, RigidBEM  # noqa: E402
from flagenv.physics.geometry import body_state  # noqa: E402
from flagenv.physics.params import SwimmerParams  # noqa: E402

SCENES = [("env", L, 16, 4) for L in (1.0, 2.0, 4.0, 6.0)] + [("big", L, 32, 7) for L in (1.0, 2.0, 3.0, 4.0, 6.0)]


def scene(L, Nm, nph):
    return SwimmerParams(A=0.05, L=L, H=0.125, Nm=Nm, n_per_hair=nph, phases=32)


def measure(p, k_phases):
    lu_solver = RigidBEM(p, reuse=False, cache_phases=False)
    re_solver = RigidBEM(p, reuse=True, cache_phases=False)
    # warm-up (numba, first factorisation): phase 0 on both
    lu_solver.solve_phase(0.0)
    re_solver.solve_phase(0.0)
    t_lu, t_re, t_bare, dU, t_sys = [], [], [], [], []
    for k in range(1, k_phases + 1):
        t = k / p.phases
        t0 = time.perf_counter()
        r_lu = lu_solver.solve_phase(t)
        t_lu.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        r_re = re_solver.solve_phase(t)
        t_re.append(time.perf_counter() - t0)
        pos, vel = body_state(p, lu_solver.topo, t)
        t0 = time.perf_counter()
        S, _, _ = lu_solver.system(pos)
        t_sys.append(time.perf_counter() - t0)
        A = S.copy()
        t0 = time.perf_counter()
        sla.lu_factor(A, overwrite_a=True, check_finite=False)
        t_bare.append(time.perf_counter() - t0)
        dU.append(abs(r_re.U - r_lu.U))
    n2 = 2 * lu_solver.topo.n_nodes
    b = np.zeros(S.shape[0])
    b[:n2] = vel.ravel()
    bound = re_solver.linear.row_bound(S, b, n2)  # ξ_0 = U is the first rigid unknown
    return {"N": lu_solver.n_unknowns, "lu": float(np.median(t_lu)), "bare": float(np.median(t_bare)),
            "reuse_mean": float(np.mean(t_re)), "reuse_median": float(np.median(t_re)),
            "dU": float(max(dU)), "bound": bound, "counters": re_solver.counters(), "system": float(np.median(t_sys))}


FSI_FM = 1.0  # the FSI scenes' flexibility number (hairs bend: Newton takes several iterations a step)


def measure_fsi(p, k_steps, warm=2):
    """One FSI step (``FlexibleFSI(p, FSI_FM, 64 steps per beat).step()``)
    on the LU path (``linear="lu"``) and on the reuse path
    (``linear="reuse"``), in alternation, after ``warm`` steps of each (the
    reuse path's first factorisation among them).  Returns the LU path's
    median, the reuse path's mean (refactorisations included) and median,
    max |U_reuse − U_LU| [λ/T] and the reuse path's work in the measured
    steps."""
    from flagenv.physics.fsi import FlexibleFSI

    lu = FlexibleFSI(p, FSI_FM, linear="lu")
    re = FlexibleFSI(p, FSI_FM, linear="reuse")
    for _ in range(warm):
        lu.step()
        re.step()
    ls = re.newton.linear
    c0 = (ls.nfactor, ls.niter, ls.nsolve, lu.newton.linear.nfactor)
    t_lu, t_re, dU = [], [], []
    for _ in range(k_steps):
        t0 = time.perf_counter()
        r_lu = lu.step()
        t_lu.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        r_re = re.step()
        t_re.append(time.perf_counter() - t0)
        dU.append(abs(r_re.U - r_lu.U))
    nsolve = ls.nsolve - c0[2]
    return {"fsi_lu": float(np.median(t_lu)), "fsi_reuse_mean": float(np.mean(t_re)),
            "fsi_reuse_median": float(np.median(t_re)), "fsi_dU": float(max(dU)),
            "fsi_lu_factor": (lu.newton.linear.nfactor - c0[3]) / k_steps,
            "fsi_reuse_factor": (ls.nfactor - c0[0]) / k_steps,
            "fsi_iters": (ls.niter - c0[1]) / max(nsolve, 1)}


def assembly_options(p, repeat=3):
    """Full assembly of G against the update from the phase 1/32 T earlier
    (``assembly_reuse``), medians of ``repeat``, and the share of the pairs
    the update integrates."""
    from flagenv.physics.assembly_reuse import ShiftReuse

    s = RigidBEM(p)
    pos0, _ = body_state(p, s.topo, 0.0)
    pos1, _ = body_state(p, s.topo, 1 / p.phases)
    G0 = s.single_layer(pos0)
    out = np.empty_like(G0)
    plan = ShiftReuse(s.topo).plan(pos0, pos1, [[1 / p.phases, 0.0]])
    args = (G0, plan.node_src, plan.col_src, plan.dirty_elems, out)
    s.single_layer(pos1, reuse=args)  # warm-up (numba)
    t_full, t_up = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        s.single_layer(pos1)
        t_full.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        s.single_layer(pos1, reuse=args)
        t_up.append(time.perf_counter() - t0)
    integrated = sum(s.quad_stats.values()) / (s.topo.n_nodes * s.topo.elems.shape[0])
    return float(np.median(t_full)), float(np.median(t_up)), integrated


def depth_table(depths=(2, 4, 8, 16), periods=2):
    """Mean reuse-path phase at L*=4, Nm=32 over ``periods`` refactorisation
    periods (max_depth + 1 phases each) for each max_depth, in alternation
    with a bare LU of the same matrix."""
    p = scene(4.0, 32, 7)
    print(f"{'max_depth':>9} {'mean phase [s]':>14} {'bare LU [s]':>11} {'ratio':>6}")
    for d in depths:
        s = RigidBEM(p, reuse=True, cache_phases=False, linear=linsolve.ReusedLU(max_depth=d))
        s.solve_phase(0.0)
        n = periods * (d + 1)
        t_re, t_bare = [], []
        for k in range(1, n + 1):
            t0 = time.perf_counter()
            s.solve_phase(k / p.phases)
            t_re.append(time.perf_counter() - t0)
            if k % (d + 1) == 1 or d >= 8 and k % 4 == 1:
                pos, _ = body_state(p, s.topo, k / p.phases)
                A = s.system(pos)[0]
                t0 = time.perf_counter()
                sla.lu_factor(A, overwrite_a=True, check_finite=False)
                t_bare.append(time.perf_counter() - t0)
        m, b = float(np.mean(t_re)), float(np.median(t_bare))
        print(f"{d:>9d} {m:>14.4f} {b:>11.4f} {m / b:>6.2f}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--phases-per-row", type=int, default=linsolve.MAX_DEPTH + 1)
    ap.add_argument("--out", default="docs/figures/scaling.png")
    ap.add_argument("--max-L", type=float, default=6.0, help="leave out scenes longer than this [λ]")
    ap.add_argument("--fsi-steps", type=int, default=4,
                    help="FSI steps per scene and path after 2 warm-up steps (0: no FSI rows)")
    ap.add_argument("--depth-table", action="store_true",
                    help="only: the steady phase at L*=4, Nm=32 against linsolve's max_depth")
    args = ap.parse_args(argv)
    if args.depth_table:
        return depth_table()
    rows = []
    # numba compiles the reuse path's kernels on first use (no cache in a
    # fresh checkout): a throwaway solver takes that out of the first row
    warm = RigidBEM(scene(1.0, 16, 4), reuse=True, cache_phases=False)
    warm.solve_phase(0.0)
    warm.solve_phase(1 / 32)
    print(f"one BLAS thread; {args.phases_per_row} phases per scene; REUSE_MIN_UNKNOWNS = {REUSE_MIN_UNKNOWNS}; "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"{'scene':>18} {'N':>6} {'LU path [s]':>11} {'reuse [s]':>10} {'(median)':>9} {'bare LU [s]':>11} "
          f"{'LU/bare':>8} {'reuse/bare':>10} {'max|dU| [λ/T]':>14} {'bound':>9}")
    for fam, L, Nm, nph in SCENES:
        if L > args.max_L:
            continue
        p = scene(L, Nm, nph)
        r = measure(p, args.phases_per_row)
        r.update(family=fam, L=L, Nm=Nm)
        rows.append(r)
        name = f"{fam} L*={L:g} Nm={Nm}"
        print(f"{name:>18} {r['N']:>6d} {r['lu']:>11.4f} {r['reuse_mean']:>10.4f} {r['reuse_median']:>9.4f} "
              f"{r['bare']:>11.4f} {r['lu'] / r['bare']:>8.2f} {r['reuse_mean'] / r['bare']:>10.2f} "
              f"{r['dU']:>14.1e} {r['bound']:>9.1e}", flush=True)
        if args.fsi_steps > 0:
            r.update(measure_fsi(p, args.fsi_steps))
            print(f"{'  FSI step':>18} {r['N']:>6d}  LU path {r['fsi_lu']:.4f} s ({r['fsi_lu_factor']:.2f} LU/step), "
                  f"reuse path {r['fsi_reuse_mean']:.4f} s mean, {r['fsi_reuse_median']:.4f} s median "
                  f"({r['fsi_reuse_factor']:.2f} LU/step, {r['fsi_iters']:.1f} FGMRES iterations/solve); "
                  f"reuse/LU {r['fsi_reuse_mean'] / r['fsi_lu']:.2f}; max|dU| {r['fsi_dU']:.1e} λ/T", flush=True)
    rows.sort(key=lambda r: r["N"])
    cross = [r["N"] for r in rows if r["reuse_mean"] < r["lu"]]
    print("crossover: the reuse path is faster than the LU path from N =", cross[0] if cross else "none measured",
          "(rows where it is:", cross, ")")
    if args.fsi_steps > 0:
        cross = [r["N"] for r in rows if r["fsi_reuse_mean"] < r["fsi_lu"]]
        print(f"FSI crossover (FSI_REUSE_MIN_UNKNOWNS = {linsolve.FSI_REUSE_MIN_UNKNOWNS}): the reuse path's step is "
              "faster from N =", cross[0] if cross else "none measured", "(rows where it is:", cross, ")")
    big = [r for r in rows if r["family"] == "big" and r["L"] == 4.0]
    if big:
        r = big[0]
        print(f"target row: steady rigid phase at L*=4, Nm=32 (N={r['N']}) / bare LU = "
              f"{r['reuse_mean'] / r['bare']:.2f} (LU path: {r['lu'] / r['bare']:.2f}); counters {r['counters']}")
        print(f"  LU path's system assembly (RigidBEM.system): {r['system']:.3f} s = {r['system'] / r['bare']:.2f}x bare LU")
        full, up, share = assembly_options(scene(4.0, 32, 7))
        print(f"  G: full assembly {full:.3f} s, update from the phase before {up:.3f} s ({up / full:.2f}x; "
              f"{100 * share:.1f} % of the target-element pairs integrated)")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    if args.out:
        plot(rows, args.out)
        print("wrote", args.out)
    return rows


def plot(rows, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    N = np.array([r["N"] for r in rows], dtype=float)
    fig, ax = plt.subplots(figsize=(6.0, 4.4))
    for key, label, mk in (("lu", "rigid phase, LU path", "o-"), ("reuse_mean", "rigid phase, reuse path (mean)", "s-"),
                           ("bare", "bare LU (scipy lu_factor)", "^-"), ("fsi_lu", "FSI step, LU path", "D--"),
                           ("fsi_reuse_mean", "FSI step, reuse path (mean)", "v--")):
        if key in rows[0]:
            ax.loglog(N, [r[key] for r in rows], mk, label=label)
    ref = rows[-1]
    xs = np.array([N.min(), N.max()])
    ax.loglog(xs, ref["bare"] * (xs / N.max()) ** 3, "k--", lw=0.8, label="slope N³")
    ax.loglog(xs, ref["reuse_mean"] * (xs / N.max()) ** 2, "k:", lw=0.8, label="slope N²")
    ax.set_xlabel("unknowns N")
    ax.set_ylabel("time per phase or step [s], one core")
    ax.set_title(f"Rigid phase and FSI step (Fm={FSI_FM:g}) against N (A*=0.05, H*=1/8)", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)


if __name__ == "__main__":
    main()
