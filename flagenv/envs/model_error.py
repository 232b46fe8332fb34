"""The error of the stiffness modes' reduced models against fsi in the loop
(issue 11, section 2): the same held-out random switching sequences run on
``fidelity="fsi"`` (the truth) and on each reduced model (``transient``,
``quasistatic``), compared beat by beat.

    python -m flagenv.envs.model_error                       # 20 sequences of 100 beats, the shipped data
    python -m flagenv.envs.model_error --sequences 3 --beats 30 --json out.json

A sequence holds each command (a random discrete level of the action space)
for a random 2..``max_hold`` control steps; the draws come from ``seed``, so
they share nothing with the step responses the transient model is
calibrated on.  Reported per model, over the sequences: the RMS error of U
per step [λ/T] (also relative to the fsi's RMS U), and the error of the
distance travelled, |Σ U_model − Σ U_fsi| dt, relative to the fsi's path
length Σ |U_fsi| dt.  Every env starts from the same reset (the settled
gait at level 0) and runs in a channel long enough that no end wall is met.

The fsi runs, one task per sequence, go to a Dask cluster (a LocalCluster
with a worker per core by default, ``--dask ADDRESS`` for a real one) and
into a JSON-lines store (``--store``; an interrupted run resumes from it);
the reduced models run in the calling process, in seconds.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

import gymnasium as gym
import numpy as np


def switching_sequences(space, n_sequences: int, n_steps: int, seed: int = 12345, max_hold: int = 6) -> list:
    """``n_sequences`` lists of ``n_steps`` actions of ``space`` (Discrete or
    MultiDiscrete), each command held for 2..max_hold steps."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_sequences):
        acts = []
        while len(acts) < n_steps:
            if isinstance(space, gym.spaces.MultiDiscrete):
                a = np.array([int(rng.integers(n)) for n in space.nvec], dtype=np.int64)
            else:
                a = int(rng.integers(space.n))
            acts += [a] * int(rng.integers(2, max_hold + 1))
        out.append(acts[:n_steps])
    return out


def _make(env_id: str, fidelity: str, kw: dict, extra: dict | None = None):
    return gym.make(env_id, fidelity=fidelity, **{**kw, **(extra or {})}).unwrapped


STORE_FORMAT = "flagenv-model-error-fsi/1"
_ENVS: dict = {}  # per worker process: the fsi env of a run's fixed settings


def _fsi_sequence(fixed: dict, point: dict) -> dict:
    """Dask task: the fsi env's U per step on sequence ``point["sequence"]``."""
    key = json.dumps(fixed, sort_keys=True)
    if key not in _ENVS:
        _ENVS.clear()
        _ENVS[key] = _make(fixed["env_id"], "fsi", fixed["env_kwargs"], fixed["fsi_kwargs"])
    env = _ENVS[key]
    k = int(point["sequence"])
    acts = switching_sequences(env.action_space, fixed["sequences"], fixed["steps"], fixed["seed"])[k]
    before = dict(env.solver_stats())
    t0 = time.perf_counter()
    U = _run({"fsi": env}, [acts], False, seeds=[k])[0]["fsi"]
    after = env.solver_stats()
    return {"point": {"sequence": k}, "U": U, "wall_s": time.perf_counter() - t0,
            "env_steps": after["env_steps"] - before["env_steps"],
            "step_wall_s": after["step_wall_s"] - before["step_wall_s"]}


def _run(envs: dict, seqs: list, progress: bool, seeds=None) -> list:
    """U per step [λ/T] of every env on every sequence; each sequence starts
    from ``reset(seed=k)``."""
    from tqdm import tqdm

    traces = []
    for i, acts in enumerate(tqdm(seqs, desc="reduced models", disable=not progress)):
        k = i if seeds is None else seeds[i]
        U = {}
        for name, env in envs.items():
            env.reset(seed=k)
            U[name] = [float(env.step(a)[4]["U"]) for a in acts]
        traces.append(U)
    return traces


def score(traces: list, models, dt: float) -> tuple:
    """Each model's errors against the traces' "fsi" (module docstring):
    returns (fsi RMS U averaged over sequences, {model: errors})."""
    per = {m: {"rms_U": [], "distance": []} for m in models}
    U_rms_fsi = []
    for U in traces:
        ref = np.asarray(U["fsi"])
        U_rms_fsi.append(float(np.sqrt(np.mean(ref ** 2))))
        path = float(np.abs(ref).sum() * dt)
        for m in models:
            u = np.asarray(U[m])
            per[m]["rms_U"].append(float(np.sqrt(np.mean((u - ref) ** 2))))
            per[m]["distance"].append(abs(float((u.sum() - ref.sum()) * dt)) / path if path > 0 else math.nan)
    scale = float(np.mean(U_rms_fsi))
    out = {}
    for m in models:
        r, d = np.asarray(per[m]["rms_U"]), np.asarray(per[m]["distance"])
        out[m] = {"rms_U_mean": float(r.mean()), "rms_U_max": float(r.max()),
                  "rms_U_rel": float(r.mean()) / scale if scale > 0 else math.nan,
                  "distance_rel_mean": float(np.nanmean(d)), "distance_rel_max": float(np.nanmax(d)),
                  "per_sequence": per[m]}
    return scale, out


def _score_reduced(env_id: str, kw: dict, models, fsi_U: list, ks: list, n_sequences: int, n_steps: int, seed: int,
                   progress: bool, extra: dict | None = None) -> tuple:
    """The reduced models run on sequences ``ks`` (of the run's
    ``n_sequences`` drawn from ``seed``) and scored against the fsi's U per
    step ``fsi_U`` (one list per entry of ``ks``).  ``extra`` goes to the
    reduced envs only.  Returns (traces, beats per step, fsi RMS U, errors)."""
    envs = {m: _make(env_id, m, kw, extra) for m in models}
    env = next(iter(envs.values()))
    seqs = switching_sequences(env.action_space, n_sequences, n_steps, seed)
    traces = [{"fsi": U, **u} for U, u in zip(fsi_U, _run(envs, [seqs[k] for k in ks], progress, seeds=ks))]
    dt = float(env.step_beats)
    scale, errors = score(traces, models, dt)
    return traces, dt, scale, errors


def model_error(*, env_id: str = "flagenv/Reach-v0", models=("transient", "quasistatic"), n_sequences: int = 20,
                n_steps: int = 100, seed: int = 12345, fsi_kwargs: dict | None = None, progress: bool = False,
                client=None, store=None, partial: bool = False, **env_kwargs) -> dict:
    """Run the sequences on fsi (Dask, module docstring) and on each model.
    ``env_kwargs`` go to every env (``action_mode`` defaults to
    "stiffness"); ``fsi_kwargs`` only to the fsi env (e.g. ``fsi_options``).
    ``client``: a dask Client, a scheduler address or None (a LocalCluster);
    ``store``: the resume file.  ``partial``: solve nothing new and score
    the sequences the store already holds (an unfinished run, labelled
    "sequences_scored" < "sequences").  Returns {"models": {model: errors},
    "sequences", "steps", "U_traces" (per sequence: model -> U per step
    [λ/T]), ...}."""
    from ..fidelity._build import solve_points

    kw = {"action_mode": "stiffness", "channel_length": 1000.0, **env_kwargs}
    fixed = {"env_id": env_id, "env_kwargs": kw, "fsi_kwargs": dict(fsi_kwargs or {}), "sequences": n_sequences,
             "steps": n_steps, "seed": seed}
    t0 = time.perf_counter()
    done, stats = solve_points([{"sequence": k} for k in range(n_sequences)], fixed, _fsi_sequence,
                               axes=("sequence",), store_format=STORE_FORMAT, client=client, store=store,
                               progress=progress, desc="fsi sequences", max_points=0 if partial else None)
    ks = [k for k in range(n_sequences) if (float(k),) in done]
    if not ks:
        raise ValueError(f"store={store!r} holds no finished sequence of this run")
    fsi = [done[(float(k),)] for k in ks]
    traces, dt, scale, errors = _score_reduced(env_id, kw, models, [f["U"] for f in fsi], ks, n_sequences, n_steps,
                                               seed, progress)
    steps, wall = sum(f["env_steps"] for f in fsi), sum(f["step_wall_s"] for f in fsi)
    return {"env_id": env_id, "env_kwargs": kw, "fsi_kwargs": fixed["fsi_kwargs"], "sequences": n_sequences,
            "sequences_scored": len(ks), "scored": ks,
            "steps": n_steps, "beats_per_step": dt, "seed": seed, "fsi_rms_U": scale,
            "wall_s": round(time.perf_counter() - t0, 1),
            "fsi_stats": {"env_steps": steps, "step_wall_s": wall, "steps_per_s": steps / wall if wall > 0 else None,
                          "sequences_reused": stats["reused"], "sequences_solved": stats["computed"]},
            "models": errors, "U_traces": traces}


def rescore(result: dict, models=("transient", "quasistatic"), progress: bool = False, **model_kwargs) -> dict:
    """The reduced models rerun on a saved result's sequences (the same
    env kwargs and seed) and scored against its fsi traces, which are
    kept: the truth costs hours, the reduced models seconds.
    ``model_kwargs`` go to the reduced envs only (e.g. ``stiffness_map``)."""
    ks = result.get("scored", list(range(result["sequences"])))
    traces, _, scale, errors = _score_reduced(result["env_id"], result["env_kwargs"], models,
                                              [old["fsi"] for old in result["U_traces"]], ks, result["sequences"],
                                              result["steps"], result["seed"], progress, model_kwargs)
    return {**result, "models": errors, "U_traces": traces, "fsi_rms_U": scale,
            "rescored_with": {k: str(v) for k, v in model_kwargs.items()}}


def sequence_drive(result: dict, weight: float = 1.0, name: str = "training sequences"):
    """A saved result's sequences as a calibration drive for the transient
    model (``flagenv.fidelity.transient.Drive``): the material's ln Fm at
    every substep, recorded from the env itself (its material lag and
    substeps) by replaying the actions on the quasi-static model, and the
    fsi's U per step.  Stiffness mode at one height, a whole beat per step."""
    from ..fidelity.transient import Drive, table_lines

    kw = result["env_kwargs"]
    if kw.get("action_mode", "stiffness") != "stiffness":
        raise ValueError(f"a drive needs action_mode 'stiffness' (one height), got {kw.get('action_mode')!r}")
    env = _make(result["env_id"], "quasistatic", kw)
    if float(env.step_beats) != 1.0:
        raise ValueError(f"a drive needs one beat per step, got step_beats={env.step_beats}")
    seqs = switching_sequences(env.action_space, result["sequences"], result["steps"], result["seed"])
    ks = result.get("scored", list(range(result["sequences"])))
    b = env.backend
    record = []
    inner = b.substep

    def substep(H_mid, lnFm_mid, key, dt):
        record.append((lnFm_mid, key))
        return inner(H_mid, lnFm_mid, key, dt)

    b.substep = substep
    targets, keys, phi0 = [], None, []
    try:
        for k in ks:
            record.clear()
            env.reset(seed=k)
            phi0.append(float(b.get_hidden()))
            for a in seqs[k]:
                env.step(a)
            targets.append([b.hair.target(v) for v, _ in record])
            kk = [key for _, key in record[:env.n_substeps]]
            if keys is not None and kk != keys:
                raise ValueError("the substeps' phase windows differ between sequences")
            keys = kk
    finally:
        del b.substep
    n = env.n_substeps
    if [(round(k[0] * n, 9), round(k[1] * n, 9)) for k in keys] != [(j, 1.0) for j in range(n)]:
        raise ValueError(f"a drive needs the beat's substeps in order from phase 0, got keys {keys}")
    U = np.array([t["fsi"] for t in result["U_traces"]], float)
    return Drive(name, np.array(phi0), np.array(targets), table_lines(b.table, env.H_fixed, env.n_substeps), U,
                 float(env.dt), weight)


def table(result: dict) -> str:
    """The result as a markdown table."""
    lines = ["| model | RMS U error [λ/T] (mean, max) | relative to fsi RMS U | distance error (mean, max) |",
             "|---|---|---|---|"]
    for m, e in result["models"].items():
        lines.append(f"| {m} | {e['rms_U_mean']:.3g}, {e['rms_U_max']:.3g} | {e['rms_U_rel']:.1%} | "
                     f"{e['distance_rel_mean']:.2%}, {e['distance_rel_max']:.2%} |")
    return "\n".join(lines)


def plot(result: dict, path, n_sequences: int = 2) -> None:
    """U per step of fsi and of each model on the first sequences, each with
    a panel of the models' error (model − fsi) below it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = min(n_sequences, len(result["U_traces"]))
    fig, axes = plt.subplots(2 * n, 1, figsize=(9, 3.6 * n), sharex=True, squeeze=False,
                             gridspec_kw={"height_ratios": [2, 1] * n})
    styles = {"fsi": dict(color="k", lw=2.0), "transient": dict(color="C0", lw=1.2),
              "quasistatic": dict(color="C3", lw=1.0, ls="--")}
    for k in range(n):
        ax, err = axes[2 * k, 0], axes[2 * k + 1, 0]
        tr = result["U_traces"][k]
        ref = np.asarray(tr["fsi"])
        steps = np.arange(1, ref.size + 1)
        for name, U in tr.items():
            ax.plot(steps, U, label=name, **styles.get(name, {}))
            if name != "fsi":
                e = np.asarray(U) - ref
                err.plot(steps, e, label=f"{name} (RMS {np.sqrt(np.mean(e ** 2)):.2g})", **styles.get(name, {}))
        err.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel("U per step [λ/T]")
        err.set_ylabel("model − fsi [λ/T]")
        err.legend(fontsize=7, ncol=2, loc="lower right")
        ax.set_title(f"sequence {k}", fontsize=9)
    axes[0, 0].legend(fontsize=8, ncol=3)
    axes[-1, 0].set_xlabel(f"control step ({result['beats_per_step']:g} beat each)")
    fig.suptitle(f"{result['env_id']} {result['env_kwargs'].get('action_mode')}: reduced models vs fsi in the loop")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env-id", default="flagenv/Reach-v0")
    ap.add_argument("--action-mode", default="stiffness", choices=("stiffness", "both"))
    ap.add_argument("--sequences", type=int, default=20)
    ap.add_argument("--beats", type=int, default=100, help="control steps per sequence (1 beat each)")
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--stiffness-time", type=float, default=1.0, help="the material's lag [T]")
    ap.add_argument("--H-min", type=float, default=None, help="both mode: the lowest height (fsi needs > 0)")
    ap.add_argument("--json", default=None, help="write the full result here")
    ap.add_argument("--dask", default=None, metavar="ADDRESS", help="Dask scheduler (default: a LocalCluster)")
    ap.add_argument("--store", default=None, help="JSON-lines store of the finished fsi sequences (resume file)")
    ap.add_argument("--partial", action="store_true",
                    help="with --store: run no fsi, score the sequences the store holds (an unfinished run)")
    ap.add_argument("--plot", default=None, help="write a figure of U per step (first two sequences) here")
    ap.add_argument("--from-json", default=None, help="no fsi runs: the table (and --plot) of a saved result")
    ap.add_argument("--rescore", action="store_true",
                    help="with --from-json: rerun the reduced models (today's tables) against its fsi traces; "
                         "--json writes the rescored result")
    ap.add_argument("--transient-model", default=None,
                    help="with --from-json: rescore the transient model of this file (default: the shipped one)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    if args.from_json:
        with open(args.from_json) as fh:
            res = json.load(fh)
        if args.rescore or "models" not in res or args.transient_model:  # fsi traces only: always rescored
            extra = {"transient_model": args.transient_model} if args.transient_model else {}
            res = rescore(res, progress=not args.quiet, **extra)
            if args.json:
                with open(args.json, "w") as fh:
                    json.dump(res, fh, indent=1)
        print(table(res))
        if args.plot:
            plot(res, args.plot)
        return 0
    kw = {"action_mode": args.action_mode, "stiffness_time": args.stiffness_time}
    if args.H_min is not None:
        kw["H_min"] = args.H_min
    res = model_error(env_id=args.env_id, n_sequences=args.sequences, n_steps=args.beats, seed=args.seed,
                      progress=not args.quiet, client=args.dask, store=args.store,
                      partial=args.partial, **kw)
    from flagenv.fidelity._build import git_commit, package_tree_clean

    res["provenance"] = {"command": "python -m flagenv.envs.model_error " + " ".join(sys.argv[1:] if argv is None else argv),
                         "git_commit": git_commit(), "package_tree_clean": package_tree_clean()}
    print(table(res))
    print(f"fsi RMS U {res['fsi_rms_U']:.4g} λ/T; {res['sequences_scored']} of {res['sequences']} sequences "
          f"x {res['steps']} steps; "
          f"{res['wall_s']} s; fsi {res['fsi_stats'].get('steps_per_s')} steps/s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)
    if args.plot:
        plot(res, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
