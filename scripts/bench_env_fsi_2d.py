"""Speed of the 2-D stiffness mode at fidelity "fsi" (FlexibleFSI in the
channel in the loop, flagenv/envs/fsi_pose_model.py) on the environments'
swimmer (A* = 0.05, L* = 1, Nm = 16, H* = 1/8, 64 elements per λ, 4 per
hair), Navigate-v0, ``beats_per_step`` = 2 (two substeps of one beat).

    python scripts/bench_env_fsi_2d.py [--steps 6] [--steps-per-cycle 64] [--seed 0]

Prints the reset's cost (the settled gait solved: a cache miss; then a
second reset in the same pose bucket: a hit), the wall time of each control
step split into the move (a new channel operator at the step's pose,
``FlexibleFSI.moved``) and the FSI steps, their medians, and control steps/s
(1 / the median step).  One thread (BLAS and numba)."""
from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import json
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import gymnasium as gym  # noqa: E402

import flagenv  # noqa: E402,F401


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--steps-per-cycle", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pose", type=float, nargs=3, default=(2.0, 0.2, 0.3), help="start (x, y [λ], θ [rad])")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    env = gym.make("flagenv/Navigate-v0", action_mode="stiffness", fidelity="fsi",
                   fsi_options={"steps_per_cycle": a.steps_per_cycle}).unwrapped
    m = env.model
    out = {"steps_per_cycle": a.steps_per_cycle, "beats_per_step": env.step_beats, "n_substeps": env.n_substeps}
    t0 = time.perf_counter()
    env.reset(seed=a.seed, options={"start_pose": tuple(a.pose)})
    out["reset_miss_s"] = time.perf_counter() - t0
    x, y, th = a.pose
    t0 = time.perf_counter()
    env.reset(seed=a.seed, options={"start_pose": (x + 0.5, y + 0.01, th + 0.01)})
    out["reset_hit_s"] = time.perf_counter() - t0
    print(f"reset: settled gait solved {out['reset_miss_s']:.2f} s; from the cache {out['reset_hit_s']:.2f} s",
          flush=True)
    rows = []
    for k in range(a.steps):
        s0 = dict(m.stats())
        t0 = time.perf_counter()
        _, _, term, trunc, info = env.step(env.action_space.sample())
        wall = time.perf_counter() - t0
        s1 = m.stats()
        r = {"wall_s": wall, "move_s": s1["move_wall_s"] - s0["move_wall_s"],
             "fsi_s": (s1["fsi_wall_s"] - s0["fsi_wall_s"]) - (s1["move_wall_s"] - s0["move_wall_s"]),
             "fsi_steps": s1["fsi_steps"] - s0["fsi_steps"], "U": info["U"], "Omega": info["Omega"],
             "pose": info["pose"], "operator": getattr(m.solver.bem, "method", None)}
        rows.append(r)
        print(f"step {k}: {wall:.2f} s (move {r['move_s']:.2f} s, {r['fsi_steps']} FSI steps {r['fsi_s']:.2f} s, "
              f"operator {r['operator']}), U = {info['U']:.5f} λ/T, Omega = {info['Omega']:.5f} rad/T", flush=True)
        if term or trunc:
            break
    med = statistics.median(r["wall_s"] for r in rows)
    out.update(steps=rows, median_step_s=med, median_move_s=statistics.median(r["move_s"] for r in rows),
               median_fsi_s=statistics.median(r["fsi_s"] for r in rows), control_steps_per_s=1.0 / med)
    print(f"median control step {med:.2f} s (move {out['median_move_s']:.2f} s, FSI {out['median_fsi_s']:.2f} s): "
          f"{1.0 / med:.3f} control steps/s at {env.step_beats:g} beats a step, {a.steps_per_cycle} FSI steps a beat",
          flush=True)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
