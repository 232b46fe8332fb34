"""The Reach table under the evaluation protocol (agents/protocol.py), with N PPO runs, in one action mode.

    OMP_NUM_THREADS=1 python scripts/benchmark_1d.py --train-runs 5 --timesteps 200000 --out runs/benchmark_ppo_reach
    OMP_NUM_THREADS=1 python scripts/benchmark_1d.py --action-mode stiffness --train-runs 5 \
        --out runs/benchmark_ppo_reach_stiffness

flagenv/Reach-v0 in ``--action-mode`` (height: at the surrogate; stiffness
and both: at the transient model, the hairs' hidden state): N PPO runs
trained one after another (the mode's entry of agents/hyperparams/ppo.yml;
seed S = base + i, envs S·1000 + k, the EvalCallback env S·1000 + 999;
``--timesteps`` steps each, default the YAML's), then the runs, the
dynamic-programming oracle (in the stiffness modes it knows the hidden hair
state), the relay (the strong heuristic; the stiffness relay in the
stiffness modes), the bang-bang (the quasi-static bang-bang in the stiffness
modes) and random on the same ``--episodes`` held-out seeds (100 000..), on
the discount the runs trained with.  The statistics are
``agents.protocol``'s (IQM over runs with stratified bootstrap intervals,
P(run beats the best heuristic): the heuristic, relay or bang-bang, with
the higher IQM).  Writes ``--out``/benchmark.md and benchmark.json (table,
per-seed scores, provenance) and the performance profiles ``--figure``.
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

ENV_ID = "flagenv/Reach-v0"


HEURISTICS = ("relay", "bang-bang", "qs-bang-bang")


def fidelity_of(mode: str) -> str:
    """The evaluation fidelity of an action mode: the surrogate (height), the transient model (stiffness modes)."""
    return "surrogate" if mode == "height" else "transient"


def reach_controllers(ekw: dict) -> dict:
    """The oracle, the relay, the bang-bang (quasi-static in the stiffness modes) and random, designed on the
    evaluation fidelity's model."""
    from agents.evaluate import controllers_for
    from agents.flex_eval import flex_controllers

    if ekw.get("action_mode", "height") == "height":
        c = controllers_for(ENV_ID, ekw)
        names = ("oracle", "relay", "bang-bang", "random")
    else:
        c = flex_controllers(ENV_ID, ekw)
        names = ("oracle", "relay", "qs-bang-bang", "random")
    return {k: c[k] for k in names}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--train-runs", type=int, default=5)
    p.add_argument("--timesteps", type=int, default=None, help="PPO steps per run (default: the YAML's)")
    p.add_argument("--base-seed", type=int, default=0)
    p.add_argument("--reuse", action="store_true", help="reuse runs already trained in --out")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    p.add_argument("--action-mode", default="height", choices=("height", "stiffness", "both"))
    p.add_argument("--out", default=None, help="default runs/benchmark_ppo_reach[_<mode>]")
    p.add_argument("--figure", default=None, help="performance-profile figure (default: --out/profiles.png)")
    a = p.parse_args(argv)
    import numpy as np
    import torch

    torch.set_num_threads(1)
    from agents import protocol
    from agents.train import load_hyperparams

    mode = a.action_mode
    out = Path(a.out or ("runs/benchmark_ppo_reach" + ("" if mode == "height" else f"_{mode}")))
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python scripts/benchmark_1d.py " + " ".join(argv if argv is not None else sys.argv[1:])
    t_all, load0 = time.time(), os.getloadavg()
    commit0 = protocol.provenance(cmd)["commit"]
    hp = load_hyperparams("ppo", ENV_ID, mode=mode)
    ekw = {**hp["env_kwargs"], "gamma": hp.get("gamma", 0.99)}
    if mode != "height":
        ekw["action_mode"] = mode
    runs, train_rec = protocol.train_runs(
        ENV_ID, a.train_runs, a.timesteps, out, "ppo_reach" + ("" if mode == "height" else f"_{mode}"),
        base_seed=a.base_seed, env_kwargs=ekw, reuse=a.reuse, mode=mode,
        log=lambda r: print(f"run {r['seed']}: {r['wall_s']:.0f} s", flush=True), eval_freq=25_000,
        n_eval_episodes=5)
    if runs:
        ekw = protocol.eval_env_kwargs(runs[0], ekw)
    t0 = time.time()
    ctrls = {"ppo": runs} if runs else {}
    ctrls.update(reach_controllers(ekw))
    res = protocol.run_protocol(ENV_ID, ctrls, a.episodes, ekw, fidelity=fidelity_of(mode))
    summ, ref = protocol.summarise_best_heuristic(res, HEURISTICS, a.reps)
    eval_s = time.time() - t0
    table = protocol.markdown_protocol(res, summ, f"Reach ({mode} mode)", reference=ref)
    fig = Path(a.figure) if a.figure else out / "profiles.png"
    fig.parent.mkdir(parents=True, exist_ok=True)
    protocol.profile_figure({f"Reach, {mode} mode ({fidelity_of(mode)})": summ}, fig)
    prov = protocol.provenance(cmd, seeds=[protocol.EVAL_SEED0, protocol.EVAL_SEED0 + a.episodes - 1],
                               extra={"wall_s": time.time() - t_all, "eval_wall_s": eval_s, "loadavg_start": load0,
                                      "loadavg_end": os.getloadavg(), "cpus": os.cpu_count(),
                                      "commit_at_start": commit0})
    head = [f"Command: `{cmd.strip()}`; commit {commit0[:10]}"
            + ("" if prov["commit"] == commit0 else f" (at the end {prov['commit'][:10]})")
            + (" (with local changes)" if prov["local_changes"] else "") + f"; {prov['wall_s']:.0f} s on "
            f"{prov['cpus']} cores (load {load0[0]:.1f} at the start, {prov['loadavg_end'][0]:.1f} at the end).", "",
            f"PPO: {len(train_rec)} runs of {train_rec[0]['timesteps'] if train_rec else 0} steps (seeds "
            f"{[r['seed'] for r in train_rec]}, envs S·1000 + k), {sum(r['wall_s'] for r in train_rec):.0f} s of "
            f"training; evaluation {eval_s:.0f} s.", "",
            ("Run mean scores: " + ", ".join(f"{x:.3f}" for x in summ["rows"]["ppo"]["run_mean_scores"])
             + "; successes: " + ", ".join(f"{100 * np.mean([e['success'] for e in run]):.0f}%"
                                          for run in res["episodes"]["ppo"])
             + "; times to goal [T]: " + ", ".join(f"{np.nanmean([e['time'] for e in run]):.1f}"
                                                  if any(e["success"] for e in run) else "–"
                                                  for run in res["episodes"]["ppo"])) if train_rec else "", ""]
    (out / "benchmark.md").write_text("\n".join(head + [table]) + "\n")
    (out / "benchmark.json").write_text(json.dumps({"provenance": prov, "train": train_rec, "summary": summ,
                                                    "episodes": res["episodes"]}, indent=1, default=float))
    print("\n".join(head + [table]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
