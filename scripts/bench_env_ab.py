"""Single-env steps/s of this tree against another revision, in alternation in one process.

    OMP_NUM_THREADS=1 python scripts/bench_env_ab.py --against main
    OMP_NUM_THREADS=1 python scripts/bench_env_ab.py --against-path /some/checkout --rounds 9 --steps 20000

The other revision's ``flagenv`` package is unpacked (``git archive``) into a
temporary directory under the name ``flagenv_ab_other`` (its imports are
relative) and its ids registered as ``flagenv_ab_other/...``, so that both
are made by ``gymnasium.make`` with the same wrappers (TimeLimit, the
passive checker).  Each round times, in turn, the other tree and this one
(the order alternates between rounds) on every row: ``--steps`` steps of
the same action sequence (Reach: the levels cycled every 20 steps, as
``bench_env.py``; Navigate and Transit: random row levels, as
``bench_env_2d.py``), resets inside the timing.  ``--vector`` adds the
batched vector entry points (``--num-envs`` envs, ``--calls`` calls of
random levels per timing; env-steps/s).

``--families`` times this tree only: a 1-D step against a 2-D step at the
same clocks (one beat per control step in four solver steps of 0.25 T),
Reach-v0 against Navigate-v0 with the channel map and with ``walls="free"``
(the free-space rows table: the 2-D core at its cheapest), in alternation.  Reported: the median
steps/s of each tree over the rounds and the ratio this / other of the
medians, with every round's values.
"""
from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import flagenv  # noqa: E402,F401

ROWS = [  # (label, id, kwargs)
    ("Reach-v0 surrogate", "flagenv/Reach-v0", {}),
    ("Reach-v0 stiffness transient", "flagenv/Reach-v0", {"action_mode": "stiffness"}),
    ("Reach-v0 both transient", "flagenv/Reach-v0", {"action_mode": "both"}),
    ("Navigate-v0 surrogate", "flagenv/Navigate-v0", {}),
    ("Transit-v0 surrogate", "flagenv/Transit-v0", {}),
]
VEC_ROWS = [  # (label, id, kwargs): the batched vector entry points, --num-envs envs
    ("Reach-v0 vector surrogate", "flagenv/Reach-v0", {}),
    ("Reach-v0 vector stiffness", "flagenv/Reach-v0", {"action_mode": "stiffness"}),
    ("Navigate-v0 vector surrogate", "flagenv/Navigate-v0", {}),
]
OTHER = "flagenv_ab_other"


def register_other(pkg_root: Path) -> None:
    sys.path.insert(0, str(pkg_root))
    from flagenv.envs.registration import _SPECS, SPECS_2D

    for env_id, (entry, vec_entry, kwargs, max_steps) in {**_SPECS, **SPECS_2D}.items():
        gym.register(id=env_id.replace("flagenv/", OTHER + "/"), entry_point=entry.replace("flagenv.", OTHER + "."),
                     vector_entry_point=vec_entry.replace("flagenv.", OTHER + "."), kwargs=dict(kwargs),
                     max_episode_steps=max_steps)


def actions(space, n: int, seed: int = 0) -> list:
    if hasattr(space, "nvec"):  # random levels (bench_env_2d.py)
        rng = np.random.default_rng(seed)
        return [np.asarray(a) for a in rng.integers(0, np.asarray(space.nvec), (n, len(space.nvec)))]
    return [int((k // 20) % space.n) for k in range(n)]  # levels cycled every 20 steps (bench_env.py)


def vec_actions(space, n: int, seed: int = 0) -> list:
    """Random levels for every env (a batched Discrete is a MultiDiscrete, a batched MultiDiscrete an integer Box)."""
    rng = np.random.default_rng(seed)
    hi = np.asarray(space.nvec) if hasattr(space, "nvec") else np.asarray(space.high) + 1
    return [rng.integers(0, hi) for _ in range(n)]


def env_steps_per_s(vec, acts) -> float:
    vec.reset(seed=0)
    t0 = time.perf_counter()
    for a in acts:
        vec.step(a)
    return vec.num_envs * len(acts) / (time.perf_counter() - t0)


def steps_per_s(env, acts) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return len(acts) / (time.perf_counter() - t0)


FAMILY_ROWS = [
    ("Reach-v0 (1 beat, 4 substeps)", "flagenv/Reach-v0", {}),
    ("Navigate-v0 map (1 beat, 4 substeps)", "flagenv/Navigate-v0", {"beats_per_step": 1.0, "solver_dt": 0.25}),
    ("Navigate-v0 free (1 beat, 4 substeps)", "flagenv/Navigate-v0",
     {"beats_per_step": 1.0, "solver_dt": 0.25, "walls": "free"}),
]


def families(args) -> int:
    envs = {label: gym.make(env_id, **kw) for label, env_id, kw in FAMILY_ROWS}
    res = {label: [] for label in envs}
    for e in envs.values():
        steps_per_s(e, actions(e.action_space, 200))
    for r in range(args.rounds):
        for label in (list(envs) if r % 2 == 0 else list(envs)[::-1]):
            e = envs[label]
            res[label].append(steps_per_s(e, actions(e.action_space, args.steps)))
    ref = statistics.median(res[FAMILY_ROWS[0][0]])
    out = {}
    for label, v in res.items():
        m = statistics.median(v)
        out[label] = {"median": round(m), "ratio_to_reach": round(m / ref, 3), "runs": [round(x) for x in v]}
        print(f"{label:40s} {m:9.0f} steps/s  {m / ref:.3f} of Reach's")
    if args.json:
        Path(args.json).write_text(json.dumps({"families": out, "rounds": args.rounds, "steps": args.steps}, indent=1))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", default="main")
    ap.add_argument("--against-path", default=None, help="a checkout instead of --against")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--vector", action="store_true", help="also the vector entry points (--num-envs envs, --calls calls)")
    ap.add_argument("--num-envs", type=int, default=1024)
    ap.add_argument("--calls", type=int, default=100)
    ap.add_argument("--families", action="store_true", help="this tree only: 1-D against 2-D steps at equal clocks")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if args.families:
        return families(args)
    with tempfile.TemporaryDirectory() as tmp:
        dest = Path(tmp) / OTHER
        if args.against_path:
            shutil.copytree(Path(args.against_path) / "flagenv", dest,
                            ignore=shutil.ignore_patterns("__pycache__"))
        else:
            arch = subprocess.run(["git", "-C", str(ROOT), "archive", args.against, "flagenv"], check=True,
                                  capture_output=True).stdout
            (Path(tmp) / "x").mkdir()
            subprocess.run(["tar", "-x", "-C", str(Path(tmp) / "x")], input=arch, check=True)
            shutil.move(str(Path(tmp) / "x" / "flagenv"), str(dest))
        register_other(Path(tmp))
        envs = {}
        for label, env_id, kw in ROWS:
            envs[label] = {"other": gym.make(env_id.replace("flagenv/", OTHER + "/"), **kw),
                           "this": gym.make(env_id, **kw)}
            assert type(envs[label]["other"].unwrapped).__module__.startswith(OTHER)
        vecs = {}
        for label, env_id, kw in (VEC_ROWS if args.vector else []):
            vecs[label] = {which: gym.make_vec(i, num_envs=args.num_envs, vectorization_mode="vector_entry_point",
                                               **kw)
                           for which, i in (("other", env_id.replace("flagenv/", OTHER + "/")), ("this", env_id))}
        res = {label: {"this": [], "other": []} for label in list(envs) + list(vecs)}
        for label, pair in envs.items():  # warm-up (numba, tables)
            for e in pair.values():
                steps_per_s(e, actions(e.action_space, 200))
        for label, pair in vecs.items():
            for v in pair.values():
                env_steps_per_s(v, vec_actions(v.action_space, 5))
        for r in range(args.rounds):
            order = ("other", "this") if r % 2 == 0 else ("this", "other")
            for label, pair in envs.items():
                acts = actions(pair["this"].action_space, args.steps)
                for which in order:
                    res[label][which].append(steps_per_s(pair[which], acts))
            for label, pair in vecs.items():
                acts = vec_actions(pair["this"].action_space, args.calls)
                for which in order:
                    res[label][which].append(env_steps_per_s(pair[which], acts))
    out = {}
    for label, d in res.items():
        mt, mo = statistics.median(d["this"]), statistics.median(d["other"])
        out[label] = {"this_median": round(mt), "other_median": round(mo), "ratio": round(mt / mo, 3),
                      "this": [round(v) for v in d["this"]], "other": [round(v) for v in d["other"]]}
        print(f"{label:32s} this {mt:9.0f}  other {mo:9.0f} (env-)steps/s  ratio {mt / mo:.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"against": args.against_path or args.against, "rounds": args.rounds,
                                               "steps": args.steps, "rows": out}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
