"""Environment throughput: steps per second, median over repeats.

    python scripts/bench_env.py                # all rows
    python scripts/bench_env.py --quick        # fewer steps and repeats
    python scripts/bench_env.py --json out.json

Rows (targets from issue 5):

* surrogate, one env through ``gymnasium.make`` (with its wrappers): ≥ 20,000 steps/s
* surrogate, raw env (``env.unwrapped``), for reference
* vector entry point, 1024 envs (``make_vec(..., "vector_entry_point")``): ≥ 1,000,000 env-steps/s
* bem with the per-hair-state cycle cache, one beat per step: ≥ 100 steps/s
  (the cache is warmed first by visiting every discrete level; the cold cost
  of one new hair state, one RigidBEM cycle, is reported separately)
* rft likewise, for reference

With ``--stiffness`` (issue 11, section 4), rows for the stiffness modes:

* transient reduced model, one env through ``gymnasium.make``, "stiffness" and "both": ≥ 20,000 steps/s
* transient, vector entry point, 1024 envs, "stiffness" (and "both", quasistatic): ≥ 1,000,000 env-steps/s
* fsi in the loop, the envs' swimmer, one beat per step: ≥ 1 step/s
  (``--fsi-steps N`` steps after a reset from the cached settled state,
  N / n_levels at each stiffness level in turn, a row per level and one for
  all; the reset is timed separately; 0 skips the rows)

Each repeat steps a fixed action sequence (levels cycled every 20 steps);
episode ends reset the env inside the timing, as in training.
"""
from __future__ import annotations

import argparse
import math
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402

import flagenv  # noqa: E402,F401


def actions_for(space, n, n_envs=None):
    """Levels cycled every 20 steps (MultiDiscrete: every component)."""
    multi = hasattr(space, "nvec")
    nvec = np.asarray(space.nvec) if multi else np.array([space.n])
    out = []
    for k in range(n):
        a = (k // 20) % nvec
        if multi:
            a = a.astype(np.int64)
            out.append(a if n_envs is None else np.tile(a, (n_envs, 1)))
        else:
            out.append(int(a[0]) if n_envs is None else np.full(n_envs, int(a[0])))
    return out


def time_single(env, n_steps, repeats, warm=0):
    acts = actions_for(env.action_space, n_steps + warm)
    rates = []
    for r in range(repeats):
        env.reset(seed=r)
        for a in acts[:warm]:
            env.step(a)
        t0 = time.perf_counter()
        for a in acts[warm:]:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        rates.append(n_steps / (time.perf_counter() - t0))
    return rates


def time_vector(n_envs, n_steps, repeats, **kwargs):
    venv = gym.make_vec("flagenv/Reach-v0", num_envs=n_envs, vectorization_mode="vector_entry_point", **kwargs)
    acts = actions_for(venv.single_action_space, n_steps, n_envs)
    rates = []
    for r in range(repeats):
        venv.reset(seed=r)
        t0 = time.perf_counter()
        for a in acts:
            venv.step(a)
        rates.append(n_envs * n_steps / (time.perf_counter() - t0))
    venv.close()
    return rates


def warm_cache(env):
    """Visit every level with the hairs settled, so that the solver rung has
    solved every hair state the timed run will meet; returns the median cold
    cost of one cycle [s]."""
    env.reset(seed=0)
    u = env.unwrapped
    t0 = time.perf_counter()
    for a in list(range(env.action_space.n)) * 2:
        for _ in range(40):
            env.step(a)
    misses = u.solver_stats()["cycles_solved"]
    return (time.perf_counter() - t0) / max(misses, 1), misses


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    ap.add_argument("--json", default=None, help="write the rows as JSON")
    ap.add_argument("--skip-solvers", action="store_true", help="surrogate rows only")
    ap.add_argument("--stiffness", action="store_true", help="the stiffness-mode rows instead (module doc)")
    ap.add_argument("--fsi-steps", type=int, default=20, help="with --stiffness: fsi-in-the-loop steps (0: skip)")
    args = ap.parse_args(argv)
    reps = 3 if args.quick else 5
    rows = []

    def add(name, rates, unit, target=None, note=""):
        med = statistics.median(rates)
        rows.append({"case": name, "median": med, "min": min(rates), "max": max(rates), "unit": unit,
                     "target": target, "meets_target": None if target is None else med >= target, "note": note})

    n = 20_000 if args.quick else 100_000
    nv = 200 if args.quick else 1000
    if args.stiffness:
        stiffness_rows(add, n, nv, reps, args.fsi_steps)
    else:
        height_rows(add, n, nv, reps, args.skip_solvers, args.quick)
    report(rows, reps, args.json)
    return 0


def stiffness_rows(add, n, nv, reps, fsi_steps):
    for mode in ("stiffness", "both"):
        add(f"transient, gym.make (wrapped), {mode}",
            time_single(gym.make("flagenv/Reach-v0", action_mode=mode), n, reps), "steps/s", 20_000)
    for fid, mode in (("transient", "stiffness"), ("transient", "both"), ("quasistatic", "stiffness")):
        add(f"{fid}, vector entry point, 1024 envs, {mode}",
            time_vector(1024, nv, reps, action_mode=mode, fidelity=fid), "env-steps/s",
            1_000_000 if fid == "transient" else None)
    if fsi_steps > 0:
        env = gym.make("flagenv/Reach-v0", action_mode="stiffness", fidelity="fsi", channel_length=1000.0)
        t0 = time.perf_counter()
        env.reset(seed=0)
        t_reset = time.perf_counter() - t0
        u = env.unwrapped
        n_lev = env.action_space.n
        per_level = max(1, fsi_steps // n_lev)
        walls = {}
        for level in range(n_lev):  # every stiffness level in turn, per_level steps each
            for _ in range(per_level):
                t0 = time.perf_counter()
                env.step(level)
                walls.setdefault(level, []).append(time.perf_counter() - t0)
        st = u.solver_stats()
        for level, w in walls.items():
            add(f"fsi in the loop, envs' swimmer, 1 beat/step, level {level} (Fm = {math.exp(u._S_levels[level]):.3g})",
                [1.0 / x for x in w], "steps/s", 1, note=f"{len(w)} steps at this level, after the previous level's")
        add("fsi in the loop, envs' swimmer, 1 beat/step, all levels", [st["steps_per_s"]], "steps/s", 1,
            note=f"{per_level} steps at each of {n_lev} levels in turn; reset {t_reset:.1f} s (settled state, "
                 "cached after the first run)")


def height_rows(add, n, nv, reps, skip_solvers, quick):
    add("surrogate, gym.make (wrapped)", time_single(gym.make("flagenv/Reach-v0"), n, reps), "steps/s", 20_000)
    add("surrogate, unwrapped", time_single(gym.make("flagenv/Reach-v0").unwrapped, n, reps), "steps/s")
    add("surrogate, beats_per_step=0.25 (phase-resolved)",
        time_single(gym.make("flagenv/Reach-v0", beats_per_step=0.25), n, reps), "steps/s")
    add("vector entry point, 1024 envs", time_vector(1024, nv, reps), "env-steps/s", 1_000_000)
    if not skip_solvers:
        for fid, target in (("bem", 100), ("rft", None)):
            env = gym.make("flagenv/Reach-v0", fidelity=fid)
            cold, misses = warm_cache(env)
            # the warm-up visited the settled states; keep the env (and its cache) for timing
            ns = 2000 if quick else 10_000
            add(f"{fid}, cached cycles, 1 beat/step", time_single(env, ns, reps), "steps/s", target,
                note=f"{misses} hair states solved in warm-up, {cold:.3f} s each (cold)")


def report(rows, reps, json_path):
    w = max(len(r["case"]) for r in rows)
    print(f"flagenv {flagenv.__version__}, Python {platform.python_version()}, {platform.machine()}, "
          f"numpy {np.__version__}, gymnasium {gym.__version__}; median of {reps} repeats")
    print(f"{'case':<{w}s}  {'median':>12s}  {'min':>12s}  {'max':>12s}  unit         target     ok")
    for r in rows:
        tgt = f"{r['target']:>10,.0f}" if r["target"] else " " * 10
        ok = {None: "", True: "yes", False: "NO"}[r["meets_target"]]
        num = (lambda v: f"{v:>12,.0f}") if r["median"] >= 100 else (lambda v: f"{v:>12.3g}")
        print(f"{r['case']:<{w}s}  {num(r['median'])}  {num(r['min'])}  {num(r['max'])}  "
              f"{r['unit']:<11s}  {tgt}  {ok:>3s}  {r['note']}")
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    sys.exit(main())
