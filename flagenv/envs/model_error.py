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


def model_error(*, env_id: str = "flagenv/Reach-v0", models=("transient", "quasistatic"), n_sequences: int = 20,
                n_steps: int = 100, seed: int = 12345, fsi_kwargs: dict | None = None, **env_kwargs) -> dict:
    """Run the sequences on fsi and on each model (module docstring).
    ``env_kwargs`` go to every env (``action_mode`` defaults to
    "stiffness"); ``fsi_kwargs`` only to the fsi env (e.g. ``fsi_options``).
    Returns {"models": {model: errors}, "sequences", "steps", ...}."""
    kw = {"action_mode": "stiffness", "channel_length": 1000.0, **env_kwargs}
    fsi = gym.make(env_id, fidelity="fsi", **kw, **(fsi_kwargs or {})).unwrapped
    reduced = {m: gym.make(env_id, fidelity=m, **kw).unwrapped for m in models}
    seqs = switching_sequences(fsi.action_space, n_sequences, n_steps, seed)
    dt = fsi.step_beats
    per = {m: {"rms_U": [], "distance": []} for m in models}
    U_rms_fsi, t0 = [], time.perf_counter()
    for k, acts in enumerate(seqs):
        U = {}
        for name, env in (("fsi", fsi), *reduced.items()):
            env.reset(seed=k)
            U[name] = np.array([env.step(a)[4]["U"] for a in acts])
        ref = U["fsi"]
        U_rms_fsi.append(float(np.sqrt(np.mean(ref ** 2))))
        path = float(np.abs(ref).sum() * dt)
        for m in models:
            per[m]["rms_U"].append(float(np.sqrt(np.mean((U[m] - ref) ** 2))))
            per[m]["distance"].append(abs(float((U[m].sum() - ref.sum()) * dt)) / path if path > 0 else math.nan)
    scale = float(np.mean(U_rms_fsi))
    out = {"env_id": env_id, "env_kwargs": {k: v for k, v in kw.items() if k != "fsi_options"}, "sequences": n_sequences,
           "steps": n_steps, "beats_per_step": dt, "seed": seed, "fsi_rms_U": scale,
           "wall_s": round(time.perf_counter() - t0, 1), "fsi_stats": fsi.solver_stats(), "models": {}}
    for m in models:
        r = np.asarray(per[m]["rms_U"])
        d = np.asarray(per[m]["distance"])
        out["models"][m] = {"rms_U_mean": float(r.mean()), "rms_U_max": float(r.max()),
                            "rms_U_rel": float(r.mean()) / scale if scale > 0 else math.nan,
                            "distance_rel_mean": float(np.nanmean(d)), "distance_rel_max": float(np.nanmax(d)),
                            "per_sequence": per[m]}
    return out


def table(result: dict) -> str:
    """The result as a markdown table."""
    lines = ["| model | RMS U error [λ/T] (mean, max) | relative to fsi RMS U | distance error (mean, max) |",
             "|---|---|---|---|"]
    for m, e in result["models"].items():
        lines.append(f"| {m} | {e['rms_U_mean']:.3g}, {e['rms_U_max']:.3g} | {e['rms_U_rel']:.1%} | "
                     f"{e['distance_rel_mean']:.2%}, {e['distance_rel_max']:.2%} |")
    return "\n".join(lines)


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
    args = ap.parse_args(argv)
    kw = {"action_mode": args.action_mode, "stiffness_time": args.stiffness_time}
    if args.H_min is not None:
        kw["H_min"] = args.H_min
    res = model_error(env_id=args.env_id, n_sequences=args.sequences, n_steps=args.beats, seed=args.seed, **kw)
    print(table(res))
    print(f"fsi RMS U {res['fsi_rms_U']:.4g} λ/T; {res['sequences']} sequences x {res['steps']} steps; "
          f"{res['wall_s']} s; fsi {res['fsi_stats'].get('steps_per_s')} steps/s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
