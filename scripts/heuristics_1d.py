"""The 1-D heuristics against the oracle on the held-out seeds (no training).

    OMP_NUM_THREADS=1 python scripts/heuristics_1d.py [--episodes 50] [--modes height,stiffness,both]

flagenv/Reach-v0 in each action mode: the dynamic-programming oracle, the
relay (the strong heuristic, ``agents.baselines.Relay``), the bang-bang (the
quasi-static bang-bang in the stiffness modes) and random, on the same
held-out seeds (100 000..), at the surrogate (height mode) or the transient
model (stiffness modes), with gamma 0.99 (the PPO entries').  Prints a
markdown table (score = (R − R_random)/(R_oracle − R_random) of the mean
returns, the project's 1-D normalisation), each mode's episodes under the
protocol (``agents.protocol``: per-seed scores of the unshaped return, P(·
beats the better of the relay and the bang-bang)) and the provenance.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("OMP_NUM_THREADS", "1")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--modes", default="height,stiffness,both")
    a = p.parse_args(argv)
    from agents.evaluate import _fmt, compare, controllers_for
    from agents.flex_eval import evaluate_flex, flex_controllers
    from agents import protocol
    from agents.protocol import provenance

    t0 = time.time()
    proto = []
    lines = ["| mode | controller | normalised score (oracle = 1) | return | success | time to target [T] |",
             "|---|---|---|---|---|---|"]
    for mode in a.modes.split(","):
        kw = {"gamma": 0.99} if mode == "height" else {"gamma": 0.99, "action_mode": mode}
        if mode == "height":
            ctrls = {k: v for k, v in controllers_for("flagenv/Reach-v0", kw).items()
                     if k in ("oracle", "relay", "bang-bang", "random")}
            r = compare("flagenv/Reach-v0", ctrls, "surrogate", a.episodes, kw, progress=False, record=0)
        else:
            ctrls = {k: v for k, v in flex_controllers("flagenv/Reach-v0", kw).items()
                     if k in ("oracle", "relay", "qs-bang-bang", "random")}
            r = evaluate_flex("flagenv/Reach-v0", ctrls, kw, a.episodes, progress=False)
        pres = protocol.from_compare(r)  # the same episodes under the protocol (per-seed, unshaped)
        summ, ref = protocol.summarise_best_heuristic(pres, ("relay", "bang-bang", "qs-bang-bang"))
        proto.append(protocol.markdown_protocol(pres, summ, f"Reach ({mode} mode)", reference=ref))
        for k, v in r["controllers"].items():
            lines.append(f"| {mode} | {k} | {_fmt(v.get('score'))} | {_fmt(v['return'])} | "
                         f"{_fmt(v['success'], pct=True)} | {_fmt(v['time_to_target'], 1)} |")
    prov = provenance("python scripts/heuristics_1d.py " + " ".join(argv if argv is not None else sys.argv[1:]),
                      seeds=[100_000, 100_000 + a.episodes - 1])
    print("\n".join(lines))
    for t in proto:
        print("\n" + t)
    print(f"\ncommit {prov['commit'][:10]}{' (with local changes)' if prov['local_changes'] else ''}, "
          f"{time.time() - t0:.0f} s; versions {prov['versions']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
