"""The Reach table under the evaluation protocol (agents/protocol.py), with N runs per algorithm, in one action mode.

    OMP_NUM_THREADS=1 python scripts/benchmark_1d.py --train-runs 5 --timesteps 200000 --out runs/benchmark_ppo_reach
    OMP_NUM_THREADS=1 python scripts/benchmark_1d.py --action-mode stiffness --algos ppo,recurrent_ppo \
        --train-runs 5 --out runs/benchmark_rppo_reach_stiffness
    OMP_NUM_THREADS=1 python scripts/benchmark_1d.py --action-mode stiffness --timesteps 200000 \
        --runs-from ppo=runs/benchmark_ppo_reach_stiffness_200k --transfer fsi --transfer-episodes 5 \
        --transfer-max-steps 20

flagenv/Reach-v0 in ``--action-mode`` (height: at the surrogate; stiffness
and both: at the transient model, the hairs' hidden state): N runs of each
of ``--algos`` (PPO, RecurrentPPO) trained one after another (the mode's
entry of agents/hyperparams/<algo>.yml; seed S = base + i, envs S·1000 + k,
the EvalCallback env S·1000 + 999; ``--timesteps`` steps each, default the
YAML's; ``--runs-from ALGO=DIR`` takes runs trained earlier, refusing a run
of another budget), then the runs, the dynamic-programming oracle (in the
stiffness modes it knows the hidden hair state), the relay (the strong
heuristic; the stiffness relay in the stiffness modes), the bang-bang (the
quasi-static bang-bang in the stiffness modes) and random on the same
``--episodes`` held-out seeds (100 000..), on the discount the runs trained
with.  The statistics are ``agents.protocol``'s (IQM over runs with
stratified bootstrap intervals, P(run beats the best heuristic): the
heuristic, relay or bang-bang, with the higher IQM).  ``--transfer FID``
evaluates the runs and the relay again at fidelity FID (e.g. ``fsi``, the
FSI in the loop) on the first ``--transfer-episodes`` held-out seeds and
reports the gap per run with its interval over runs; its episodes run on
Dask, one task an episode (``--dask``: default a LocalCluster, or a
scheduler address; ``--dask none``: serial)
(``protocol.transfer_gap``: both fidelities scored with the main table's
per-seed references).  Writes ``--out``/benchmark.md and benchmark.json
(table, per-seed scores, provenance) and the performance profiles
``--figure``.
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


def reach_controllers(ekw: dict, qs_planner: bool = False) -> dict:
    """The oracle, the relay, the bang-bang (quasi-static in the stiffness modes) and random, designed on the
    evaluation fidelity's model; with ``qs_planner`` (stiffness modes) also the quasi-static planner, the
    oracle's dynamic programming on the quasi-static model (the best that ignores the hairs' memory)."""
    from agents.evaluate import controllers_for
    from agents.flex_eval import flex_controllers

    if ekw.get("action_mode", "height") == "height":
        if qs_planner:
            raise SystemExit("--qs-planner is for the stiffness modes (height mode has no hidden hair state)")
        c = controllers_for(ENV_ID, ekw)
        names = ("oracle", "relay", "bang-bang", "random")
    else:
        c = flex_controllers(ENV_ID, ekw)
        names = ("oracle",) + (("qs-planner",) if qs_planner else ()) + ("relay", "qs-bang-bang", "random")
    return {k: c[k] for k in names}


ALGO_NAMES = {"ppo": "PPO", "recurrent_ppo": "RecurrentPPO"}


def parse_budgets(text, algos) -> dict:
    """``--timesteps``: one N for every algorithm, or ``algo=N,...`` (an algorithm left out: the YAML's)."""
    if text is None:
        return {k: None for k in algos}
    if "=" not in text:
        return {k: int(text) for k in algos}
    out = {k: None for k in algos}
    for part in text.split(","):
        k, v = part.split("=")
        if k not in out:
            raise SystemExit(f"--timesteps names {k!r}, not one of --algos {list(algos)}")
        out[k] = int(v)
    return out


def dask_paths(text) -> tuple:
    """``--dask``: (the main table's, the transfer's) ``run_protocol(dask=...)``.  Unset: the main table serial
    (a surrogate or transient step takes microseconds: Dask's overhead would dominate), the transfer on a
    LocalCluster (an fsi step takes seconds); 'none': both serial; 'local' or an address: both there."""
    if text is None:
        return None, "local"
    if text.lower() == "none":
        return None, None
    return text, text


def parse_runs_from(items, algos) -> dict:
    out = {}
    for it in items or []:
        k, _, d = it.partition("=")
        if k not in algos or not d:
            raise SystemExit(f"--runs-from {it!r}: ALGO=DIR with ALGO one of --algos {list(algos)}")
        out[k] = d
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--train-runs", type=int, default=5)
    p.add_argument("--algos", default="ppo", help="comma list of ppo, recurrent_ppo (N runs each)")
    p.add_argument("--timesteps", default=None,
                   help="steps per run: N, or algo=N,... (default: the YAML's, per algorithm)")
    p.add_argument("--base-seed", type=int, default=0)
    p.add_argument("--reuse", action="store_true", help="reuse runs already trained in --out")
    p.add_argument("--runs-from", action="append", default=[], metavar="ALGO=DIR",
                   help="take ALGO's runs from DIR (trained there earlier; their budget must be --timesteps')")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    p.add_argument("--action-mode", default="height", choices=("height", "stiffness", "both"))
    p.add_argument("--transfer", default=None, help="another fidelity (e.g. fsi) to evaluate the runs and the relay "
                   "on, on the first --transfer-episodes held-out seeds")
    p.add_argument("--transfer-episodes", type=int, default=5)
    p.add_argument("--transfer-max-steps", type=int, default=None,
                   help="cut the transfer's episodes to N steps; the reference is then the same cut episodes at the "
                        "table's fidelity (scored between R_idle of N steps and the best cut return of these "
                        "controllers)")
    p.add_argument("--transfer-controllers", default=None,
                   help="comma list (default: the trained algorithms and the relay)")
    p.add_argument("--qs-planner", action="store_true",
                   help="stiffness modes: add the quasi-static planner (the DP that ignores the hairs' memory)")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="run the episodes on Dask, one task an episode: a scheduler address, 'local' (a LocalCluster, "
                        "one single-threaded worker per core) or 'none' (serial, in this process).  Default: the "
                        "--transfer episodes on a LocalCluster, the main table serial")
    p.add_argument("--dask-workers", type=int, default=None, help="workers of --dask local (default one per core)")
    p.add_argument("--out", default=None, help="default runs/benchmark_ppo_reach[_<mode>]")
    p.add_argument("--figure", default=None, help="performance-profile figure (default: --out/profiles.png)")
    a = p.parse_args(argv)
    dask_main, dask_transfer = dask_paths(a.dask)
    import numpy as np
    import torch

    torch.set_num_threads(1)
    from agents import protocol
    from agents.train import canonical_algo, load_hyperparams

    mode = a.action_mode
    algos = [canonical_algo(x) for x in a.algos.split(",") if x] if a.train_runs > 0 else []
    budgets = parse_budgets(a.timesteps, algos)
    runs_from = parse_runs_from(a.runs_from, algos)
    out = Path(a.out or ("runs/benchmark_ppo_reach" + ("" if mode == "height" else f"_{mode}")))
    out.mkdir(parents=True, exist_ok=True)
    cmd = "python scripts/benchmark_1d.py " + " ".join(argv if argv is not None else sys.argv[1:])
    t_all, load0 = time.time(), os.getloadavg()
    commit0 = protocol.provenance(cmd)["commit"]
    hp = load_hyperparams("ppo", ENV_ID, mode=mode)
    ekw = {**hp["env_kwargs"], "gamma": hp.get("gamma", 0.99)}
    if mode != "height":
        ekw["action_mode"] = mode
    ctrls, train_rec = {}, {}
    for algo in algos:
        g = load_hyperparams(algo, ENV_ID, mode=mode).get("gamma", 0.99)
        if not np.isclose(g, ekw["gamma"]):
            raise SystemExit(f"{algo} trains with gamma {g}, PPO with {ekw['gamma']}: one table needs one discount")
        ctrls[algo], train_rec[algo] = protocol.train_runs(
            ENV_ID, a.train_runs, budgets[algo], out, algo + "_reach" + ("" if mode == "height" else f"_{mode}"),
            base_seed=a.base_seed, env_kwargs=ekw, reuse=a.reuse, mode=mode, algo=algo,
            reuse_from=runs_from.get(algo),
            log=lambda r: print(f"{r['algo']} run {r['seed']}: {r['wall_s']:.0f} s"
                                + (" (reused)" if r["reused"] else ""), flush=True),
            eval_freq=25_000, n_eval_episodes=5)
        ekw = protocol.eval_env_kwargs(ctrls[algo][0], ekw)
    t0 = time.time()
    ctrls.update(reach_controllers(ekw, qs_planner=a.qs_planner))
    res = protocol.run_protocol(ENV_ID, ctrls, a.episodes, ekw, fidelity=fidelity_of(mode), dask=dask_main,
                                n_workers=a.dask_workers)
    summ, ref = protocol.summarise_best_heuristic(res, HEURISTICS, a.reps)
    eval_s = time.time() - t0
    table = protocol.markdown_protocol(res, summ, f"Reach ({mode} mode)", reference=ref)
    fig = Path(a.figure) if a.figure else out / "profiles.png"
    fig.parent.mkdir(parents=True, exist_ok=True)
    protocol.profile_figure({f"Reach, {mode} mode ({fidelity_of(mode)})": summ}, fig)
    transfer, transfer_md, transfer_s = None, [], 0.0
    if a.transfer:
        from agents.flex_eval import fsi_controllers

        sel = (a.transfer_controllers.split(",") if a.transfer_controllers else [*algos, "relay"])
        missing = [k for k in sel if k not in ctrls]
        if missing:
            raise SystemExit(f"--transfer-controllers {missing} are not in the table ({sorted(ctrls)})")
        cut = {} if a.transfer_max_steps is None else {"max_episode_steps": int(a.transfer_max_steps)}
        if cut:  # the reference: the same cut episodes at the table's fidelity
            ref_res = protocol.run_protocol(ENV_ID, {k: ctrls[k] for k in sel}, a.transfer_episodes,
                                            {**ekw, **cut}, fidelity=fidelity_of(mode), dask=dask_main,
                                            n_workers=a.dask_workers)
            ref_summ = protocol.summarise_protocol(ref_res, reps=a.reps)
        else:
            ref_res, ref_summ = res, summ
        t1 = time.time()
        tkw = dict(ekw, on_solver_error="truncate", **cut)  # a solver failure ends the episode and is counted
        tres = protocol.run_protocol(ENV_ID, fsi_controllers({k: ctrls[k] for k in sel}), a.transfer_episodes,
                                     tkw, fidelity=a.transfer, progress=True, dask=dask_transfer,
                                     n_workers=a.dask_workers)
        transfer_s = time.time() - t1
        steps = sum(e["steps"] for runs in tres["episodes"].values() for run in runs for e in run)
        transfer = {"result": tres, "reference": ref_res if cut else None,
                    "gap": protocol.transfer_gap(ref_res, ref_summ, tres, a.reps), "wall_s": transfer_s,
                    "steps": steps, "max_episode_steps": a.transfer_max_steps}
        transfer_md = ["", (f"Episodes cut to {a.transfer_max_steps} steps at both fidelities "
                            f"(R_idle = {ref_res['idle_return']:.3f} for {a.transfer_max_steps} steps; R_best over "
                            "these controllers' cut episodes).  " if cut else "")
                       + protocol.markdown_transfer(transfer["gap"]),
                       "", f"Transfer: {len(sel)} controllers, {steps} env steps at `{a.transfer}` in "
                           f"{transfer_s:.0f} s ({transfer_s / max(steps, 1):.2f} s a step, resets included; "
                           + ("serial" if dask_transfer is None else f"on Dask, {dask_transfer}") + ")."]
    prov = protocol.provenance(cmd, seeds=[protocol.EVAL_SEED0, protocol.EVAL_SEED0 + a.episodes - 1],
                               extra={"wall_s": time.time() - t_all, "eval_wall_s": eval_s, "loadavg_start": load0,
                                      "loadavg_end": os.getloadavg(), "cpus": os.cpu_count(),
                                      "commit_at_start": commit0, "transfer_wall_s": transfer_s,
                                      "dask_main": dask_main, "dask_transfer": dask_transfer,
                                      "dask_workers": a.dask_workers})
    head = [f"Command: `{cmd.strip()}`; commit {commit0[:10]}"
            + ("" if prov["commit"] == commit0 else f" (at the end {prov['commit'][:10]})")
            + (" (with local changes)" if prov["local_changes"] else "") + f"; {prov['wall_s']:.0f} s on "
            f"{prov['cpus']} cores (load {load0[0]:.1f} at the start, {prov['loadavg_end'][0]:.1f} at the end).", ""]
    for algo, rec in train_rec.items():
        eps = res["episodes"][algo]
        head += [f"{ALGO_NAMES.get(algo, algo)}: {len(rec)} runs of {rec[0]['timesteps']} steps (seeds "
                 f"{[r['seed'] for r in rec]}, envs S·1000 + k), {sum(r['train_wall_s'] for r in rec):.0f} s of "
                 "training (" + ", ".join(f"{r['train_wall_s']:.0f}" for r in rec) + " s)"
                 + ("; reused from " + ", ".join(sorted({str(Path(r['run']).parent) for r in rec if r["reused"]}))
                    if any(r["reused"] for r in rec) else "") + ".", "",
                 "Run mean scores: " + ", ".join(f"{x:.3f}" for x in summ["rows"][algo]["run_mean_scores"])
                 + "; successes: " + ", ".join(f"{100 * np.mean([e['success'] for e in run]):.0f}%" for run in eps)
                 + "; times to goal [T]: " + ", ".join(f"{np.nanmean([e['time'] for e in run]):.1f}"
                                                      if any(e["success"] for e in run) else "–" for run in eps)
                 + "; cost parts: " + ", ".join(f"{np.mean([e['cost'] for e in run]):.3f}" for run in eps), ""]
    head += [f"Evaluation {eval_s:.0f} s.", ""]
    (out / "benchmark.md").write_text("\n".join(head + [table] + transfer_md) + "\n")
    (out / "benchmark.json").write_text(json.dumps({"provenance": prov, "train": train_rec, "summary": summ,
                                                    "reference": ref, "episodes": res["episodes"],
                                                    "transfer": transfer}, indent=1, default=float))
    print("\n".join(head + [table] + transfer_md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
