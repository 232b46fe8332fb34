"""Benchmark one rigid-hair BEM phase (assemble + factorise + solve) on the
reference scene, against a bare LU of the same matrix.

    python scripts/bench_core.py [--repeats 200]

Reference scene (issue 2): L* = 1, Nm = 16, H* = 1/8, A* = 0.05, paper mode,
finite domain, default resolution.  Prints medians (these machines are noisy)
and the ratio phase / bare LU.
"""
from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import scipy.linalg as sla

from _common import ROOT  # noqa: F401  (puts the repo on sys.path)
from flagenv.physics import RigidBEM, SwimmerParams
from flagenv.physics.bem import blas_threads
from flagenv.physics.geometry import body_state


def median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), np.percentile(ts, 10), np.percentile(ts, 90)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    rows = []
    for domain in ("finite", "periodic"):
        p = SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=16, domain=domain)
        s = RigidBEM(p, cache_phases=False)  # every timed phase assembles and factorises
        s.solve_phase(0.1)  # compile / warm up
        ts = iter(np.random.default_rng(0).uniform(0, 1, args.repeats * 4))
        pos, _ = body_state(p, s.topo, 0.1)
        S, _, _ = s.system(pos)
        t_phase = median_time(lambda: s.solve_phase(float(next(ts))), args.repeats)
        t_asm = median_time(lambda: s.single_layer(pos), args.repeats)
        def lu():
            with blas_threads(S.shape[0]):  # the same threading the solver uses
                sla.lu_factor(S, check_finite=False)

        t_lu = median_time(lu, args.repeats)
        s_np = RigidBEM(p, backend="numpy")
        t_np = median_time(lambda: s_np.single_layer(pos), max(5, args.repeats // 20))
        rows.append((domain, S.shape[0], t_phase, t_asm, t_np, t_lu))
    print(f"reference scene: L*=1, Nm=16, H*=1/8, A*=0.05, n/λ=64, n/hair=4  "
          f"(cores: {os.cpu_count()}, load average {os.getloadavg()[0]:.2f})")
    print("| domain | unknowns | phase (ms) | assembly, numba (ms) | assembly, numpy (ms) | bare LU (ms) | phase / LU |")
    print("|---|---|---|---|---|---|---|")
    for d, n, tp, ta, tn, tl in rows:
        print(f"| {d} | {n} | {tp[0]*1e3:.2f} [{tp[1]*1e3:.2f}–{tp[2]*1e3:.2f}] | {ta[0]*1e3:.2f} | {tn[0]*1e3:.1f} | "
              f"{tl[0]*1e3:.2f} | {tp[0]/tl[0]:.1f} |")
    print("medians; [10th–90th percentile]")
    # phase cache: a steady rigid gait has the same shape at the same phase of every cycle
    p = SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=16)
    first, again = [], []
    for _ in range(5):
        s = RigidBEM(p)
        t0 = time.perf_counter()
        s.cycle()
        first.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        s.cycle()
        again.append(time.perf_counter() - t0)
    f, a = statistics.median(first), statistics.median(again)
    print(f"phase cache ({p.phases} phases): first cycle {f*1e3:.1f} ms, repeated cycle {a*1e3:.2f} ms "
          f"(triangular solves only): {f/a:.0f}x")


if __name__ == "__main__":
    main()
