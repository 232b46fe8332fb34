"""Speed of the 2-D steering envs (issue 13 s.4), and the bem cache's bin error.

    OMP_NUM_THREADS=1 python scripts/bench_env_2d.py                 # everything, JSON to stdout
    OMP_NUM_THREADS=1 python scripts/bench_env_2d.py --skip-bem      # surrogate only
    OMP_NUM_THREADS=1 python scripts/bench_env_2d.py --out runs/bench_env_2d.json

- surrogate, single env: env.step with pre-drawn random actions (steps/s),
  Navigate and Transit, discrete; TimeLimit wrapper included (gymnasium.make);
- surrogate, vector entry point: num_envs (default 1024) envs per call,
  env-steps/s = num_envs × calls / s, the median of ``--repeats`` runs of
  ``--calls`` calls (each run's value is kept);
- bem: steps/s with a cold cache (every step may solve) and warm (the same
  episode replayed: every bin cached), and the bin error: the binned answer
  against an unbinned solve at random poses (max |ΔU|, |ΔV| [λ/T], |ΔΩ| [rad/T]).

Timings depend on the machine's load: the script records os.getloadavg().
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from flagenv.envs.register_2d import register_2d  # noqa: E402


def bench_single(env_id: str, steps: int, seed: int = 0, **kw) -> dict:
    env = gym.make(env_id, **kw)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    acts = [np.asarray(a) for a in rng.integers(0, 3, (steps, 2))]
    resets = 0
    t0 = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
            resets += 1
    wall = time.perf_counter() - t0
    return {"id": env_id, "kwargs": kw, "steps": steps, "resets": resets, "wall_s": round(wall, 3),
            "steps_per_s": round(steps / wall)}


def bench_vector(env_id: str, num_envs: int, calls: int, repeats: int = 5, seed: int = 0, **kw) -> dict:
    vec = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kw)
    vec.reset(seed=seed)
    rng = np.random.default_rng(seed)
    acts = [rng.integers(0, 3, (num_envs, 2)) for _ in range(min(calls, 64))]
    vec.step(acts[0])  # warm-up
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(calls):
            vec.step(acts[k % len(acts)])
        walls.append(time.perf_counter() - t0)
    vec.close()
    wall = float(np.median(walls))
    return {"id": env_id, "num_envs": num_envs, "calls": calls, "repeats": repeats, "wall_s": round(wall, 3),
            "env_steps_per_s": round(num_envs * calls / wall),
            "env_steps_per_s_runs": [round(num_envs * calls / w) for w in walls]}


def bench_bem(steps: int, seed: int = 0) -> dict:
    env = gym.make("flagenv/Navigate-v0", fidelity="bem")
    rng = np.random.default_rng(seed)
    acts = [np.asarray(a) for a in rng.integers(0, 3, (steps, 2))]
    out = {}
    for phase in ("cold", "warm"):
        env.reset(seed=seed)
        model = env.unwrapped.model
        s0 = model.solves
        t0 = time.perf_counter()
        for a in acts:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                break
        wall = time.perf_counter() - t0
        out[phase] = {"steps": steps, "wall_s": round(wall, 2), "steps_per_s": round(steps / wall, 3),
                      "solves": model.solves - s0}
    out["bins"] = env.unwrapped.model.stats()["bins"]
    return out


def bin_error(n: int, seed: int = 1) -> dict:
    """The bem cache's answer (solve at the bin's centre) against the solve
    at the pose itself, at ``n`` random poses and rows (channel map's domain)."""
    from flagenv.envs.steer_model import BEMModel, _fold1
    from flagenv.fidelity import channel_map as CM

    m = BEMModel()
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        ht, hb = (float(v) for v in rng.uniform(0, 0.125, 2))
        th = float(rng.uniform(-np.pi, np.pi))
        yf_max = float(CM.y_max({**m._window.map.fixed}, _fold1(0.0, th)[1]))
        y = float(rng.uniform(-yf_max, yf_max))
        binned = m.velocity(ht, hb, y, th)
        yf, tf = _fold1(y, th)
        exact = CM.solve_point(m.fixed, {"H_top": ht, "H_bottom": hb, "y0_over_W": yf / m.W, "theta": tf})
        ex = [float(np.mean(exact[f])) for f in ("U_t", "V_t", "Omega_t")]
        rows.append({"pose": [y, th], "rows": [ht, hb], "abs_err": [abs(b - e) for b, e in zip(binned[:3], ex)],
                     "exact": ex})
    err = np.array([r["abs_err"] for r in rows])
    return {"count": n, "max_abs_err_U": float(err[:, 0].max()), "max_abs_err_V": float(err[:, 1].max()),
            "max_abs_err_Omega": float(err[:, 2].max()), "median_abs_err_Omega": float(np.median(err[:, 2])),
            "bins": m.stats()["bins"], "per_point": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=50000, help="single-env steps")
    ap.add_argument("--num-envs", type=int, default=1024)
    ap.add_argument("--calls", type=int, default=300, help="vector steps per run")
    ap.add_argument("--repeats", type=int, default=5, help="vector runs (the median is reported)")
    ap.add_argument("--bem-steps", type=int, default=20)
    ap.add_argument("--bin-points", type=int, default=6, help="poses for the bem bin error (0: skip)")
    ap.add_argument("--skip-bem", action="store_true")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    register_2d()
    res = {"loadavg_before": os.getloadavg(), "cpu_count": os.cpu_count(),
           "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS")}
    res["single"] = [bench_single("flagenv/Navigate-v0", args.steps),
                     bench_single("flagenv/Transit-v0", args.steps),
                     bench_single("flagenv/Navigate-v0", args.steps, walls="free")]
    res["vector"] = [bench_vector("flagenv/Navigate-v0", args.num_envs, args.calls, args.repeats),
                     bench_vector("flagenv/Transit-v0", args.num_envs, args.calls, args.repeats)]
    if not args.skip_bem:
        res["bem"] = bench_bem(args.bem_steps)
        if args.bin_points:
            res["bem_bin_error"] = bin_error(args.bin_points)
    res["loadavg_after"] = os.getloadavg()
    text = json.dumps(res, indent=1)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
