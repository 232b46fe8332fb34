"""The evaluation protocol of the agent tables, in one place.

* **Training runs.**  N independent runs per algorithm and task; run i has
  the seed S = ``run_seed(base, i)`` = base + i (the algorithm's) and trains
  on envs seeded S·1000 + k, k < n_envs, its EvalCallback env seeded
  S·1000 + 999 (``train_env_seeds``; ``agents.train.train(env_seed=S·1000)``),
  so no two runs share an env stream (the plain ``train`` seeds its envs
  S, S + 1, ..., which overlap across consecutive S) and, with S < 100, none
  meets the held-out seeds.
* **Evaluation.**  Every controller runs the same held-out seeds
  ``EVAL_SEED0 + j`` (``agents.evaluate.EVAL_SEED0``), a trained agent with
  its deterministic policy, in an env with the discount it trained with
  (``eval_env_kwargs``; ``check_gamma`` refuses a mismatch).
* **Statistics over runs**, as rliable computes them (its functions are
  re-implemented here: rliable 1.2 pulls arch 7, which does not import with
  pandas 3): the interquartile mean, stratified bootstrap percentile
  intervals, performance profiles and the probability of improvement.
  A "task" of rliable's (runs × tasks) matrices is a held-out seed.
* **What is reported**: success, time to goal [T], the unshaped return
  (``unshaped_terms``: without the hold shaping γΦ′ − Φ) and its cost part,
  beside the normalised score: per seed, (R − R_idle)/(R_best − R_idle) of
  the unshaped return, R_idle the return of staying put (``idle_return``),
  R_best the best unshaped return any controller reached on that seed.
* **Provenance** (``provenance``): git commit, package versions, command,
  seeds.
"""
from __future__ import annotations

import math

import numpy as np

from .episodes import check_gamma, trained_gamma, unshaped_terms  # noqa: F401  (part of the protocol)
from .evaluate import EVAL_SEED0

SEED_STRIDE = 1000  # env seeds of the run with seed S: S·1000 + k
EVAL_CALLBACK_OFFSET = 999  # its EvalCallback env: S·1000 + 999


def run_seed(base: int, i: int) -> int:
    """The seed S of run ``i`` of a protocol with base seed ``base``: base + i, below 100."""
    S = int(base) + int(i)
    if not (0 <= S < EVAL_SEED0 // SEED_STRIDE):
        raise ValueError(f"run seed {S} must lie in [0, {EVAL_SEED0 // SEED_STRIDE}): its env seeds S·1000 + k "
                         "would meet the held-out ones")
    return S


def train_env_seed(S: int) -> int:
    """The first training-env seed of the run with seed ``S`` (``agents.train.train(env_seed=...)``)."""
    return int(S) * SEED_STRIDE


def train_env_seeds(S: int, n_envs: int) -> list:
    """The training envs' seeds of the run with seed ``S``, then its EvalCallback env's."""
    if not (0 < int(n_envs) < EVAL_CALLBACK_OFFSET):
        raise ValueError(f"n_envs={n_envs!r} must lie in [1, {EVAL_CALLBACK_OFFSET})")
    s0 = train_env_seed(S)
    return [s0 + k for k in range(int(n_envs))] + [s0 + EVAL_CALLBACK_OFFSET]


def train_runs(env_id: str, n: int, timesteps: int | None, out, prefix: str, *, base_seed: int = 0,
               env_kwargs: dict | None = None, reuse: bool = False, log=None, algo: str = "ppo",
               reuse_from=None, **train_kw):
    """N independent runs of ``algo`` (default PPO) on ``env_id`` under the
    protocol's seeds (run i: seed S = ``run_seed(base_seed, i)``, envs from
    ``train_env_seed(S)``), each in ``out / f"{prefix}_seed{S}"`` (kept and
    reused with ``reuse``).  ``reuse_from``: a folder whose
    ``{prefix}_seed{S}`` runs are taken instead (never trained there; a
    missing run is an error).  A reused run must be of ``algo`` and have the
    budget asked (``timesteps``, default the YAML's ``n_timesteps`` for
    ``train_kw["mode"]``), else ValueError.  Returns (the ``TrainedAgent``
    list, one record per run: folder, seed, env seeds, steps, wall [s],
    whether it was reused); ``log(record)`` is called after each run."""
    import json
    import time
    from pathlib import Path

    from .train import TrainedAgent, canonical_algo, load_hyperparams, train

    algo = canonical_algo(algo)
    budget = int(timesteps) if timesteps is not None else int(
        load_hyperparams(algo, env_id, mode=train_kw.get("mode"))["n_timesteps"])
    agents, records = [], []
    for i in range(int(n)):
        S = run_seed(base_seed, i)
        rd = Path(reuse_from if reuse_from is not None else out) / f"{prefix}_seed{S}"
        t0 = time.time()
        reused = (reuse or reuse_from is not None) and (rd / "model.zip").exists()
        if reuse_from is not None and not reused:
            raise FileNotFoundError(f"{rd / 'model.zip'} is missing (reuse_from={reuse_from})")
        if not reused:
            train(env_id, algo, timesteps, rd, seed=S, env_seed=train_env_seed(S), env_kwargs=env_kwargs,
                  save_freq=10**12, progress=False, **train_kw)
        cfg = json.loads((rd / "config.json").read_text())
        if reused:
            if canonical_algo(cfg.get("algo", "?")) != algo:
                raise ValueError(f"{rd} is a run of {cfg.get('algo')!r}, not {algo!r}")
            if int(cfg.get("total_timesteps", -1)) != budget:
                raise ValueError(f"{rd} was trained for {cfg.get('total_timesteps')} steps, not the {budget} asked "
                                 "(pass --timesteps)")
            if cfg.get("env_seeds") is not None and int(cfg["env_seeds"][0]) != train_env_seed(S):
                raise ValueError(f"{rd}: env seeds {cfg['env_seeds']} are not the protocol's ({train_env_seed(S)}..)")
        records.append({"run": str(rd), "algo": algo, "seed": S, "env_seeds": cfg.get("env_seeds"),
                        "timesteps": cfg["num_timesteps"], "wall_s": time.time() - t0, "reused": bool(reused),
                        "train_wall_s": float(cfg.get("wall_s", float("nan")))})
        if log is not None:
            log(records[-1])
        agents.append(TrainedAgent(rd))
    return agents, records


def eval_seeds(episodes: int, seed0: int = EVAL_SEED0) -> list:
    return [int(seed0) + j for j in range(int(episodes))]


# -- the discount of evaluation ------------------------------------------------
# trained_gamma, check_gamma and unshaped_terms live in agents.episodes (agents.evaluate uses them too)
def eval_env_kwargs(agent, env_kwargs: dict | None = None) -> dict:
    """The evaluation env's kwargs for a trained ``agent``: its training
    env kwargs (the discount among them) under ``env_kwargs``; refuses an
    ``env_kwargs`` whose gamma differs from the training one."""
    kw = dict(getattr(agent, "env_kwargs", None) or {})
    extra = dict(env_kwargs or {})
    tg = trained_gamma(agent)
    if "gamma" in extra and tg is not None and not math.isclose(float(extra["gamma"]), tg, abs_tol=1e-12):
        raise ValueError(f"gamma = {extra['gamma']} for an agent trained with gamma = {tg}")
    kw.update(extra)
    if tg is not None:
        kw["gamma"] = tg
    return kw


# -- statistics over runs, as rliable computes them ------------------------------------
# Score matrices are (runs × tasks) as in rliable; here a "task" is a held-out seed, so a
# trained algorithm's matrix is (N runs × episodes) of per-seed normalised scores, and a
# deterministic controller's is (1 × episodes).
def iqm(scores) -> float:
    """Interquartile mean over every run and task: the 25 % trimmed mean
    (rliable's ``metrics.aggregate_iqm``: scipy's trim_mean, axis=None)."""
    from scipy.stats import trim_mean

    return float(trim_mean(np.asarray(scores, float), proportiontocut=0.25, axis=None))


def probability_of_improvement(x, y) -> float:
    """P(X > Y) + ½ P(X = Y) per task, averaged over tasks (rliable's
    ``metrics.probability_of_improvement``: the Mann–Whitney U statistic
    over num_runs_x · num_runs_y; 0.5 where the two columns are equal)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x has {x.shape[1]} tasks, y {y.shape[1]}")
    p = []
    for t in range(x.shape[1]):
        a, b = x[:, t], y[:, t]
        if a.shape == b.shape and np.array_equal(a, b):
            p.append(0.5)
            continue
        d = a[:, None] - b[None, :]
        p.append(float(((d > 0).sum() + 0.5 * (d == 0).sum()) / d.size))
    return float(np.mean(p))


def stratified_resample(rng, scores: np.ndarray) -> np.ndarray:
    """One stratified bootstrap sample (rliable's ``StratifiedBootstrap``):
    within each task (column) the runs are drawn with replacement, each
    entry independently."""
    n = scores.shape[0]
    idx = rng.integers(0, n, size=scores.shape)
    return scores[idx, np.arange(scores.shape[1])[None, :]]


def interval_estimate(scores, func=None, reps: int = 2000, size: float = 0.95, seed: int = 0) -> dict:
    """Point estimate ``func(scores)`` (default ``iqm``) and its stratified
    bootstrap percentile interval (rliable's ``get_interval_estimates`` with
    method 'percentile')."""
    func = func or iqm
    s = np.asarray(scores, float)
    rng = np.random.default_rng(seed)
    b = np.array([func(stratified_resample(rng, s)) for _ in range(int(reps))])
    lo, hi = np.percentile(b, [50 * (1 - size), 50 * (1 + size)], axis=0)
    return {"point": func(s), "lo": lo.tolist() if np.ndim(lo) else float(lo),
            "hi": hi.tolist() if np.ndim(hi) else float(hi), "reps": int(reps), "runs": int(s.shape[0]),
            "tasks": int(s.shape[1])}


def poi_interval(x, y, reps: int = 2000, size: float = 0.95, seed: int = 0) -> dict:
    """``probability_of_improvement(x, y)`` with the percentile interval of
    rliable's ``StratifiedIndependentBootstrap`` (x and y resampled
    independently, each stratified by task)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    rng = np.random.default_rng(seed)
    b = np.array([probability_of_improvement(stratified_resample(rng, x), stratified_resample(rng, y))
                  for _ in range(int(reps))])
    lo, hi = np.percentile(b, [50 * (1 - size), 50 * (1 + size)])
    return {"point": probability_of_improvement(x, y), "lo": float(lo), "hi": float(hi), "reps": int(reps)}


def performance_profile(scores, taus, reps: int = 1000, size: float = 0.95, seed: int = 0) -> dict:
    """The run-score distribution: the fraction of (run, task) scores above
    each τ (rliable's ``create_performance_profile`` with
    use_score_distribution), with its stratified bootstrap interval."""
    taus = np.asarray(taus, float)
    f = lambda s: np.array([np.mean(s > t) for t in taus])  # noqa: E731
    e = interval_estimate(scores, f, reps=reps, size=size, seed=seed)
    return {"tau": taus.tolist(), "profile": f(np.asarray(scores, float)).tolist(), "lo": e["lo"], "hi": e["hi"]}


def normalise_per_seed(R: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """(R − low) / (high − low) per seed (the last axis): 0 the reference
    ``low`` (the idle return), 1 the best return any controller reached on
    that seed.  A seed with high == low scores 1 where R reaches it, else 0."""
    R, low, high = np.asarray(R, float), np.asarray(low, float), np.asarray(high, float)
    den = high - low
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (R - low) / den
    return np.where(den > 0, s, np.where(R >= high, 1.0, 0.0))


# -- rollouts under the protocol -------------------------------------------------------
def rollout_protocol(env, ctrl, seed: int) -> dict:
    """One episode: the env return, the unshaped return, its cost part
    (power, switch and wall terms), success and time to goal [T]."""
    obs, info = env.reset(seed=int(seed))
    ctrl.reset(seed)
    R = Ru = cost = 0.0
    n = 0
    t_succ = None
    while True:
        obs, r, term, trunc, info = env.step(ctrl.act(env, obs))
        R += float(r)
        Ru += unshaped_terms(info, env)
        cost += sum(float(info.get(k, 0.0)) for k in ("reward_power", "reward_switch", "reward_wall"))
        n += 1
        if info.get("is_success") and t_succ is None:
            t_succ = float(info["t"])
        if term or trunc:
            break
    ep = {"seed": int(seed), "return": R, "unshaped": Ru, "cost": cost, "success": bool(info.get("is_success")),
          "time": t_succ if t_succ is not None else float("nan"), "steps": n}
    if "solver_failure" in info:  # ended by a solver failure (on_solver_error="truncate"); kept in every metric
        ep["solver_failure"] = str(info["solver_failure"].get("error", info["solver_failure"]))
    return ep


def idle_return(env) -> float:
    """The return of staying put for a whole episode at the least power (no
    progress, no switch, no contact, no bonus): −c_min·N, c_min the least
    power cost of a step and N the step limit.  c_min: 2-D, over the
    surrogate's tables; 1-D height mode, over the commands' cycle averages;
    the stiffness modes ("stiffness", "both"), over the commands' settled
    gaits in the quasi-static (H, Fm) table (``idle_power``; the env must run
    the table: fidelity "transient" or "quasistatic").  The low reference of
    the per-seed normalisation (same meaning in every task: 0 = no better
    than not moving)."""
    from .steer_oracle import bound_terms, time_limit

    u = env.unwrapped
    if hasattr(u, "model") and hasattr(u, "step_beats") and type(u).__name__ in ("NavigateEnv", "TransitEnv"):
        if getattr(u.model, "flexible", False):  # the 2-D stiffness mode (quasistatic): ``row_stiffness_P_min``
            return -u.w_power * row_stiffness_P_min(u.model) * u.step_beats / u._P_ref * time_limit(env)
        _, info = env.reset(seed=0)
        return -bound_terms(env, info)["c_min"] * time_limit(env)
    if getattr(u, "_flex", False):
        P_min = idle_power(env)
    else:
        space = u.action_space
        levels = (u._levels if hasattr(space, "n") else np.linspace(0.0, u.H_max, 33))
        P_min = min(float(u.backend.cycle_average(float(h))[1]) for h in levels)  # [P_ref units of the backend]
    c_min = u.config["w_power"] * P_min * u.step_beats / u._P_ref
    return -c_min * time_limit(env)


def row_stiffness_P_min(model) -> float:
    """The 2-D stiffness mode's least power [μλ²/T²] (a lower bound of the
    model's P at any pose and rows' material): the rigid rows' table's least
    node power (the surrogate is multilinear, ``steer_oracle.table_extremes``)
    times the least (1 + power excess) of the channel stiffness model,
    piecewise (bi)linear in (ln Fm_top, ln Fm_bottom) on its nodes, so read at
    every pair of its ln Fm nodes (``RowStiffnessModel``)."""
    r, csm = model.rigid, model.csm
    P = min(float(t[..., 3].min()) for t in [r._F] + ([r._C] if r.map is not None else []))
    nodes = sorted({float(v) for v in np.ravel(csm.lnFm_nodes)} | {float(v) for v in np.ravel(getattr(csm, "lnFm_pair", []))})
    ex = min(model.rows_at(a, b)[2] for a in nodes for b in nodes)
    if P <= 0.0 or 1.0 + ex <= 0.0:
        raise ValueError(f"non-positive least power (P_min = {P}, 1 + excess = {1.0 + ex}): no idle reference")
    return P * (1.0 + ex)


def idle_power(env) -> float:
    """The stiffness modes' least power [the backend's units, as ``_P_ref``]
    of a settled gait over the commands (every discrete action, or a 5-point
    grid per commanded quantity of a Box space): the quasi-static table's
    power at the command's height and the material's Fm there
    (``agents.baselines.steady_cycle``)."""
    from .baselines import candidate_actions, steady_cycle

    return min(steady_cycle(env, a)[1] for a in candidate_actions(env))


def idle_fidelity(env_kwargs: dict | None, env_id: str | None = None) -> str:
    """The fidelity whose tables give ``idle_return``: the surrogate, or in
    the stiffness modes the transient model (the (H, Fm) table; the 2-D
    tasks' ``env_id``: "quasistatic")."""
    mode = (env_kwargs or {}).get("action_mode", "height")
    if mode != "height" and env_id is not None and env_id.split("/")[-1].startswith(("Navigate", "Transit")):
        return "quasistatic"  # the 2-D stiffness mode's one fidelity
    return "surrogate" if mode == "height" else "transient"


def from_compare(result: dict, exclude=("dp",)) -> dict:
    """A ``compare`` / ``compare_2d`` result (episodes with ``unshaped``,
    ``cost`` and ``time``) as ``run_protocol``'s, one run per controller,
    for ``summarise_protocol``."""
    from .evaluate import make_env

    raw = {k: [v] for k, v in result["episodes_raw"].items() if k not in exclude}
    seeds = [e["seed"] for e in next(iter(raw.values()))[0]]
    env = make_env(result["env_id"], idle_fidelity(result["env_kwargs"]), result["env_kwargs"])
    low = idle_return(env)
    env.close()
    return {"env_id": result["env_id"], "fidelity": result["fidelity"], "env_kwargs": result["env_kwargs"],
            "seeds": seeds, "idle_return": low, "episodes": raw}


def provenance(command: str | None = None, seeds=None, extra: dict | None = None) -> dict:
    """Git commit (and whether the tree had local changes), package versions, command, seeds."""
    import importlib.metadata as md
    import platform
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]

    def git(*a):
        try:
            return subprocess.run(["git", *a], capture_output=True, text=True, cwd=root).stdout.strip()
        except OSError:
            return None

    vers = {}
    for p in ("flagenv", "numpy", "scipy", "gymnasium", "numba", "torch", "stable-baselines3", "sb3-contrib"):
        try:
            vers[p] = md.version(p)
        except md.PackageNotFoundError:
            vers[p] = None
    dirty = git("status", "--porcelain", "--", "agents", "flagenv", "scripts")
    return {"commit": git("rev-parse", "HEAD"), "local_changes": bool(dirty), "python": platform.python_version(),
            "versions": vers, "command": command if command is not None else " ".join(sys.argv),
            "seeds": seeds, **(extra or {})}


# -- a benchmark under the protocol -----------------------------------------------------
def _episode_task(env_id: str, fidelity: str, env_kwargs: dict | None, wrap, ctrl, seed: int) -> dict:
    """One protocol episode on a Dask worker: its own env (as ``run_protocol``
    builds it) and its own copy of the controller (unpickled there), so an
    episode depends only on (controller, seed), as on the serial path, where
    every episode starts with ``env.reset(seed)`` and ``ctrl.reset(seed)``."""
    import sys

    from .evaluate import make_env

    if "torch" in sys.modules:  # a trained run: one thread a worker, as TrainedAgent sets it in-process
        sys.modules["torch"].set_num_threads(1)
    env = make_env(env_id, fidelity, env_kwargs)
    if wrap is not None:
        env = wrap(env)
    try:
        return rollout_protocol(env, ctrl, seed)
    finally:
        env.close()


def _rollouts_dask(env_id: str, fidelity: str, env_kwargs, wrap, groups: dict, seeds: list, dask,
                   n_workers: int | None, retries: int, progress: bool) -> dict:
    """``run_protocol``'s episodes on Dask, one task per (controller, seed),
    assembled in the serial path's order (name, run, seed).  The controllers
    travel pickled (cloudpickle) inside each task, not scattered: scattered
    data would be lost with the worker that holds it, a task's own arguments
    are resubmitted with it.  A task whose worker dies is rerun by the
    scheduler (up to its ``allowed-failures``, default 3); ``retries``
    reruns a task that raised."""
    from dask.distributed import as_completed
    from tqdm import tqdm

    from flagenv.fidelity._build import dask_client

    address = None if dask == "local" else dask
    with dask_client(address, n_workers=n_workers) as client:
        futs, where = [], {}
        for name, cs in groups.items():
            for i, c in enumerate(cs):
                for j, s in enumerate(seeds):
                    f = client.submit(_episode_task, env_id, fidelity, env_kwargs, wrap, c, s, pure=False,
                                      retries=int(retries))
                    futs.append(f)
                    where[f.key] = (name, i, j)
        eps = {}
        bar = tqdm(total=len(futs), disable=not progress, desc=f"episodes at {fidelity}")
        for f in as_completed(futs):
            eps[where[f.key]] = f.result()
            bar.update(1)
        bar.close()
    return {name: [[eps[(name, i, j)] for j in range(len(seeds))] for i in range(len(cs))]
            for name, cs in groups.items()}


def run_protocol(env_id: str, controllers: dict, episodes: int = 50, env_kwargs: dict | None = None,
                 fidelity: str = "surrogate", seed0: int = EVAL_SEED0, progress: bool = False,
                 wrap=None, dask=None, n_workers: int | None = None, retries: int = 2) -> dict:
    """Every controller on the same held-out seeds.  ``controllers``: name ->
    a controller, or a list of them (the N trained runs of one algorithm);
    a trained run is evaluated with its deterministic policy, on the
    discount it trained with (``check_gamma``).  ``wrap``: a callable
    env -> env applied to the evaluation env (a task variant that the env's
    arguments do not express; the idle reference is the unwrapped env's).
    ``dask``: None rolls the episodes one after another in this process;
    "local" on a LocalCluster of ``n_workers`` single-threaded worker
    processes (default one per core); a scheduler address (or a
    ``distributed.Client``) on that cluster; one task per (controller, seed)
    episode, each on its own env, submitted with ``retries``.  The episodes
    are the serial path's bit for bit (every episode starts from
    ``env.reset(seed)`` and ``ctrl.reset(seed)``; deterministic policies),
    in the same order.  Returns the episodes per name and run, the idle
    reference and the provenance's seeds."""
    from .evaluate import make_env

    if not (dask is None or isinstance(dask, str) or hasattr(dask, "submit")):
        raise ValueError(f"dask={dask!r}: None, 'local', a scheduler address or a distributed.Client")
    env = make_env(env_id, fidelity, env_kwargs)
    if wrap is not None:
        env = wrap(env)
    groups = {k: (list(v) if isinstance(v, (list, tuple)) else [v]) for k, v in controllers.items()}
    check_gamma({f"{k}[{i}]": c for k, cs in groups.items() for i, c in enumerate(cs)}, env)
    for cs in groups.values():
        for c in cs:
            if getattr(c, "deterministic", True) is not True:
                raise ValueError("the protocol evaluates trained runs with their deterministic policy")
    seeds = eval_seeds(episodes, seed0)
    raw = {}
    if dask is not None:
        raw = _rollouts_dask(env_id, fidelity, env_kwargs, wrap, groups, seeds, dask, n_workers, retries, progress)
    for name, cs in (groups.items() if dask is None else ()):
        raw[name] = [[rollout_protocol(env, c, s) for s in seeds] for c in cs]
        if progress:
            print(f"  {name}: {len(cs)} run(s) x {len(seeds)} episodes", flush=True)
    sur = make_env(env_id, idle_fidelity(env_kwargs, env_id), env_kwargs)
    low = idle_return(sur)
    sur.close()
    env.close()
    return {"env_id": env_id, "fidelity": fidelity, "env_kwargs": dict(env_kwargs or {}), "seeds": seeds,
            "idle_return": low, "episodes": raw}


def summarise_protocol(res: dict, reference: str | None = None, reps: int = 2000) -> dict:
    """The table of ``run_protocol``'s result: per controller the IQM of the
    per-seed normalised score (unshaped return) with its stratified
    bootstrap interval over runs (a single run: over seeds), the mean score,
    success, time to goal, unshaped return and its cost part; with
    ``reference`` (the best heuristic's name) the probability that a run
    beats it on a seed, with its interval; and the performance profiles."""
    raw, seeds = res["episodes"], res["seeds"]
    Ru = {k: np.array([[e["unshaped"] for e in run] for run in runs]) for k, runs in raw.items()}
    best = np.max(np.concatenate([m for m in Ru.values()], axis=0), axis=0)  # per seed, over every run
    low = np.full(len(seeds), res["idle_return"])
    S = {k: normalise_per_seed(m, low, best) for k, m in Ru.items()}
    taus = np.linspace(0.0, 1.0, 41)
    rows = {}
    for k, m in S.items():
        n_runs = m.shape[0]
        if n_runs > 1:  # over runs, stratified by seed (rliable)
            e = interval_estimate(m, reps=reps)
        else:  # one deterministic run: the seeds are the only sample
            e = interval_estimate(m.T, reps=reps)
        eps = [x for run in raw[k] for x in run]
        succ = np.array([x["success"] for x in eps], float)
        t = np.array([x["time"] for x in eps])
        run_means = m.mean(axis=1)
        rows[k] = {"runs": n_runs, "iqm": e["point"], "iqm_lo": e["lo"], "iqm_hi": e["hi"],
                   "ci_over": "runs" if n_runs > 1 else "seeds", "mean_score": float(m.mean()),
                   "run_mean_scores": run_means.tolist(), "success": float(succ.mean()),
                   "time": float(np.nanmean(t)) if np.isfinite(t).any() else float("nan"),
                   "unshaped": float(np.mean([x["unshaped"] for x in eps])),
                   "cost": float(np.mean([x["cost"] for x in eps])),
                   "return": float(np.mean([x["return"] for x in eps])),
                   "profile": performance_profile(m if n_runs > 1 else m.T, taus, reps=min(reps, 500))}
    out = {"rows": rows, "best_per_seed": best.tolist(), "idle_return": res["idle_return"],
           "normalised": {k: v.tolist() for k, v in S.items()}}
    if reference is not None:
        for k, m in S.items():
            if k != reference:
                rows[k]["p_beats_" + reference] = poi_interval(m, S[reference], reps=reps)
    return out


def summarise_best_heuristic(res: dict, heuristics, reps: int = 2000):
    """``summarise_protocol`` with P(run beats the best heuristic): of the
    ``heuristics`` present, the one with the highest IQM (ties: the higher
    mean score).  Returns (summary, its name)."""
    summ = summarise_protocol(res, reps=reps)
    heur = [k for k in summ["rows"] if k in tuple(heuristics)]
    if not heur:
        raise ValueError(f"none of the heuristics {tuple(heuristics)} is in the table ({sorted(summ['rows'])})")
    ref = max(heur, key=lambda k: (summ["rows"][k]["iqm"], summ["rows"][k]["mean_score"]))
    return summarise_protocol(res, reference=ref, reps=reps), ref


def transfer_gap(ref: dict, ref_summary: dict, other: dict, reps: int = 2000) -> dict:
    """The gap between two fidelities on the same seeds.  ``ref``: a
    ``run_protocol`` result (the fidelity the controllers were designed or
    trained on) and ``ref_summary`` its ``summarise_protocol``; ``other``: the
    same controllers (the same runs, in the same order) by ``run_protocol`` at
    another fidelity on a subset of ``ref``'s seeds.  Both are scored with
    ``ref``'s per-seed references (its R_idle and the best unshaped return of
    its table on that seed), so a score means the same yardstick at both
    fidelities.  Per controller: the (runs × seeds) score gap other − ref and
    unshaped-return gap, the per-run mean gaps, their mean with the
    stratified bootstrap interval over runs (a single run: over seeds),
    success and solver failures at both fidelities on those seeds."""
    seeds = list(other["seeds"])
    try:
        idx = [ref["seeds"].index(s) for s in seeds]
    except ValueError as exc:
        raise ValueError(f"the seeds {seeds} are not all among the reference's") from exc
    best = np.asarray(ref_summary["best_per_seed"], float)[idx]
    low = np.full(len(seeds), float(ref["idle_return"]))
    rows = {}
    for name, runs in other["episodes"].items():
        if name not in ref["episodes"]:
            raise ValueError(f"{name!r} is not in the reference table")
        ref_runs = ref["episodes"][name]
        if len(ref_runs) != len(runs):
            raise ValueError(f"{name!r}: {len(runs)} runs here, {len(ref_runs)} in the reference")
        for run, rr in zip(runs, ref_runs):
            if [e["seed"] for e in run] != seeds or [rr[j]["seed"] for j in idx] != seeds:
                raise ValueError(f"{name!r}: the episodes are not on the seeds {seeds}")
        Ro = np.array([[e["unshaped"] for e in run] for run in runs])
        Rr = np.array([[rr[j]["unshaped"] for j in idx] for rr in ref_runs])
        So, Sr = normalise_per_seed(Ro, low, best), normalise_per_seed(Rr, low, best)
        G, Gu = So - Sr, Ro - Rr
        mean = lambda m: float(np.mean(m))  # noqa: E731  (equal seeds per run: the mean of the run means)
        one = G.shape[0] == 1
        e = interval_estimate(G.T if one else G, func=mean, reps=reps)
        eu = interval_estimate(Gu.T if one else Gu, func=mean, reps=reps)
        rows[name] = {"runs": int(G.shape[0]), "ci_over": "seeds" if one else "runs",
                      "score_ref": float(Sr.mean()), "score_other": float(So.mean()),
                      "gap": e["point"], "gap_lo": e["lo"], "gap_hi": e["hi"],
                      "run_gaps": G.mean(axis=1).tolist(), "gap_matrix": G.tolist(),
                      "unshaped_ref": float(Rr.mean()), "unshaped_other": float(Ro.mean()),
                      "unshaped_gap": eu["point"], "unshaped_gap_lo": eu["lo"], "unshaped_gap_hi": eu["hi"],
                      "success_ref": float(np.mean([rr[j]["success"] for rr in ref_runs for j in idx])),
                      "success_other": float(np.mean([x["success"] for run in runs for x in run])),
                      "solver_failures": int(sum("solver_failure" in x for run in runs for x in run)),
                      "episodes": int(G.size)}
    return {"seeds": seeds, "fidelity_ref": ref["fidelity"], "fidelity_other": other["fidelity"], "rows": rows}


def markdown_transfer(gap: dict) -> str:
    fr, fo = gap["fidelity_ref"], gap["fidelity_other"]
    s = gap["seeds"]
    lines = [f"Transfer from `{fr}` to `{fo}` on the held-out seeds {s[0]}–{s[-1]} ({len(s)}), the same for every "
             f"controller; both scored with the `{fr}` table's per-seed references.  Gap = {fo} − {fr}, per "
             "(run, seed); its mean with the 95 % stratified bootstrap interval (over runs; for a single run over "
             "seeds).", "",
             f"| controller | runs | score at {fr} | score at {fo} | gap [95 % CI] | per-run gaps | "
             f"unshaped return at {fr} | at {fo} | return gap [95 % CI] | success at {fr} | at {fo} | "
             "solver failures |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for k, r in gap["rows"].items():
        lines.append(f"| {k} | {r['runs']} | {r['score_ref']:.3f} | {r['score_other']:.3f} | {r['gap']:+.3f} "
                     f"[{r['gap_lo']:+.3f}, {r['gap_hi']:+.3f}] | "
                     + ", ".join(f"{g:+.3f}" for g in r["run_gaps"])
                     + f" | {r['unshaped_ref']:.2f} | {r['unshaped_other']:.2f} | {r['unshaped_gap']:+.2f} "
                     f"[{r['unshaped_gap_lo']:+.2f}, {r['unshaped_gap_hi']:+.2f}] | {100 * r['success_ref']:.0f}% | "
                     f"{100 * r['success_other']:.0f}% | {r['solver_failures']}/{r['episodes']} |")
    return "\n".join(lines)


def from_compare_2d(result: dict, exclude=("dp",)) -> dict:
    """``from_compare`` for a ``compare_2d`` result."""
    return from_compare(result, exclude)


def markdown_protocol(res: dict, summ: dict, title: str, reference: str | None = None) -> str:
    s = res["seeds"]
    lines = [f"**{title}** ({res['env_id']}, fidelity `{res['fidelity']}`"
             + (f", {res['env_kwargs']}" if res["env_kwargs"] else "") + f"): {len(s)} held-out seeds "
             f"{s[0]}–{s[-1]}, the same for every controller, deterministic policies.  Score: per seed "
             f"(R − R_idle)/(R_best − R_idle) of the unshaped return, R_idle = {res['idle_return']:.3f}; IQM "
             "with its 95 % stratified bootstrap interval (over runs; for a single run over seeds).", "",
             "| controller | runs | IQM score [95 % CI] | mean score | success | time to goal [T] | unshaped return "
             "| cost part | env return |" + (f" P(run beats {reference}) [95 % CI] |" if reference else ""),
             "|---|---|---|---|---|---|---|---|---|" + ("---|" if reference else "")]
    for k, r in summ["rows"].items():
        p = r.get("p_beats_" + reference) if reference else None
        lines.append(f"| {k} | {r['runs']} | {r['iqm']:.3f} [{r['iqm_lo']:.3f}, {r['iqm_hi']:.3f}] | "
                     f"{r['mean_score']:.3f} | {100 * r['success']:.0f}% | "
                     + (f"{r['time']:.0f}" if math.isfinite(r["time"]) else "–") + f" | {r['unshaped']:.2f} | "
                     f"{r['cost']:.3f} | {r['return']:.2f} |"
                     + ((f" {p['point']:.2f} [{p['lo']:.2f}, {p['hi']:.2f}] |" if p else " – |") if reference else ""))
    return "\n".join(lines)


def profile_figure(summaries: dict, path) -> None:
    """Performance profiles (fraction of (run, seed) scores above τ, with
    the 95 % band), one panel per table of ``summaries`` (title -> summary)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(summaries)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.4), squeeze=False)
    for ax, (title, summ) in zip(axes[0], summaries.items()):
        for i, (k, r) in enumerate(summ["rows"].items()):
            if k == "random":
                continue
            p = r["profile"]
            ax.plot(p["tau"], p["profile"], color=f"C{i}", label=f"{k} ({r['runs']} run{'s' * (r['runs'] > 1)})")
            ax.fill_between(p["tau"], p["lo"], p["hi"], color=f"C{i}", alpha=0.2, lw=0)
        ax.set_xlabel("normalised score τ")
        ax.set_title(title, fontsize=9)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("fraction of (run, seed) scores > τ")
    axes[0, -1].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
