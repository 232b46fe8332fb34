"""What loading a trained run without its VecNormalize statistics costs.

    python scripts/check_loading.py [--run runs/main] [--episodes 20]

Loads ``RUN/model.zip`` with ``PPO.load`` and runs it on held-out seeds
(100000, 100001, ...) twice: with the frozen observation statistics of
``RUN/vecnormalize.pkl`` (``VecNormalize.load``, training off), and on the raw
observations, as a user who forgets the statistics would.  Prints the success
count of each.  ``python scripts/main_job.py`` writes ``runs/main``.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def successes(run: Path, episodes: int, normalised: bool) -> int:
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    import flagenv  # noqa: F401  (registers the ids)

    cfg = json.loads((run / "config.json").read_text())
    model = PPO.load(str(run / "model.zip"), device="cpu")
    won = 0
    for i in range(episodes):
        venv = make_vec_env(cfg["env_id"], n_envs=1, seed=100_000 + i, env_kwargs=cfg.get("env_kwargs") or {})
        if normalised:
            venv = VecNormalize.load(str(run / "vecnormalize.pkl"), venv)
            venv.training, venv.norm_reward = False, False
        obs, dones, infos = venv.reset(), [False], [{}]
        while not dones[0]:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, dones, infos = venv.step(action)
        won += bool(infos[0].get("is_success"))
        venv.close()
    return won


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", default="runs/main")
    ap.add_argument("--episodes", type=int, default=20)
    args = ap.parse_args(argv)
    run = Path(args.run)
    if not (run / "model.zip").exists() or not (run / "vecnormalize.pkl").exists():
        print(f"check_loading: error: {run} has no model.zip and vecnormalize.pkl (run scripts/main_job.py)",
              file=sys.stderr)
        return 2
    import torch

    torch.set_num_threads(1)
    with_stats = successes(run, args.episodes, True)
    without = successes(run, args.episodes, False)
    print("| loading | successes |\n|---|---|")
    print(f"| PPO.load + VecNormalize.load (frozen) | {with_stats}/{args.episodes} |")
    print(f"| PPO.load alone (raw observations) | {without}/{args.episodes} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
