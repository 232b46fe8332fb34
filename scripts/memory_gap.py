"""What the hairs' memory is worth on Reach in stiffness mode: the oracle
(dynamic programming on the transient model, hidden state known), the
quasi-static planner (the same DP on the quasi-static model, acting on the
transient env), the quasi-static bang-bang and random, on held-out seeds.

    python scripts/memory_gap.py                          # tolerance 0.05 (the task's default), 10 episodes
    python scripts/memory_gap.py --tolerance 0.015 --episodes 10
    python scripts/memory_gap.py --w-switch 1.0           # a cost on switching
    python scripts/memory_gap.py --beats-per-step 0.25    # a control step shorter than the hairs' relaxation
    python scripts/memory_gap.py --beats-per-step 0.25 --per-beat-shaping   # the same hold bonus per beat

Prints each controller's normalised score (oracle 1, random 0), return,
success and steps, and the two gaps to the oracle: the bang-bang's (the
issue's test) and the planner's (what knowing the hidden state is worth).

``--beats-per-step B``: the control step in beats (the env's
``beats_per_step``; the oracle plans B whose phase repeats: 1/2, 1/4, ...).
Reach-v0's time limit is 300 steps, 300 beats at B = 1; it is scaled to
round(300 / B) steps, so that an episode lasts 300 beats at every B.  The
hold time stays 10 beats (``hold_beats``; the env holds ceil(10 / B) steps).
The hold bonus and its discount are per step: ``--per-beat-shaping`` sets
``hold_bonus`` = 0.1 B and ``gamma`` = 0.99^B, the potential and the discount
per beat of B = 1.  Without it, at B < 1 the potential kept at truncation
(hold_bonus · steps held, up to 0.1 · (10 / B − 1), 3.9 at B = 0.25) is worth
more than succeeding (the success step pays 1 and takes the potential back),
and the oracle, which maximises the return, stays near the band, enters it
just in time and is truncated inside it.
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
    ap.add_argument("--beats-per-step", type=float, default=1.0,
                    help="control step [T] (env beats_per_step, e.g. 0.5, 0.25); the time limit becomes "
                         "round(300 / B) steps (Reach-v0's 300 steps = 300 beats at B = 1), so an episode "
                         "still lasts 300 beats; the hold time stays 10 beats")
    ap.add_argument("--per-beat-shaping", action="store_true",
                    help="hold_bonus = 0.1 B and gamma = 0.99^B: the hold bonus's potential and discount per "
                         "beat of B = 1 (without it, at B < 1 being truncated inside the band beats succeeding)")
    ap.add_argument("--nx", type=int, default=None, help="the oracle's and the planner's x grid (default: "
                    "FlexReachOracle.DEFAULTS, 201)")
    ap.add_argument("--nphi", type=int, default=None, help="the oracle's φ grid (default 33)")
    ap.add_argument("--ns", type=int, default=None, help="the oracle's and the planner's S grid (default 9)")
    args = ap.parse_args(argv)
    from agents.flex_eval import evaluate_flex, flex_controllers, gap_to_oracle

    B = args.beats_per_step
    kw = {"action_mode": "stiffness", "tolerance": args.tolerance, "stiffness_time": args.stiffness_time}
    if args.w_switch is not None:
        kw["w_switch"] = args.w_switch
    if B != 1.0:
        kw["beats_per_step"] = B
        kw["max_episode_steps"] = int(round(300 / B))
    if args.per_beat_shaping:
        kw["hold_bonus"] = 0.1 * B
        kw["gamma"] = 0.99 ** B
    t0 = time.time()
    grid = {k: v for k, v in (("nx", args.nx), ("nphi", args.nphi), ("ns", args.ns)) if v is not None}
    ctrls = flex_controllers("flagenv/Reach-v0", kw, oracle_kwargs=grid)
    r = evaluate_flex("flagenv/Reach-v0", ctrls, kw, args.episodes, "transient", progress=True)
    print(f"Reach-v0 stiffness, tolerance {args.tolerance} λ, stiffness_time {args.stiffness_time} T, "
          f"w_switch {kw.get('w_switch', 'default')}, beats_per_step {B} "
          f"({kw.get('max_episode_steps', 300)} steps), hold_bonus {kw.get('hold_bonus', 'default')}, "
          f"gamma {kw.get('gamma', 'default')}, grid {grid or 'default'}, "
          f"{args.episodes} held-out seeds ({time.time() - t0:.0f} s; "
          + ", ".join(f"{n} {w:.0f} s" for n, w in r["wall_s"].items()) + ")")
    print("| controller | normalised score | return | success | steps | time to target [T] | above the oracle |")
    print("|---|---|---|---|---|---|---|")
    for n, s in r["controllers"].items():
        vs = s.get("vs_oracle")
        above = "–" if not vs else f"{vs['n_beats']}/{vs['n']} (max {vs['max_excess']:+.4f})"
        ttt = s["time_to_target"]
        print(f"| {n} | {float(s['score']['mean']):.3f} | {s['return']['mean']:.2f} | {s['success']['mean']:.0%} | "
              f"{s['steps']['mean']:.1f} | {ttt['mean']:.1f} | {above} |")
    for n in ("qs-bang-bang", "qs-planner"):
        g = gap_to_oracle(r, n)
        print(f"gap oracle - {n}: {g['gap']:.3f} [{g['lo']:.3f}, {g['hi']:.3f}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
