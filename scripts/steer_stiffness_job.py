"""Train and evaluate PPO on Navigate in the stiffness mode, with a trajectory figure.

    OMP_NUM_THREADS=1 python scripts/steer_stiffness_job.py                  # 1M steps, 50 held-out seeds
    python scripts/steer_stiffness_job.py --model runs/steer_stiffness/ppo    # evaluate a trained run

``flagenv/Navigate-v0`` with ``action_mode="stiffness"`` (each row's rigidity
at the fixed height H = 1/8, ``MultiDiscrete([5, 5])``, fidelity
"quasistatic": the channel stiffness model).  It:

1. trains one PPO run with ``agents.train.train`` and the YAML entry
   ``flagenv/Navigate-v0:stiffness`` (``agents/hyperparams/ppo.yml``;
   ``--timesteps`` steps, one torch thread, envs ``--seed`` · 1000 + k as
   the protocol's run ``--seed``);
2. evaluates it (deterministic policy, its training discount), the
   stiffness steerer (``agents.steer_baselines.StiffnessSteerer``) and random
   under the protocol (``agents.protocol.run_protocol``: the held-out seeds
   100 000.., per-seed scores of the unshaped return between the idle
   return and the best controller's, IQM, P(PPO beats the steerer)); one
   run, so PPO's interval is over seeds (``scripts/benchmark.py --tasks
   navigate-stiffness --train-runs N`` gives the N-run table);
3. writes ``results.md`` and ``results.json`` into ``--out`` and the x–y
   paths of PPO and the steerer on the first three seeds to ``--figure``
   (``scripts/steer_job.trajectory_figure``).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("OMP_NUM_THREADS", "1")

ENV_ID = "flagenv/Navigate-v0"


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--timesteps", type=int, default=1_000_000, help="PPO steps")
    p.add_argument("--episodes", type=int, default=50, help="held-out evaluation episodes")
    p.add_argument("--seed", type=int, default=0, help="the run's seed (envs seed·1000 + k)")
    p.add_argument("--n-envs", type=int, default=None, help="training envs (default: the YAML's)")
    p.add_argument("--model", default=None, help="evaluate this trained run (a run directory) instead of training")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    p.add_argument("--out", default="runs/steer_stiffness")
    p.add_argument("--figure", default=None, help="trajectory figure (default: --out/trajectories_stiffness.png)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    a = parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from agents import protocol
    from agents.evaluate import make_env
    from agents.steer_baselines import RandomPolicy, StiffnessSteerer
    from agents.steer_eval import rollout_2d
    from agents.train import TrainedAgent, load_hyperparams, train
    from steer_job import trajectory_figure  # scripts/ is on sys.path (the script's folder)

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python scripts/steer_stiffness_job.py " + " ".join(argv if argv is not None else sys.argv[1:])
    commit0 = protocol.provenance(cmd)["commit"]
    t0 = time.time()
    if a.model is None:
        run_dir = out / "ppo"
        train(ENV_ID, "ppo", a.timesteps, run_dir, seed=a.seed, env_seed=protocol.train_env_seed(a.seed),
              mode="stiffness", n_envs=a.n_envs, eval_freq=max(10_000, a.timesteps // 10), n_eval_episodes=5,
              save_freq=10**12, progress=False)
    else:
        run_dir = Path(a.model)
    t_train = time.time() - t0
    cfg = json.loads((run_dir / "config.json").read_text())
    if cfg["env_id"] != ENV_ID or cfg.get("env_kwargs", {}).get("action_mode") != "stiffness":
        raise SystemExit(f"--model {run_dir} is not a {ENV_ID} stiffness-mode run")
    agent = TrainedAgent(run_dir)
    agent.name = "ppo"
    gamma = load_hyperparams("ppo", ENV_ID, mode="stiffness")["gamma"]
    ekw = protocol.eval_env_kwargs(agent, {"action_mode": "stiffness", "gamma": gamma})
    design = make_env(ENV_ID, "quasistatic", ekw)
    ctrls = {"ppo": agent, "stiffness": StiffnessSteerer(design), "random": RandomPolicy(design)}
    t1 = time.time()
    res = protocol.run_protocol(ENV_ID, ctrls, a.episodes, ekw, fidelity="quasistatic")
    summ, ref = protocol.summarise_best_heuristic(res, ["stiffness"], a.reps)
    t_eval = time.time() - t1
    # the paths on the first three held-out seeds
    raw = {k: [rollout_2d(design, c, s, record=True) for s in res["seeds"][:3]] for k, c in ctrls.items()
           if k != "random"}
    fig = Path(a.figure) if a.figure else out / "trajectories_stiffness.png"
    fig.parent.mkdir(parents=True, exist_ok=True)
    geometry = {k: v for k, v in ekw.items() if k != "action_mode"}  # the figure reads the channel from the env
    trajectory_figure({"env_id": ENV_ID, "fidelity": "stiffness mode, quasistatic", "env_kwargs": geometry,
                       "episodes_raw": raw}, fig)
    wall = time.time() - t0
    prov = protocol.provenance(cmd, seeds=[protocol.EVAL_SEED0, protocol.EVAL_SEED0 + a.episodes - 1],
                               extra={"wall_s": wall, "train_wall_s": t_train, "eval_wall_s": t_eval,
                                      "loadavg_end": os.getloadavg(), "cpus": os.cpu_count(),
                                      "commit_at_start": commit0})
    md = [f"Command: `{cmd.strip()}`; commit {commit0[:10]}" + (" (with local changes)" if prov["local_changes"]
                                                               else "")
          + f"; {wall:.0f} s on {prov['cpus']} cores ({t_train:.0f} s training, {t_eval:.0f} s evaluation).  "
          f"Figure: `{fig}`.", "",
          protocol.markdown_protocol(res, summ, "Navigate, stiffness mode", reference=ref), "",
          f"PPO: one run of {cfg['num_timesteps']} steps (seed {a.seed}, envs {cfg.get('env_seeds')}); its interval "
          "is over seeds."]
    (out / "results.md").write_text("\n".join(md) + "\n")
    (out / "results.json").write_text(json.dumps({"provenance": prov, "reference": ref, "run": str(run_dir),
                                                  "summary": summ, "episodes": res["episodes"]},
                                                 indent=1, default=float))
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
