"""What the hairs' memory is worth on Reach in stiffness mode: the oracle
(dynamic programming on the transient model, hidden state known), the
quasi-static planner (the same DP on the quasi-static model, acting on the
transient env), the quasi-static bang-bang and random, on held-out seeds.

    python scripts/memory_gap.py                          # tolerance 0.05 (the task's default), 10 episodes
    python scripts/memory_gap.py --tolerance 0.015 --episodes 10
    python scripts/memory_gap.py --w-switch 1.0           # a cost on switching

Prints each controller's normalised score (oracle 1, random 0), return,
success and steps, and the two gaps to the oracle: the bang-bang's (the
issue's test) and the planner's (what knowing the hidden state is worth).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tolerance", type=float, default=0.05, help="arrival tolerance [λ]")
    ap.add_argument("--stiffness-time", type=float, default=1.0, help="the material's lag [T]")
    ap.add_argument("--w-switch", type=float, default=None, help="the switching cost's weight (default: the env's)")
    ap.add_argument("--episodes", type=int, default=10)
    args = ap.parse_args(argv)
    from agents.flex_eval import evaluate_flex, flex_controllers, gap_to_oracle

    kw = {"action_mode": "stiffness", "tolerance": args.tolerance, "stiffness_time": args.stiffness_time}
    if args.w_switch is not None:
        kw["w_switch"] = args.w_switch
    t0 = time.time()
    ctrls = flex_controllers("flagenv/Reach-v0", kw)
    r = evaluate_flex("flagenv/Reach-v0", ctrls, kw, args.episodes, "transient", progress=True)
    print(f"Reach-v0 stiffness, tolerance {args.tolerance} λ, stiffness_time {args.stiffness_time} T, "
          f"w_switch {kw.get('w_switch', 'default')}, "
          f"{args.episodes} held-out seeds ({time.time() - t0:.0f} s)")
    print("| controller | normalised score | return | success | steps |")
    print("|---|---|---|---|---|")
    for n, s in r["controllers"].items():
        print(f"| {n} | {float(s['score']['mean']):.3f} | {s['return']['mean']:.2f} | {s['success']['mean']:.0%} | "
              f"{s['steps']['mean']:.1f} |")
    for n in ("qs-bang-bang", "qs-planner"):
        g = gap_to_oracle(r, n)
        print(f"gap oracle - {n}: {g['gap']:.3f} [{g['lo']:.3f}, {g['hi']:.3f}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
