"""The stiffness-mode job (issue 11, section 3): train, evaluate, tabulate.

    python scripts/stiffness_job.py                     # writes runs/stiffness/

1. Trains PPO and RecurrentPPO (sb3-contrib) on flagenv/Reach-v0 in action
   mode "stiffness" (``--modes stiffness,both`` adds "both") at the default
   fidelity ``transient`` (the steady (H, Fm) table plus the hidden hair
   state), with the ``<env id>:<mode>`` entries of agents/hyperparams/ppo.yml
   and recurrent_ppo.yml (seed 0).
2. Evaluates them, the oracle (dynamic programming on the transient model
   with its hidden state known: normalised score 1), the quasi-static
   bang-bang (it switches as if the hairs answered at once) and random on
   the same 50 held-out seeds, with CIs: normalised score, success, time to
   target, energy per distance, episodes ended by solver failures.
3. Reports the gap between the quasi-static bang-bang and the oracle (the
   issue asks for a task where the hair memory matters: a gap >= 0.05).
4. Transfer (``--fsi-episodes N``, N >= 5 for the issue): the trained agents
   and the controllers on fidelity "fsi" in the loop (on_solver_error
   "truncate"), with the score gap to the transient model on the same seeds.
   The envs' swimmer costs ~3-5 s per env step, so this is not in the
   default budget; ``--fsi-options '{"n_per_wavelength": 16, ...}'`` runs a
   coarse swimmer.
5. The same episodes under the evaluation protocol (``agents.protocol``:
   per-seed scores of the unshaped return between the idle return and the
   best any controller reached, IQM with bootstrap intervals, success, time
   to goal, unshaped return and its cost part, P(agent beats the better of
   the relay and the quasi-static bang-bang)).  One training run per
   algorithm: the N-run table is ``scripts/benchmark_1d.py --action-mode``.
6. Writes DIR/results.md and results.json (tables, targets with pass/fail,
   wall-clock per phase, the data files' provenance), learning_curve_*.png,
   trajectories_*.png (coloured by the material's stiffness: red stiff,
   swims +x; blue floppy) and returns.png.

Data: the stiffness map and the transient model (default: the shipped
flagenv/fidelity/data/stiffness_map.json and transient_model.json; other
files with ``--stiffness-map`` / ``--transient-model``).  A missing file stops the
job at once with a one-line message naming it (exit status 2).

Options: --out DIR, --modes stiffness[,both], --algos ppo,recurrent_ppo,
--timesteps N (every run; default: the YAML's n_timesteps), --episodes N,
--fsi-episodes N, --fsi-options JSON, --fsi-controllers LIST, --seed S, --jobs N (training runs in
parallel, default 2), --reuse, --quiet.

Budget (quiet 2-core machine, 2026-12-15): the default (stiffness, PPO 60k
steps and RecurrentPPO 40k steps trained in parallel) took 182 s;
``--modes both`` alone took 430 s (training 309 s; "both" mode's oracle
plans a 4-D grid (H, S, φ, x) with 25 commands).  ``--modes stiffness,both``
would take about 10 minutes, at the edge of the budget, so the default is
stiffness only.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ENV_ID = "flagenv/Reach-v0"
TARGET_SCORE = 0.9
TARGET_GAP = 0.05  # the quasi-static bang-bang must be at least this far below the oracle
HEURISTICS = ("relay", "qs-bang-bang")  # the observation-only rules; P(agent beats the better of them)


def check_data(stiffness_map, transient_model) -> dict:
    """The data paths (defaults: the shipped files); raises MissingDataError
    naming a missing file and the command that builds it."""
    from flagenv.fidelity.stiffness_map import load_default
    from flagenv.fidelity.transient import load_transient_model

    table = load_default(stiffness_map)
    tm = load_transient_model(transient_model)
    kw = {}
    if stiffness_map is not None:
        kw["stiffness_map"] = str(stiffness_map)
    if transient_model is not None:
        kw["transient_model"] = str(transient_model)
    prov = {"stiffness_map": {k: table.provenance.get(k) for k in ("source_fidelity", "build_command", "git_commit",
                                                                     "version") if k in table.provenance},
            "transient_model": {k: v for k, v in tm.provenance.items() if k != "calibrated_on"}}
    return {"env_kwargs": kw, "provenance": prov, "stiffness_map_path": stiffness_map,
            "transient_model_path": tm.provenance["path"]}


def _train_one(args) -> dict:
    """One training run (in its own process when the job trains in parallel)."""
    algo, mode, run, timesteps, seed, data_kw = args
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch

    torch.set_num_threads(1)
    from agents.protocol import train_env_seed
    from agents.train import load_hyperparams, train

    gamma = load_hyperparams(algo, ENV_ID, mode=mode).get("gamma", 0.99)
    t0, c0 = time.time(), time.process_time()
    cfg = train(ENV_ID, algo, timesteps, run, seed=seed, mode=mode, progress=False, eval_freq=20_000,
                save_freq=50_000, env_kwargs={"gamma": gamma, **data_kw}, env_seed=train_env_seed(seed))
    cfg["cpu_s"] = time.process_time() - c0
    cfg["run_wall_s"] = time.time() - t0
    (Path(run) / "cpu.json").write_text(json.dumps({"cpu_s": cfg["cpu_s"], "wall_s": cfg["run_wall_s"]}))
    return cfg


def stiffness_colours(raw: dict, kw: dict) -> dict:
    """Episodes whose trajectories' "H" (the colour of agents.plots.trajectories)
    is 1 − the material's rigidity over its range: red stiff (swims +x), blue
    floppy, as the height colours of the main job."""
    import math

    lo, hi = (math.log(v) for v in kw.get("Fm_range", (0.01, 10.0)))
    out = {}
    for name, eps in raw.items():
        out[name] = []
        for e in eps:
            tr = e.get("trajectory")
            if tr is None or "Fm_ref" not in tr:
                out[name].append(e)
                continue
            frac = [1.0 - (math.log(f) - lo) / (hi - lo) for f in tr["Fm_ref"]]
            out[name].append({**e, "trajectory": {**tr, "H": frac}})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="runs/stiffness")
    ap.add_argument("--modes", default="stiffness", help="comma list of 'stiffness', 'both'")
    ap.add_argument("--algos", default="ppo,recurrent_ppo", help="comma list of 'ppo', 'recurrent_ppo'")
    ap.add_argument("--timesteps", type=int, default=None, help="per run (default: the YAML's n_timesteps)")
    ap.add_argument("--episodes", type=int, default=50, help="held-out evaluation episodes per controller")
    ap.add_argument("--stiffness-map", default=None, help="default: flagenv/fidelity/data/stiffness_map.json")
    ap.add_argument("--transient-model", default=None, help="default: flagenv/fidelity/data/transient_model.json")
    ap.add_argument("--fsi-episodes", type=int, default=0, help="episodes on fidelity fsi in the loop (0: skipped)")
    ap.add_argument("--fsi-options", default=None, help="JSON dict of fsi_options (default: the envs' swimmer)")
    ap.add_argument("--fsi-controllers", default=None,
                    help="comma list of the controllers run on fsi (default: all; the score needs oracle and random)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2, help="training runs in parallel (default 2: the 2 cores)")
    ap.add_argument("--reuse", action="store_true", help="reuse trained models in --out instead of training")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    modes = [m for m in a.modes.split(",") if m]
    algos = [x for x in a.algos.split(",") if x]
    for m in modes:
        if m not in ("stiffness", "both"):
            print(f"stiffness_job: --modes {m!r} is not 'stiffness' or 'both'", file=sys.stderr)
            return 2
    for x in algos:
        if x not in ("ppo", "recurrent_ppo"):
            print(f"stiffness_job: --algos {x!r} is not 'ppo' or 'recurrent_ppo'", file=sys.stderr)
            return 2
    fsi_options = json.loads(a.fsi_options) if a.fsi_options else None
    if fsi_options is not None and not isinstance(fsi_options, dict):
        print("stiffness_job: --fsi-options must be a JSON object", file=sys.stderr)
        return 2

    # 0. the data, before any work
    try:
        data = check_data(a.stiffness_map, a.transient_model)
    except FileNotFoundError as exc:  # MissingDataError: one line naming the file and its build command
        print(f"stiffness_job: {exc}", file=sys.stderr)
        return 2

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    from agents import plots
    from agents.flex_eval import (evaluate_flex, flex_controllers, flex_table, gap_to_oracle, transfer,
                                  transfer_rows, transfer_table)
    from agents import protocol
    from agents.evaluate import strip_raw
    from agents.train import TrainedAgent

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.time()
    c_all = time.process_time()
    load0 = os.getloadavg()
    wall, results, runs, checks, protocol_tables = {}, {}, {}, {}, {}

    def log(msg):
        if not a.quiet:
            print(f"[stiffness_job {time.time() - t_all:6.1f} s] {msg}", flush=True)

    # 1. train: the runs in parallel, one process each, at most --jobs at a time (one torch thread each)
    todo = [(algo, mode) for mode in modes for algo in algos
            if not (a.reuse and (out / f"{algo}_{mode}" / "model.zip").exists())]
    t0 = time.time()
    if todo:
        log(f"training {', '.join(f'{x}/{m}' for x, m in todo)} on {ENV_ID} ({min(a.jobs, len(todo))} at a time)")
        args = [(algo, mode, str(out / f"{algo}_{mode}"), a.timesteps, a.seed, data["env_kwargs"])
                for algo, mode in todo]
        if a.jobs > 1 and len(todo) > 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=min(a.jobs, len(todo)), mp_context=mp.get_context("fork")) as ex:
                list(ex.map(_train_one, args))
        else:
            for x in args:
                _train_one(x)
    wall["train"] = time.time() - t0

    for mode in modes:
        agents = {}
        for algo in algos:
            run = out / f"{algo}_{mode}"
            agent = TrainedAgent(run)
            agent.name = algo
            agents[algo] = agent
            runs[f"{algo}_{mode}"] = json.loads((run / "config.json").read_text())
            if (run / "cpu.json").exists():
                runs[f"{algo}_{mode}"]["cpu"] = json.loads((run / "cpu.json").read_text())
        kw = dict(next(iter(agents.values())).env_kwargs) if agents else {"action_mode": mode}
        for k in ("stiffness_map", "transient_model"):  # evaluate on the data given now (default: the shipped files)
            kw.pop(k, None)
        kw.update(data["env_kwargs"])
        t0 = time.time()
        log(f"evaluating {len(agents) + 3} controllers x {a.episodes} episodes (transient, {mode})")
        ctrls = flex_controllers(ENV_ID, kw, agents)
        res = evaluate_flex(ENV_ID, ctrls, kw, a.episodes, "transient", progress=not a.quiet)
        results[mode] = {"transient": res}
        # the same episodes under the protocol: per-seed scores of the unshaped return, IQM with bootstrap
        # intervals, P(agent beats the best heuristic)
        pres = protocol.from_compare(res)
        psum, pref = protocol.summarise_best_heuristic(pres, HEURISTICS)
        protocol_tables[mode] = {"result": pres, "summary": psum, "reference": pref}
        wall[f"evaluate_{mode}"] = time.time() - t0
        # targets
        best = max(agents, key=lambda n: res["controllers"][n]["score"]["mean"]) if agents else None
        if best is not None:
            s = res["controllers"][best]["score"]
            checks[f"{mode}: best trained agent ({best}) normalised score >= {TARGET_SCORE}"] = (
                s["mean"] >= TARGET_SCORE, f"{s['mean']:.3f} [{s['lo']:.3f}, {s['hi']:.3f}]")
        g = gap_to_oracle(res)
        checks[f"{mode}: gap oracle - quasi-static bang-bang >= {TARGET_GAP}"] = (
            g["gap"] >= TARGET_GAP, f"{g['gap']:.3f} [{g['lo']:.3f}, {g['hi']:.3f}]")
        if "qs-planner" in res["controllers"]:
            gp = gap_to_oracle(res, "qs-planner")
            checks[f"{mode}: gap oracle - quasi-static planner >= {TARGET_GAP} (the hair memory matters)"] = (
                gp["gap"] >= TARGET_GAP, f"{gp['gap']:.3f} [{gp['lo']:.3f}, {gp['hi']:.3f}]")
        sl = res.get("oracle_slack")
        if sl:
            checks[f"{mode}: no controller above the oracle by more than 0.01 on any seed"] = (
                sl["max_excess"] <= 0.01, f"{sl['n_beats']} of {sl['n']} episodes above; largest excess "
                f"{sl['max_excess']:+.4f} ({sl['max_excess_controller']})")
        if a.fsi_episodes > 0:
            t0 = time.time()
            log(f"transfer: {len(ctrls)} controllers x {a.fsi_episodes} episodes on fsi in the loop ({mode})")
            sel = ctrls if not a.fsi_controllers else {k: v for k, v in ctrls.items()
                                                       if k in a.fsi_controllers.split(",")}
            fsi = transfer(ENV_ID, sel, kw, a.fsi_episodes, fsi_options=fsi_options, progress=not a.quiet)
            results[mode]["fsi"] = fsi
            wall[f"transfer_fsi_{mode}"] = time.time() - t0
        # figures
        t0 = time.time()
        ref = {f"{n} (transient)": res["controllers"][n]["return"]["mean"] for n in ("oracle", "qs-bang-bang",
                                                                                      "random")}
        for algo in agents:
            plots.learning_curve(out / f"{algo}_{mode}", out / f"learning_curve_{algo}_{mode}.png", reference=ref)
        plots.trajectories(stiffness_colours(res["episodes_raw"], kw), out / f"trajectories_{mode}.png",
                           H_max=1.0, tolerance=kw.get("tolerance", 0.05),
                           colour_label="material stiffness: 1 - (ln Fm_ref - ln Fm_min) / ln range")
        wall[f"plots_{mode}"] = time.time() - t0
    plots.return_bars({f"{m}@{f}": r for m, rr in results.items() for f, r in rr.items()}, out / "returns.png")
    wall["total"] = time.time() - t_all
    cpu_main = time.process_time() - c_all  # this process (evaluation, plans, plots); training CPU is per run
    load1 = os.getloadavg()

    md = ["# flagenv stiffness job: agents through the hairs' memory", "",
          f"{ENV_ID}; data: stiffness map `{data['stiffness_map_path'] or 'shipped'}`, transient model "
          f"`{data['transient_model_path']}`.", "",
          "Provenance: " + json.dumps(data["provenance"], default=str), ""]
    for mode, rr in results.items():
        md += [f"## action_mode {mode}", ""]
        for key, r in runs.items():
            if key.endswith("_" + mode):
                cpu = r.get("cpu", {})
                md += [f"- {r['algo']}: {r['num_timesteps']} steps, seed {r['seed']}, {r['wall_s']:.0f} s wall"
                       + (f", {cpu['cpu_s']:.0f} s CPU" if "cpu_s" in cpu else "")]
        md += ["", flex_table(rr["transient"]), ""]
        pt = protocol_tables[mode]
        md += ["Under the protocol (`agents.protocol`; one training run per algorithm, so the intervals are over "
               "seeds):", "", protocol.markdown_protocol(pt["result"], pt["summary"], f"Reach ({mode} mode)",
                                                          reference=pt["reference"]), ""]
        g = gap_to_oracle(rr["transient"])
        md += [f"Gap between the quasi-static bang-bang and the oracle: {g['gap']:.3f} "
               f"(95% CI [{g['lo']:.3f}, {g['hi']:.3f}])"
               + (" -- under 0.05." if g["gap"] < TARGET_GAP else "."), ""]
        if "qs-planner" in rr["transient"]["controllers"]:
            gp = gap_to_oracle(rr["transient"], "qs-planner")
            md += [f"Gap between the quasi-static planner (the oracle's dynamic programming on the quasi-static "
                   f"model, no hidden state) and the oracle: {gp['gap']:.3f} (95% CI [{gp['lo']:.3f}, "
                   f"{gp['hi']:.3f}]). This is what knowing the hairs' memory is worth on this task"
                   + (" -- under 0.05: it does not matter here." if gp["gap"] < TARGET_GAP else "."), ""]
        if "fsi" in rr:
            rows = transfer_rows(rr["transient"], rr["fsi"], [n for n in rr["fsi"]["controllers"]])
            md += ["### Transfer to fsi in the loop", "", flex_table(rr["fsi"]), "", transfer_table(rows), "",
                   "The oracle on fsi is the transient model's plan in closed loop (its φ tracked on the model).", ""]
        else:
            md += ["Transfer to fsi in the loop: not run (`--fsi-episodes 5`; ~3-5 s per env step on the envs' "
                   "swimmer).", ""]
    md += ["## Targets", "", "| target | met | value |", "|---|---|---|"]
    md += [f"| {k} | {'yes' if ok else 'NO'} | {v} |" for k, (ok, v) in checks.items()]
    md += ["", "## Wall-clock", "", "| phase | s |", "|---|---|"]
    md += [f"| {k} | {v:.1f} |" for k, v in wall.items()]
    md += ["", f"CPU time of the job's own process (plans, evaluation, plots): {cpu_main:.0f} s; of the training "
           "runs: as listed above (each in its own process, one torch thread).", "", f"CPUs: {os.cpu_count()}; load average (1, 5, 15 min) at start {tuple(round(x, 1) for x in load0)}, "
           f"at end {tuple(round(x, 1) for x in load1)}.", "",
           "Figures: " + ", ".join(sorted(p.name for p in out.glob("*.png"))) + "."]
    (out / "results.md").write_text("\n".join(md) + "\n")
    (out / "results.json").write_text(json.dumps({
        "env_id": ENV_ID, "data": data, "train": runs,
        "results": {m: {f: strip_raw(r, True) for f, r in rr.items()} for m, rr in results.items()},
        "targets": {k: {"met": bool(ok), "value": v} for k, (ok, v) in checks.items()},
        "protocol": {m: {"summary": t["summary"], "reference": t["reference"], "idle_return": t["result"]["idle_return"]}
                     for m, t in protocol_tables.items()},
        "provenance": protocol.provenance("python scripts/stiffness_job.py " + " ".join(
            argv if argv is not None else sys.argv[1:]), seeds=[protocol.EVAL_SEED0, protocol.EVAL_SEED0 + a.episodes - 1]),
        "wall_s": wall, "cpu_s_main": cpu_main, "cpus": os.cpu_count(), "loadavg_start": load0, "loadavg_end": load1}, indent=1,
        default=float))
    if not a.quiet:
        print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
