"""Plain stable-baselines3 on flagenv/Reach-v0, as a new user would run it.

    python scripts/bench_plain_sb3.py                    # 4x20k, 8x50k, 8x100k; 3 seeds; 20 episodes
    python scripts/bench_plain_sb3.py --quick            # 4x20k, 8x50k; 2 seeds; 10 episodes
    python scripts/bench_plain_sb3.py --budgets 8x100000 --seeds 5 --episodes 50
    python scripts/bench_plain_sb3.py --threads-compare  # also 4x20k with torch's default threads
    python scripts/bench_plain_sb3.py --json out.json

What it runs, per budget (n_envs x total timesteps) and training seed:

    venv = make_vec_env("flagenv/Reach-v0", n_envs, seed=seed)
    PPO("MlpPolicy", venv, seed=seed, device="cpu").learn(timesteps)

no VecNormalize, no wrappers, the default hyper-parameters (n_steps=2048
per env, so a budget runs whole rollouts: 4 x 20k runs 24,576 steps, shown
in brackets), torch pinned to one thread.  Each model is then run deterministically on the same held-out
episodes (reset seeds 1_000_000, 1_000_001, ...); an episode succeeds when
its last ``info["is_success"]`` is true.  The table gives the success rate
of every seed, their median, and the median training wall time.  The load
average is printed before and after, since the wall times depend on it.

The point is learnability: a change to the observations or rewards that
makes plain PPO need more steps shows up here.  The project's own trainer
(``flagenv train``, agents/hyperparams/ppo.yml) normalises observations and
is measured elsewhere.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402

TORCH_DEFAULT_THREADS = torch.get_num_threads()  # before anything pins it

ENV_ID = "flagenv/Reach-v0"
EVAL_SEED0 = 1_000_000
BUDGETS = ((4, 20_000), (8, 50_000), (8, 100_000))
QUICK_BUDGETS = ((4, 20_000), (8, 50_000))


def train_plain(n_envs: int, timesteps: int, seed: int = 0, threads: int | None = 1, env_id: str = ENV_ID):
    """Default PPO on a plain ``make_vec_env``; returns (model, wall seconds).
    ``threads=None`` leaves torch at its default thread count."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    import flagenv  # noqa: F401  (registers the ids)

    torch.set_num_threads(TORCH_DEFAULT_THREADS if threads is None else int(threads))
    t0 = time.perf_counter()
    venv = make_vec_env(env_id, n_envs=n_envs, seed=seed)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=timesteps)
    wall = time.perf_counter() - t0
    venv.close()
    torch.set_num_threads(1)
    return model, wall


def success_rate(model, episodes: int = 20, seed0: int = EVAL_SEED0, env_id: str = ENV_ID) -> float:
    """Fraction of ``episodes`` held-out episodes (reset seeds seed0, seed0+1, ...)
    whose last ``info["is_success"]`` is true, acting deterministically."""
    import gymnasium as gym

    import flagenv  # noqa: F401

    env = gym.make(env_id)
    wins = 0
    for i in range(episodes):
        obs, info = env.reset(seed=seed0 + i)
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, info = env.step(action)
            done = term or trunc
        wins += bool(info.get("is_success", False))
    env.close()
    return wins / episodes


def measure(budgets, seeds: int = 3, episodes: int = 20, env_id: str = ENV_ID, log=print) -> list[dict]:
    """One row per budget: the success rate and wall time of every seed, and their medians."""
    rows = []
    for n_envs, steps in budgets:
        rates, walls = [], []
        for seed in range(seeds):
            model, wall = train_plain(n_envs, steps, seed, env_id=env_id)
            rates.append(success_rate(model, episodes, env_id=env_id))
            walls.append(wall)
            ran = int(model.num_timesteps)  # whole rollouts of n_steps=2048 per env: 4 x 20k runs 24,576
            log(f"  {n_envs} envs x {steps} steps, seed {seed}: success {rates[-1]:.2f}, {wall:.1f} s")
        rows.append({"n_envs": n_envs, "timesteps": steps, "steps_run": ran, "seeds": seeds, "episodes": episodes,
                     "success": rates, "median_success": statistics.median(rates), "wall_s": walls,
                     "median_wall_s": statistics.median(walls)})
    return rows


def threads_compare(n_envs: int = 4, timesteps: int = 20_000, seed: int = 0, env_id: str = ENV_ID) -> dict:
    """Training wall time of one budget with one torch thread and with torch's default."""
    _, one = train_plain(n_envs, timesteps, seed, threads=1, env_id=env_id)
    _, default = train_plain(n_envs, timesteps, seed, threads=None, env_id=env_id)
    return {"n_envs": n_envs, "timesteps": timesteps, "default_threads": TORCH_DEFAULT_THREADS,
            "wall_s_1_thread": one, "wall_s_default_threads": default, "ratio": default / one}


def markdown(rows: list[dict]) -> str:
    lines = ["| n_envs | timesteps (run) | success per seed | median success | median train wall [s] |",
             "|---:|---:|---|---:|---:|"]
    for r in rows:
        per = ", ".join(f"{s:.2f}" for s in r["success"])
        lines.append(f"| {r['n_envs']} | {r['timesteps']:,} ({r['steps_run']:,}) | {per} | {r['median_success']:.2f} | "
                     f"{r['median_wall_s']:.1f} |")
    return "\n".join(lines)


def _budget(spec: str):
    n, steps = spec.lower().split("x")
    return int(n), int(float(steps))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--budgets", default=None, help="comma-separated NxSTEPS, e.g. 4x20000,8x100000")
    ap.add_argument("--seeds", type=int, default=None, help="training seeds per budget (default 3; --quick 2)")
    ap.add_argument("--episodes", type=int, default=None, help="held-out episodes per model (default 20; --quick 10)")
    ap.add_argument("--quick", action="store_true", help="4x20k and 8x50k, 2 seeds, 10 episodes")
    ap.add_argument("--threads-compare", action="store_true",
                    help="also time 4 envs x 20k steps with torch's default threads against one thread")
    ap.add_argument("--json", default=None, help="also write the results here")
    args = ap.parse_args(argv)
    budgets = ([_budget(s) for s in args.budgets.split(",") if s] if args.budgets
               else QUICK_BUDGETS if args.quick else BUDGETS)
    seeds = args.seeds or (2 if args.quick else 3)
    episodes = args.episodes or (10 if args.quick else 20)

    import stable_baselines3

    load0 = os.getloadavg()
    print(f"# plain SB3 PPO on {ENV_ID}: torch {torch.__version__}, stable-baselines3 {stable_baselines3.__version__}, "
          f"{os.cpu_count()} CPUs ({platform.processor() or platform.machine()}), torch default threads "
          f"{TORCH_DEFAULT_THREADS}; load average {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}", flush=True)
    t0 = time.perf_counter()
    rows = measure(budgets, seeds, episodes, log=lambda s: print(s, file=sys.stderr, flush=True))
    cmp = threads_compare() if args.threads_compare else None
    load1 = os.getloadavg()
    print()
    print(markdown(rows))
    if cmp:
        print(f"\ntorch threads, {cmp['n_envs']} envs x {cmp['timesteps']:,} steps: 1 thread {cmp['wall_s_1_thread']:.1f} s, "
              f"default ({cmp['default_threads']}) {cmp['wall_s_default_threads']:.1f} s: {cmp['ratio']:.1f}x")
    print(f"\n{seeds} training seeds x {episodes} held-out episodes per budget; success = last info['is_success']; "
          f"load average before {load0[0]:.2f}, after {load1[0]:.2f} (1 min); total {time.perf_counter() - t0:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps({"env_id": ENV_ID, "rows": rows, "threads_compare": cmp,
                                               "loadavg_before": load0, "loadavg_after": load1,
                                               "torch": torch.__version__, "sb3": stable_baselines3.__version__,
                                               "cpus": os.cpu_count()}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
