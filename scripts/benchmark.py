"""The 2-D agent tables under the evaluation protocol (agents/protocol.py).

    OMP_NUM_THREADS=1 python scripts/benchmark.py                       # heuristics only (no training, ~2 min)
    OMP_NUM_THREADS=1 python scripts/benchmark.py --tasks navigate --train-runs 5 --timesteps 1000000

Per task (Navigate; Transit at each flow speed) every controller runs the
same ``--episodes`` held-out seeds (100 000..) at the surrogate, a trained
run with its deterministic policy, on the discount it trained with (the
YAML's, 0.995).  Controllers: the pivot steerer (the strong heuristic,
``agents.steer_baselines.PivotSteerer``), pursuit (the naive baseline),
random, with ``--lanes`` the pivot steerer aimed at lanes off the axis
(Transit; ``agents.steer_baselines.LaneSteerer``), and, with
``--train-runs N``, N PPO runs trained one after another
(seed S = base + i, envs S·1000 + k; ``--timesteps`` steps each).
P(run beats the best heuristic) is against the hand-written rule with the
highest IQM (``protocol.summarise_best_heuristic``).  Writes
``--out``/benchmark.md and benchmark.json (tables, the per-seed scores,
provenance: commit, versions, command, seeds) and the performance-profile
figure ``--figure``.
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

TASKS = {"navigate": ("flagenv/Navigate-v0", {}), "transit-0.005": ("flagenv/Transit-v0", {"flow_speed": -0.005}),
         "transit-0.02": ("flagenv/Transit-v0", {"flow_speed": -0.02}),
         "navigate-stiffness": ("flagenv/Navigate-v0", {"action_mode": "stiffness"})}


def task_of(tag: str):
    """(env id, env kwargs) of a task tag: ``navigate``, or ``transit<u_c>`` (``transit-0.04``: u_c = −0.04 λ/T)."""
    if tag in TASKS:
        return TASKS[tag]
    if tag.startswith("transit"):
        return "flagenv/Transit-v0", {"flow_speed": float(tag[len("transit"):])}
    raise SystemExit(f"unknown task {tag!r}: navigate or transit<u_c>, e.g. transit-0.02")


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--tasks", default="navigate,transit-0.005,transit-0.02",
                   help="comma-separated: navigate, navigate-stiffness, transit<u_c> [λ/T]")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--train-runs", type=int, default=0, help="PPO runs per task (0: heuristics only)")
    p.add_argument("--timesteps", type=int, default=1_000_000, help="PPO steps per run")
    p.add_argument("--n-envs", type=int, default=None)
    p.add_argument("--base-seed", type=int, default=0)
    p.add_argument("--reuse", action="store_true", help="reuse runs already trained in --out")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    p.add_argument("--lanes", default="", help="Transit: comma-separated lanes frac (of W/2) for LaneSteerer rows")
    p.add_argument("--out", default="runs/benchmark")
    p.add_argument("--figure", default=None, help="performance-profile figure (default: --out/profiles.png)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    a = parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from agents import protocol
    from agents.evaluate import make_env
    from agents.steer_baselines import LaneSteerer, RandomPolicy, StiffnessSteerer, steer_baselines
    from agents.train import load_hyperparams

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python scripts/benchmark.py " + " ".join(argv if argv is not None else sys.argv[1:])
    t_all = time.time()
    load0 = os.getloadavg()
    commit0 = protocol.provenance(cmd)["commit"]  # the code this run imported (later commits do not change it)
    md, rec, summaries = [], {}, {}
    for tag in a.tasks.split(","):
        env_id, kw = task_of(tag)
        mode = kw.get("action_mode")  # the stiffness mode: its YAML entry, fidelity and heuristics
        gamma = load_hyperparams("ppo", env_id, mode=mode).get("gamma", 0.99)
        ekw = {**kw, "gamma": gamma}
        ctrls = {}
        train_rec = []
        if a.train_runs > 0:
            ctrls["ppo"], train_rec = protocol.train_runs(
                env_id, a.train_runs, a.timesteps, out, f"ppo_{tag}", base_seed=a.base_seed, env_kwargs=kw,
                reuse=a.reuse, n_envs=a.n_envs, eval_freq=max(10_000, a.timesteps // 10), n_eval_episodes=5,
                mode=mode)
        fid = protocol.idle_fidelity(kw, env_id)  # "surrogate"; the stiffness mode's "quasistatic"
        design = make_env(env_id, fid, ekw)
        ctrls.update(steer_baselines(design, strong=True) if mode is None
                     else {"stiffness": StiffnessSteerer(design), "random": RandomPolicy(design)})
        if a.lanes and env_id.startswith("flagenv/Transit"):
            for f in a.lanes.split(","):
                lane = LaneSteerer(design, frac=float(f))
                ctrls[lane.name] = lane
        t0 = time.time()
        res = protocol.run_protocol(env_id, ctrls, a.episodes, ekw, fidelity=fid)
        heur = [k for k in ctrls if k != "ppo" and k != "random"]  # the hand-written rules; P(run beats the best)
        summ, ref = protocol.summarise_best_heuristic(res, heur, a.reps)
        title = ("Navigate" + (f", {mode} mode" if mode else "") if env_id.startswith("flagenv/Navigate")
                 else f"Transit, u_c = {kw['flow_speed']:+g} λ/T")
        summaries[title] = summ
        md += [f"### {title}", "", protocol.markdown_protocol(res, summ, title, reference=ref), ""]
        if train_rec:
            md += [f"PPO: {len(train_rec)} runs of {train_rec[0]['timesteps']} steps (seeds "
                   f"{[r['seed'] for r in train_rec]}, envs S·1000 + k), {sum(r['wall_s'] for r in train_rec):.0f} s "
                   "of training.", ""]
        rec[tag] = {"env_id": env_id, "env_kwargs": ekw, "train": train_rec, "reference": ref,
                    "eval_wall_s": time.time() - t0,
                    "summary": summ, "episodes": res["episodes"]}
    fig = Path(a.figure) if a.figure else out / "profiles.png"
    fig.parent.mkdir(parents=True, exist_ok=True)
    protocol.profile_figure(summaries, fig)
    prov = protocol.provenance(cmd, seeds=[protocol.EVAL_SEED0, protocol.EVAL_SEED0 + a.episodes - 1],
                               extra={"wall_s": time.time() - t_all, "loadavg_start": load0,
                                      "loadavg_end": os.getloadavg(), "cpus": os.cpu_count(),
                                      "commit_at_start": commit0})
    head = [f"Command: `{cmd.strip()}`; commit {commit0[:10]}"
            + ("" if prov["commit"] == commit0 else f" (at the end {prov['commit'][:10]})")
            + (" (with local changes)" if prov["local_changes"] else "") + f"; {prov['wall_s']:.0f} s on "
            f"{prov['cpus']} cores (load {load0[0]:.1f} at the start).  Figure: `{fig}`.", ""]
    (out / "benchmark.md").write_text("\n".join(head + md) + "\n")
    (out / "benchmark.json").write_text(json.dumps({"provenance": prov, "tasks": rec}, indent=1, default=float))
    print("\n".join(head + md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
