"""The ``flagenv train`` and ``flagenv evaluate`` subcommands.

    flagenv train --env flagenv/Reach-v0 --algo ppo --timesteps 200000 --out runs/ppo_reach [--resume]
    flagenv evaluate --model runs/ppo_reach --fidelity bem --episodes 50

``register(subparsers)`` is called by ``flagenv.cli.build_parser``.  This
module imports only the standard library and ``flagenv.physics.params`` at
import time: stable-baselines3 and torch are imported when a subcommand runs,
after its input is checked, so ``flagenv velocity`` stays light and bad input
is refused in well under a second.
"""
from __future__ import annotations

import json
import math
import os
import sys

from flagenv.physics.params import check_int, check_range

# Input checks shared with ``flagenv.cli`` (which sits above this module).
# Each raises ValueError with a one-line message naming the flag and what it
# accepts; ``flagenv.cli.main`` prints it and exits 2.  They run before any
# long work (and before torch is imported).


def make_env_or_refuse(flag: str, env_id: str, **kwargs):
    """``gym.make(env_id, **kwargs)``, with an unknown id or an argument the
    environment refuses turned into a one-line ValueError.  Making a flagenv
    environment takes milliseconds; the caller closes it."""
    import gymnasium as gym

    import flagenv  # noqa: F401  (registers the ids)

    try:
        return gym.make(env_id, **kwargs)
    except gym.error.Error as exc:  # unknown id or version
        ids = ", ".join(sorted(k for k in gym.registry if k.startswith("flagenv/")))
        raise ValueError(f"{flag} {env_id!r}: {exc} (flagenv ids: {ids})") from None
    except TypeError as exc:  # an argument the environment does not take
        raise ValueError(f"{flag} {env_id!r}: {exc}") from None


def check_output(flag: str, path, *, folder: bool = False) -> None:
    """Refuse an output path that cannot be written, before the work that
    would fill it: a file needs an existing, writable folder; a folder (made
    with its parents where missing) needs its nearest existing ancestor to be
    a writable folder."""
    p = os.path.abspath(os.fspath(path))
    if folder:
        while not os.path.exists(p):
            p = os.path.dirname(p)
        where = p
    elif os.path.isdir(p):
        raise ValueError(f"{flag} {path}: is a folder; give a file path")
    else:
        where = os.path.dirname(p)
    if not os.path.isdir(where):
        what = "is a file, not a folder" if os.path.exists(where) else "does not exist"
        raise ValueError(f"{flag} {path}: {where} {what} (the output needs an existing, writable folder)")
    if not os.access(where, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {path}: the folder {where} is not writable")


def _kv(spec: str):
    if "=" not in spec:
        raise ValueError(f"--env-kwarg {spec!r}: expected KEY=VALUE")
    k, v = spec.split("=", 1)
    try:
        v = json.loads(v)
    except json.JSONDecodeError:
        pass
    return k, v


def cmd_train(args) -> int:
    if args.timesteps is not None:
        check_int("--timesteps", args.timesteps, 1, math.inf)
    for flag, value in (("--n-envs", args.n_envs), ("--eval-freq", args.eval_freq), ("--save-freq", args.save_freq)):
        if value is not None:
            check_int(flag, value, 1, math.inf)
    check_int("--seed", args.seed, 0, 2**32 - 1)
    if args.hyperparams is not None and not os.path.isfile(args.hyperparams):
        raise ValueError(f"--hyperparams {args.hyperparams}: no such YAML file")
    check_output("--out", args.out, folder=True)
    if args.tensorboard is not None:
        check_output("--tensorboard", args.tensorboard, folder=True)
    if args.resume and not os.path.isdir(args.out):
        raise ValueError(f"--resume: no run directory {args.out} to resume")
    kw = dict(_kv(s) for s in args.env_kwarg)
    mode = getattr(args, "mode", None)
    try:  # the stiffness modes need their data files: a missing one is refused here in one line
        make_env_or_refuse("--env", args.env, **({"action_mode": mode} if mode else {}), **kw).close()
    except FileNotFoundError as exc:
        raise ValueError(f"--mode {mode}: {exc}") from None

    from .train import train

    try:
        cfg = train(args.env, args.algo, args.timesteps, args.out, seed=args.seed, resume=args.resume,
                    hyperparams=args.hyperparams, env_kwargs=kw or None, n_envs=args.n_envs,
                    eval_freq=args.eval_freq, save_freq=args.save_freq, progress=not args.quiet,
                    tensorboard=args.tensorboard, mode=mode)
    except FileNotFoundError as exc:
        raise ValueError(str(exc)) from None
    if not args.quiet:
        print(f"trained {cfg['algo']} on {cfg['env_id']}: {cfg['num_timesteps']} steps, "
              f"{cfg['wall_s']:.0f} s; model in {args.out}/model.zip")
    return 0


def evaluator_for(model_path):
    """The evaluation of a trained run: ``agents.evaluate.evaluate_model``,
    or the stiffness modes' (``flex_eval``, the transient model is the
    reference) or the 2-D steering tasks' (``steer_eval``, their own
    rollout and bound), by the run's config."""
    import json
    from pathlib import Path

    from flagenv.envs.registration import ENV_IDS_2D

    from .evaluate import evaluate_model
    from .flex_eval import evaluate_flex_model, is_flex_run

    if is_flex_run(model_path):
        return evaluate_flex_model
    p = Path(model_path)
    cfg = (p if p.is_dir() else p.parent) / "config.json"
    if cfg.exists() and json.loads(cfg.read_text()).get("env_id") in ENV_IDS_2D:
        from .steer_eval import evaluate_model_2d

        return evaluate_model_2d
    return evaluate_model


def cmd_evaluate(args) -> int:
    from pathlib import Path

    from flagenv.envs.base import FIDELITIES

    check_int("--episodes", args.episodes, 1, math.inf)
    check_int("--fsi-episodes", args.fsi_episodes, 1, math.inf)
    check_range("--fsi-Fm", args.fsi_Fm, 0.0, math.inf, lo_open=True)
    check_range("--fsi-hair-quantum", args.fsi_hair_quantum, 0.0, math.inf, lo_open=True)
    fids = [f for spec in args.fidelity for f in spec.split(",") if f]
    for f in fids:
        if f not in FIDELITIES:
            raise ValueError(f"--fidelity {f!r} is not one of {FIDELITIES}")
    p = Path(args.model)
    if p.is_dir() and not (p / "model.zip").is_file():
        raise ValueError(f"--model {args.model}: no model.zip in this run directory (is the training finished?)")
    if not p.exists():
        raise ValueError(f"--model {args.model}: no such run directory or model file")
    out = Path(args.out) if args.out else (p if p.is_dir() else p.parent)
    check_output("--out", out, folder=True)
    kw = dict(_kv(s) for s in args.env_kwarg)

    evaluate_model = evaluator_for(args.model)
    try:
        r = evaluate_model(args.model, fidelities=fids or ["surrogate"], episodes=args.episodes, out=args.out,
                           baselines=not args.no_baselines, oracle=not args.no_oracle, fsi_Fm=args.fsi_Fm,
                           fsi_episodes=args.fsi_episodes, fsi_hair_quantum=args.fsi_hair_quantum,
                           progress=not args.quiet, env_kwargs=kw or None)
    except FileNotFoundError as exc:
        raise ValueError(str(exc)) from None
    print(r["markdown"])
    if args.plots:
        from . import plots

        plots.return_bars(r["results"], out / "returns.png")
        first = next(iter(r["results"].values()))
        plots.trajectories(first["episodes_raw"], out / "trajectories.png")
        print(f"wrote {out / 'returns.png'} and {out / 'trajectories.png'}", file=sys.stderr)
    return 0


def register(sub) -> None:
    """Add ``train`` and ``evaluate`` to the ``flagenv`` subparsers."""
    t = sub.add_parser("train", help="train a stable-baselines3 agent (PPO discrete, SAC continuous)")
    t.add_argument("--env", default="flagenv/Reach-v0", help="env id (default flagenv/Reach-v0)")
    t.add_argument("--algo", choices=("ppo", "sac", "recurrent_ppo", "ppo_lstm"), default=None,
                   help="default: ppo for discrete actions, sac for continuous; recurrent_ppo (= the zoo's "
                        "ppo_lstm, sb3-contrib's RecurrentPPO) for the stiffness modes' hidden hair state")
    t.add_argument("--mode", choices=("height", "stiffness", "both"), default=None,
                   help="action mode: the YAML entry <env>:<mode> (default: height); pass the data with "
                        "--env-kwarg stiffness_map=\"PATH\" --env-kwarg transient_model=\"PATH\"")
    t.add_argument("--timesteps", type=int, default=None, help="total steps of the run (default: the YAML's)")
    t.add_argument("--out", default="runs/ppo_reach", help="run directory (default runs/ppo_reach)")
    t.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--hyperparams", default=None, help="YAML file (default agents/hyperparams/<algo>.yml)")
    t.add_argument("--n-envs", type=int, default=None, help="override the YAML's n_envs")
    t.add_argument("--env-kwarg", action="append", default=[], metavar="KEY=VALUE",
                   help="extra env argument (JSON value), repeatable")
    t.add_argument("--eval-freq", type=int, default=10_000, help="EvalCallback period in steps")
    t.add_argument("--save-freq", type=int, default=25_000, help="checkpoint period in steps")
    t.add_argument("--tensorboard", default=None, metavar="DIR", help="TensorBoard log dir (default OUT/tb)")
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(func=cmd_train)
    e = sub.add_parser("evaluate", help="evaluate a trained run against the baselines and the oracle")
    e.add_argument("--model", required=True, help="run directory (or its model.zip)")
    e.add_argument("--fidelity", action="append", default=[],
                   help="surrogate (default), rft, bem, fsi; repeat or comma-separate; the surrogate is always "
                   "evaluated too, as the reference of the transfer gap")
    e.add_argument("--episodes", type=int, default=50, help="episodes per controller (default 50)")
    e.add_argument("--fsi-Fm", type=float, default=0.05, help="flexibility number at fidelity fsi (default 0.05)")
    e.add_argument("--fsi-episodes", type=int, default=2, help="episodes at fidelity fsi (default 2)")
    e.add_argument("--fsi-hair-quantum", type=float, default=0.03125,
                   help="at fsi, solve the flexible cycle only at multiples of this height [λ] (default 0.03125: "
                        "the 5 discrete levels; one FSI cycle takes minutes)")
    e.add_argument("--env-kwarg", action="append", default=[], metavar="KEY=VALUE",
                   help="override an env argument of the run (JSON value), repeatable")
    e.add_argument("--no-baselines", action="store_true", help="evaluate the model alone")
    e.add_argument("--no-oracle", action="store_true", help="skip the dynamic-programming oracle")
    e.add_argument("--out", default=None, help="output directory (default: the run directory)")
    e.add_argument("--plots", action="store_true", help="also write returns.png and trajectories.png")
    e.add_argument("--quiet", action="store_true")
    e.set_defaults(func=cmd_evaluate)
