"""The ``flagenv train`` and ``flagenv evaluate`` subcommands.

    flagenv train --env flagenv/Reach-v0 --algo ppo --timesteps 200000 --out runs/ppo_reach [--resume]
    flagenv evaluate --model runs/ppo_reach --fidelity bem --episodes 50

``register(subparsers)`` is called by ``flagenv.cli.build_parser``.  This
module imports only argparse at import time: stable-baselines3 and torch are
imported when a subcommand runs, so ``flagenv velocity`` stays light.
"""
from __future__ import annotations

import json
import sys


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
    from .train import train

    if args.timesteps is not None and args.timesteps < 1:
        raise ValueError(f"--timesteps {args.timesteps}: must be >= 1")
    kw = dict(_kv(s) for s in args.env_kwarg)
    try:
        cfg = train(args.env, args.algo, args.timesteps, args.out, seed=args.seed, resume=args.resume,
                    hyperparams=args.hyperparams, env_kwargs=kw or None, n_envs=args.n_envs,
                    eval_freq=args.eval_freq, save_freq=args.save_freq, progress=not args.quiet,
                    tensorboard=args.tensorboard)
    except FileNotFoundError as exc:
        raise ValueError(str(exc)) from None
    if not args.quiet:
        print(f"trained {cfg['algo']} on {cfg['env_id']}: {cfg['num_timesteps']} steps, "
              f"{cfg['wall_s']:.0f} s; model in {args.out}/model.zip")
    return 0


def cmd_evaluate(args) -> int:
    from pathlib import Path

    from .evaluate import evaluate_model

    if args.episodes < 1:
        raise ValueError(f"--episodes {args.episodes}: must be >= 1")
    fids = [f for spec in args.fidelity for f in spec.split(",") if f]
    p = Path(args.model)
    if not p.exists():
        raise ValueError(f"--model {args.model}: no such run directory or model file")
    kw = dict(_kv(s) for s in args.env_kwarg)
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

        out = Path(args.out) if args.out else (p if p.is_dir() else p.parent)
        plots.return_bars(r["results"], out / "returns.png")
        first = next(iter(r["results"].values()))
        plots.trajectories(first["episodes_raw"], out / "trajectories.png")
        print(f"wrote {out / 'returns.png'} and {out / 'trajectories.png'}", file=sys.stderr)
    return 0


def register(sub) -> None:
    """Add ``train`` and ``evaluate`` to the ``flagenv`` subparsers."""
    t = sub.add_parser("train", help="train a stable-baselines3 agent (PPO discrete, SAC continuous)")
    t.add_argument("--env", default="flagenv/Reach-v0", help="env id (default flagenv/Reach-v0)")
    t.add_argument("--algo", choices=("ppo", "sac"), default=None,
                   help="default: ppo for discrete actions, sac for continuous")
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
