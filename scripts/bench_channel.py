"""Cost of one phase between channel walls against the same swimmer's
free-space phase, measured in one run (issue 12: ≤ 3x at the default wall
resolution).

    python scripts/bench_channel.py [--repeats 40] [--json out.json]

Reference scene: L* = 1, H* = 1/8, Nm = 16, A* = 0.05, free mode, n/λ = 64,
4 elements per hair side.  Each timed phase assembles and factorises (no
phase cache); the wall block is factorised once per scene and its cost is
reported separately (scene set-up).  Medians, with the 10th-90th percentile:
the machines are shared and noisy.  Also: the repeated (cached) cycle.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np

from _common import ROOT  # noqa: F401  (puts the repo on sys.path)
from flagenv.physics import RigidBEM, SwimmerParams
from flagenv.physics.channel import ChannelBEM

REF = SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=16, mode="free", phases=32)
SCENES = [  # (label, W, y0, method)
    ("W=2, centre line (default: proxy)", 2.0, 0.0, "auto"),
    ("W=2, y0=0.3: gap 0.525 λ (proxy)", 2.0, 0.3, "auto"),
    ("W=1.5, centre line (proxy)", 1.5, 0.0, "auto"),
    ("W=2, centre line, direct Schur", 2.0, 0.0, "direct"),
    ("W=1.5, y0=0.4: gap 0.175 λ (proxy)", 1.5, 0.4, "auto"),
    ("W=1, y0=0.2: gap 0.125 λ (auto: direct)", 1.0, 0.2, "auto"),
]


def timed_pair(fn, ref, repeats):
    """Medians (and 10th/90th percentiles) of fn and ref, called alternately
    so that both see the same machine load."""
    ts, tr = [], []
    for k in range(repeats):
        t0 = time.perf_counter()
        fn(k)
        t1 = time.perf_counter()
        ref(k)
        t2 = time.perf_counter()
        ts.append(t1 - t0)
        tr.append(t2 - t1)
    q = lambda v: (statistics.median(v), float(np.percentile(v, 10)), float(np.percentile(v, 90)))  # noqa: E731
    return q(ts), q(tr)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=40)
    ap.add_argument("--json", default=None, help="also write the rows here")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    phases = rng.uniform(0, 1, args.repeats)

    free = RigidBEM(REF, cache_phases=False)
    free.solve_phase(0.1)  # compile / warm up
    rows = []
    run_free = lambda k: free.solve_phase(float(phases[k]))  # noqa: E731
    for label, W, y0, method in SCENES:
        t0 = time.perf_counter()
        s = ChannelBEM(REF, W=W, y0=y0, method=method, cache_phases=False)
        setup = time.perf_counter() - t0
        s.solve_phase(0.1)
        t, tf = timed_pair(lambda k: s.solve_phase(float(phases[k])), run_free, args.repeats)
        rows.append({"scene": label, "phase_ms": t[0] * 1e3, "p10_ms": t[1] * 1e3, "p90_ms": t[2] * 1e3,
                     "free_ms": tf[0] * 1e3, "ratio": t[0] / tf[0], "setup_s": setup, "method": s.method,
                     "wall_nodes": s.walls.n_nodes, "cell_length": s.cell_length, "gap": s._gap_min,
                     "proxy": list(getattr(s, "proxy_shape", ())) if s.method == "proxy" else None})
    print(f"reference scene: L*=1, H*=1/8, Nm=16, A*=0.05, free mode, n/λ=64, n/hair=4 "
          f"(cores: {os.cpu_count()}, load average {os.getloadavg()[0]:.2f})")
    print("| scene | method | wall nodes | phase (ms) | free-space phase (ms) | ratio | scene set-up (s) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['scene']} | {r['method']} | {r['wall_nodes']} | {r['phase_ms']:.2f} "
              f"[{r['p10_ms']:.2f}–{r['p90_ms']:.2f}] | {r['free_ms']:.2f} | {r['ratio']:.2f} | {r['setup_s']:.2f} |")
    print("medians [10th–90th percentile]; the free-space phase is timed alternately with each row's")
    # phase cache at fixed (y0, θ): the second cycle is triangular solves only
    s = ChannelBEM(REF, W=2.0, y0=0.3, theta=0.1)
    t0 = time.perf_counter()
    s.cycle()
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    s.cycle()
    again = time.perf_counter() - t0
    print(f"phase cache ({REF.phases} phases, W=2, y0=0.3, theta=0.1): first cycle {first * 1e3:.0f} ms, "
          f"repeated {again * 1e3:.1f} ms ({first / again:.0f}x)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows, "cache": {"first_s": first, "again_s": again}, "cores": os.cpu_count(),
                       "load": os.getloadavg()[0]}, fh, indent=1)


if __name__ == "__main__":
    main()
