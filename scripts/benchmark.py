"""The 2-D agent tables under the evaluation protocol (agents/protocol.py).

    OMP_NUM_THREADS=1 python scripts/benchmark.py                       # heuristics only (no training, ~2 min)
    OMP_NUM_THREADS=1 python scripts/benchmark.py --tasks navigate --train-runs 5 --timesteps 1000000

Per task (Navigate; Transit at each flow speed) every controller runs the
same ``--episodes`` held-out seeds (100 000..) at the surrogate, a trained
run with its deterministic policy, on the discount it trained with (the
YAML's, 0.995).  Controllers: the pivot steerer (the strong heuristic,
``agents.steer_baselines.PivotSteerer``), pursuit (the naive baseline),
random, with ``--lanes`` the pivot steerer aimed at lanes off the axis
(Transit; ``agents.steer_baselines.LaneSteerer``), with ``--dp`` the DP
planner (``agents.steer_oracle.SteerDPController``: one value iteration
per Navigate target, one per Transit flow), and, with ``--train-runs N``,
N PPO runs trained one after another (seed S = base + i, envs
S·1000 + k; ``--timesteps`` steps each; ``--runs-from DIR`` takes runs
trained earlier, refusing one of another budget).  ``transit-random<u_max>``
is Transit with an unobserved flow drawn per episode uniform in ±u_max
(``RandomFlow``, heuristics only).  ``navigate-stiffness`` is Navigate in
the stiffness mode at fidelity ``quasistatic``, against the stiffness steerer
(``agents.steer_baselines.StiffnessSteerer``), the stiffness pivot steerer
(``StiffnessPivotSteerer``) and random.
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


RANDOM_FLOW_STREAM = 0xF10  # the flow's draw: its own stream, keyed by the reset seed, not the env's


class RandomFlow:
    """Transit with an unobserved flow randomised per episode: at each reset
    the centreline speed u_c [λ/T] (lab frame, + toward the goal) is drawn
    uniform in [−``u_max``, +``u_max``] from a generator of its own, reseeded
    by ``reset(seed=S)`` from (S, ``RANDOM_FLOW_STREAM``), so every
    controller meets the same flow on the same held-out seed.  The env must
    be built with ``flow_speed = −u_max`` (the constructor checks the fastest
    counter-flow against the swimmer) and ``observe_flow=False``.  The flow
    is set on the env's ``flow`` (``flagenv.envs.flow.PoiseuilleFlow``) and
    its compiled step's parameters (``kernels_2d.step_params``); ``u_c`` of
    the episode is in the reset info."""

    def __init__(self, env, u_max: float):
        import gymnasium as gym
        import numpy as np

        u = env.unwrapped
        if not (0.0 < float(u_max) < 0.5):
            raise ValueError(f"u_max={u_max!r} must lie in (0, 0.5) λ/T")
        if getattr(u, "observe_flow", False):
            raise ValueError("RandomFlow is the unobserved flow: build the env with observe_flow=False")
        if not np.isclose(getattr(u, "flow_speed", 0.0), -float(u_max)):
            raise ValueError(f"build the env with flow_speed = -u_max = {-float(u_max)} (the headway check), "
                             f"not {getattr(u, 'flow_speed', None)!r}")
        self.env, self.u_max = env, float(u_max)
        self._rng = np.random.default_rng(RANDOM_FLOW_STREAM)
        self._gym = gym
        self.u_c = None

    def __getattr__(self, name):
        return getattr(self.env, name)

    def set_flow(self, u_c: float) -> None:
        from flagenv.envs.flow import PoiseuilleFlow

        u = self.env.unwrapped
        u.flow_speed = float(u_c)
        u.flow = PoiseuilleFlow(u_c, u.W, u.flow_alignment)
        if getattr(u, "_kernel", None) is not None:
            from flagenv.envs.kernels_2d import step_params

            margs, _, rec = u._kernel
            u._kernel = (margs, step_params(u), rec)
        self.u_c = float(u_c)

    def reset(self, *, seed=None, options=None):
        import numpy as np

        if seed is not None:
            self._rng = np.random.default_rng([int(seed), RANDOM_FLOW_STREAM])
        self.set_flow(float(self._rng.uniform(-self.u_max, self.u_max)))
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, {**info, "flow_speed": self.u_c}

    def step(self, action):
        return self.env.step(action)

    def close(self):
        return self.env.close()


def task_of(tag: str):
    """(env id, env kwargs) of a task tag: ``navigate``, ``transit<u_c>`` (``transit-0.04``: u_c = −0.04 λ/T),
    or ``transit-random<u_max>`` (an unobserved flow, u_c uniform in ±u_max per episode: ``RandomFlow``)."""
    if tag in TASKS:
        return TASKS[tag]
    if tag.startswith("transit-random"):
        u_max = float(tag[len("transit-random"):])
        return "flagenv/Transit-v0", {"flow_speed": -u_max, "observe_flow": False}
    if tag.startswith("transit"):
        return "flagenv/Transit-v0", {"flow_speed": float(tag[len("transit"):])}
    raise SystemExit(f"unknown task {tag!r}: navigate, transit<u_c> (e.g. transit-0.02) or transit-random<u_max>")


def wrapper_of(tag: str):
    """The env wrapper of a task tag (``RandomFlow`` for ``transit-random<u_max>``), or None."""
    if tag.startswith("transit-random"):
        u_max = float(tag[len("transit-random"):])
        return lambda env: RandomFlow(env, u_max)
    return None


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
    p.add_argument("--runs-from", default=None, metavar="DIR",
                   help="take the PPO runs from DIR (trained there earlier, ppo_<task>_seed<S>; their budget must be "
                        "--timesteps')")
    p.add_argument("--dp", action="store_true",
                   help="add the DP planner (agents.steer_oracle.SteerDPController, grid --dp-grid) on every seed")
    p.add_argument("--dp-grid", default="49,15,48", help="DP grid nx,ny,ntheta")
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
    from agents.steer_baselines import LaneSteerer, RandomPolicy, StiffnessPivotSteerer, StiffnessSteerer, steer_baselines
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
        if a.train_runs > 0 and wrapper_of(tag) is not None:
            raise SystemExit(f"{tag}: training under the wrapper is not supported (heuristics only)")
        if a.train_runs > 0:
            ctrls["ppo"], train_rec = protocol.train_runs(
                env_id, a.train_runs, a.timesteps, out, f"ppo_{tag}", base_seed=a.base_seed, env_kwargs=kw,
                reuse=a.reuse, reuse_from=a.runs_from, n_envs=a.n_envs, eval_freq=max(10_000, a.timesteps // 10),
                n_eval_episodes=5, mode=mode)
        fid = protocol.idle_fidelity(kw, env_id)  # "surrogate"; the stiffness mode's "quasistatic"
        design = make_env(env_id, fid, ekw)
        ctrls.update(steer_baselines(design, strong=True) if mode is None
                     else {"stiffness": StiffnessSteerer(design), "stiffpivot": StiffnessPivotSteerer(design),
                           "random": RandomPolicy(design)})
        if a.lanes and env_id.startswith("flagenv/Transit"):
            for f in a.lanes.split(","):
                lane = LaneSteerer(design, frac=float(f))
                ctrls[lane.name] = lane
        dp_solve_s = None
        if a.dp:
            from agents.steer_oracle import SteerDPController

            nx, ny, nth = (int(v) for v in a.dp_grid.split(","))
            ctrls["dp"] = SteerDPController(design, nx=nx, ny=ny, nth=nth, tol=1e-3)
        t0 = time.time()
        res = protocol.run_protocol(env_id, ctrls, a.episodes, ekw, wrap=wrapper_of(tag), fidelity=fid)
        if a.dp:
            dp_solve_s = list(ctrls["dp"].solve_s)
        # the hand-written rules (not the trained runs, random or the DP planner); P(run beats the best)
        heur = [k for k in ctrls if k not in ("ppo", "random", "dp")]
        summ, ref = protocol.summarise_best_heuristic(res, heur, a.reps)
        title = ("Navigate" + (f", {mode} mode" if mode else "") if env_id.startswith("flagenv/Navigate") else
                 f"Transit, unobserved u_c uniform in ±{-kw['flow_speed']:g} λ/T per episode" if wrapper_of(tag)
                 else f"Transit, u_c = {kw['flow_speed']:+g} λ/T")
        summaries[title] = summ
        md += [f"### {title}", "", protocol.markdown_protocol(res, summ, title, reference=ref), ""]
        if dp_solve_s:
            md += [f"DP planner (grid {a.dp_grid}): {len(dp_solve_s)} solve(s), {sum(dp_solve_s):.0f} s in all; "
                   f"evaluation {time.time() - t0:.0f} s.", ""]
        if train_rec:
            md += [f"PPO: {len(train_rec)} runs of {train_rec[0]['timesteps']} steps (seeds "
                   f"{[r['seed'] for r in train_rec]}, envs S·1000 + k), "
                   f"{sum(r['train_wall_s'] for r in train_rec):.0f} s "
                   "of training" + ("; reused from " + ", ".join(sorted({str(Path(r["run"]).parent) for r in train_rec
                                                                        if r["reused"]}))
                                    if any(r["reused"] for r in train_rec) else "") + ".", ""]
        rec[tag] = {"env_id": env_id, "env_kwargs": ekw, "train": train_rec, "reference": ref,
                    "eval_wall_s": time.time() - t0, "dp_solve_s": dp_solve_s,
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
