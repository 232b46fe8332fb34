"""Step-by-step, bit-identical comparison of the environments against another revision.

    python scripts/check_env_equivalence.py --against main            # every case
    python scripts/check_env_equivalence.py --against main --quick    # fewer steps, no bem/rft cases
    python scripts/check_env_equivalence.py --against-path /some/checkout

Each case makes an env (``gymnasium.make``, wrappers and checkers included, or
the batched vector entry point), resets it with a fixed seed and steps it with
random actions drawn from a generator of its own seed (the action space's
``sample`` after ``action_space.seed``), resetting at the end of an episode.
Every observation, reward, terminated/truncated flag and ``info`` (reset and
step) is recorded exactly: floats as their hex form, arrays as dtype, shape
and bytes.  The same cases run in a subprocess on the other revision (a
``git archive`` of REV unpacked into a temporary directory, or the checkout
given by ``--against-path``), and the two records must be equal element by
element; the first difference is printed with its case, step and key.  Exit
status 0 when every case is identical, 1 otherwise.

What is left out of the comparison: the tree's own path inside strings (a
data file's path in ``info["solver"]``) is replaced by ``<tree>``;
``solver_stats()`` (work counters and wall times) is not compared.
"""
from __future__ import annotations

import argparse
import math
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TREE = Path.cwd().resolve()  # the tree whose cases run (``--emit`` runs in it)

# (name, id, kwargs, steps, vector num_envs or None, slow)
CASES = [
    ("reach-height-surrogate-discrete", "flagenv/Reach-v0", {}, 600, None, False),
    ("reach-height-surrogate-continuous", "flagenv/ReachContinuous-v0", {}, 600, None, False),
    ("reach-height-surrogate-rate-halfbeat-drift", "flagenv/Reach-v0",
     {"switch_model": "rate", "beats_per_step": 0.5, "drift_speed": 0.01, "observe_drift": True}, 400, None, False),
    ("shuttle-height-surrogate-discrete", "flagenv/Shuttle-v0", {}, 600, None, False),
    ("shuttle-height-surrogate-continuous", "flagenv/ShuttleContinuous-v0", {"switch_model": "rate"}, 400, None,
     False),
    ("reach-stiffness-transient-discrete", "flagenv/Reach-v0", {"action_mode": "stiffness"}, 400, None, False),
    ("reach-stiffness-transient-continuous", "flagenv/ReachContinuous-v0", {"action_mode": "stiffness"}, 400, None,
     False),
    ("reach-stiffness-quasistatic-discrete", "flagenv/Reach-v0",
     {"action_mode": "stiffness", "fidelity": "quasistatic"}, 400, None, False),
    ("reach-both-transient-discrete", "flagenv/Reach-v0", {"action_mode": "both"}, 400, None, False),
    ("reach-both-transient-continuous", "flagenv/ReachContinuous-v0",
     {"action_mode": "both", "beats_per_step": 0.5}, 400, None, False),
    ("reach-both-quasistatic-continuous", "flagenv/ReachContinuous-v0",
     {"action_mode": "both", "fidelity": "quasistatic", "switch_model": "rate"}, 400, None, False),
    ("shuttle-stiffness-quasistatic-continuous", "flagenv/ShuttleContinuous-v0",
     {"action_mode": "stiffness", "fidelity": "quasistatic"}, 400, None, False),
    ("shuttle-both-transient-discrete", "flagenv/Shuttle-v0", {"action_mode": "both", "drift_speed": 0.01},
     400, None, False),
    ("reach-height-rft-discrete", "flagenv/Reach-v0", {"fidelity": "rft"}, 60, None, True),
    ("navigate-surrogate-discrete", "flagenv/Navigate-v0", {}, 600, None, False),
    ("navigate-surrogate-continuous", "flagenv/NavigateContinuous-v0", {"switch_model": "rate"}, 600, None, False),
    ("navigate-surrogate-free-flow", "flagenv/Navigate-v0",
     {"walls": "free", "flow_speed": 0.01, "observe_flow": True}, 400, None, False),
    ("transit-surrogate-discrete", "flagenv/Transit-v0", {}, 600, None, False),
    ("transit-surrogate-continuous", "flagenv/TransitContinuous-v0", {"beats_per_step": 1.0}, 400, None, False),
    ("navigate-bem-discrete", "flagenv/Navigate-v0", {"fidelity": "bem"}, 8, None, True),
    ("navigate-stiffness-quasistatic-discrete", "flagenv/Navigate-v0", {"action_mode": "stiffness"}, 600, None,
     False),
    ("transit-stiffness-quasistatic-continuous", "flagenv/TransitContinuous-v0", {"action_mode": "stiffness"}, 400,
     None, False),
    # the batched vector entry points
    ("vec-reach-height-surrogate", "flagenv/Reach-v0", {}, 300, 16, False),
    ("vec-reach-continuous-rate", "flagenv/ReachContinuous-v0", {"switch_model": "rate"}, 300, 16, False),
    ("vec-reach-stiffness-transient", "flagenv/Reach-v0", {"action_mode": "stiffness"}, 200, 16, False),
    ("vec-shuttle-both-quasistatic", "flagenv/ShuttleContinuous-v0",
     {"action_mode": "both", "fidelity": "quasistatic", "beats_per_step": 0.5}, 200, 16, False),
    ("vec-navigate-surrogate", "flagenv/Navigate-v0", {}, 300, 16, False),
    ("vec-transit-continuous", "flagenv/TransitContinuous-v0", {}, 300, 16, False),
]


def canon(v):
    """An exactly comparable, picklable form of ``v`` (floats by their hex)."""
    import numpy as np

    if isinstance(v, dict):
        return {str(k): canon(x) for k, x in sorted(v.items(), key=lambda kv: str(kv[0]))}
    if isinstance(v, (list, tuple)):
        return [type(v).__name__] + [canon(x) for x in v]
    if isinstance(v, np.ndarray):
        if v.dtype == object:
            return ["ndarray-object", list(v.shape)] + [canon(x) for x in v.reshape(-1)]
        return ["ndarray", str(v.dtype), list(v.shape), np.ascontiguousarray(v).tobytes()]
    if isinstance(v, (bool, np.bool_)):
        return ("bool", bool(v))
    if isinstance(v, (int, np.integer)):
        return ("int", int(v))
    if isinstance(v, (float, np.floating)):
        return ("float", float(v).hex() if math.isfinite(v) else repr(float(v)))
    if isinstance(v, str):  # data paths name the tree they were loaded from
        return v.replace(str(TREE), "<tree>")
    if v is None:
        return v
    return ("repr", type(v).__name__, repr(v))


def run_cases(names: list[str]) -> dict:
    """Run the named cases in this process (the tree on ``sys.path``)."""
    import gymnasium as gym
    import numpy as np

    import flagenv  # noqa: F401  (registers the ids)

    out = {}
    for name, env_id, kw, steps, n_vec, _slow in CASES:
        if name not in names:
            continue
        rec = []
        if n_vec is None:
            env = gym.make(env_id, **kw)
            env.action_space.seed(1)
            obs, info = env.reset(seed=7)
            rec.append(("reset", canon(obs), canon(info)))
            for _ in range(steps):
                a = env.action_space.sample()
                obs, r, term, trunc, info = env.step(a)
                rec.append(("step", canon(obs), canon(r), canon(term), canon(trunc), canon(info)))
                if term or trunc:
                    obs, info = env.reset()
                    rec.append(("reset", canon(obs), canon(info)))
        else:
            env = gym.make_vec(env_id, num_envs=n_vec, vectorization_mode="vector_entry_point", **kw)
            env.action_space.seed(1)
            obs, info = env.reset(seed=7)
            rec.append(("reset", canon(obs), canon(info)))
            for _ in range(steps):
                obs, r, term, trunc, info = env.step(env.action_space.sample())
                rec.append(("step", canon(obs), canon(np.asarray(r)), canon(np.asarray(term)),
                            canon(np.asarray(trunc)), canon(info)))
        env.close()
        out[name] = rec
    return out


def first_difference(a, b, path=""):
    """The path of the first element where ``a`` and ``b`` differ, or None."""
    if type(a) is not type(b):
        return f"{path}: {type(a).__name__} vs {type(b).__name__}"
    if isinstance(a, dict):
        if list(a) != list(b):
            return f"{path}: keys {sorted(set(a) ^ set(b))} in one only"
        for k in a:
            d = first_difference(a[k], b[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(a, (list, tuple)):
        if len(a) != len(b):
            return f"{path}: length {len(a)} vs {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            d = first_difference(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    return None if a == b else f"{path}: {a!r} vs {b!r}"


def other_tree(args, tmp: str) -> Path:
    if args.against_path:
        return Path(args.against_path).resolve()
    dest = Path(tmp) / "tree"
    dest.mkdir()
    arch = subprocess.run(["git", "-C", str(ROOT), "archive", args.against], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=arch, check=True)
    return dest


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", default="main", help="a git revision (unpacked with git archive)")
    ap.add_argument("--against-path", default=None, help="a checkout to compare with instead of --against")
    ap.add_argument("--quick", action="store_true", help="skip the solver-rung cases (rft, bem)")
    ap.add_argument("--only", default=None, help="comma-separated case names")
    ap.add_argument("--emit", default=None, help=argparse.SUPPRESS)  # internal: run the cases here, pickle them
    ap.add_argument("--cases", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.emit:
        with open(args.emit, "wb") as f:
            pickle.dump(run_cases(args.cases.split(",")), f)
        return 0
    names = [c[0] for c in CASES if not (args.quick and c[5])]
    if args.only:
        want = args.only.split(",")
        unknown = sorted(set(want) - {c[0] for c in CASES})
        if unknown:
            raise SystemExit(f"unknown cases {unknown}")
        names = [n for n in names if n in want]
    with tempfile.TemporaryDirectory() as tmp:
        other = other_tree(args, tmp)
        recs = {}
        for label, tree in (("this", ROOT), ("other", other)):
            out = Path(tmp) / f"{label}.pkl"
            env = {**os.environ, "PYTHONPATH": str(tree)}
            subprocess.run([sys.executable, str(Path(__file__).resolve()), "--emit", str(out), "--cases",
                            ",".join(names)], check=True, env=env, cwd=str(tree))
            with open(out, "rb") as f:
                recs[label] = pickle.load(f)
    bad = 0
    for n in names:
        a, b = recs["this"][n], recs["other"][n]
        d = first_difference(a, b)
        steps = sum(1 for r in a if r[0] == "step")
        if d is None:
            print(f"identical  {n}  ({steps} steps, {len(a) - steps} resets)")
        else:
            bad += 1
            i = int(d[1:d.index("]")])
            print(f"DIFFERENT  {n}  record {i} ({a[i][0] if i < len(a) else '?'}): {d}")
    src = args.against_path or args.against
    print(f"{len(names) - bad} of {len(names)} cases identical to {src}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
