"""``fidelity="auto"``: the cheapest rung of the ladder whose error, measured
by ``flagenv bench`` on the nearest benchmark scene, is within a tolerance.

It reads the shipped bench results (``data/fidelity_bench.json``, written by
``flagenv bench``); it does not run the bench, so it imports nothing of
``bench.py`` and nothing of ``solve.py`` (which imports it).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field

import numpy as np

from ..physics.fsi import STEPS_PER_CYCLE

BENCH_DATA = os.path.join(os.path.dirname(__file__), "data", "fidelity_bench.json")


@dataclass
class AutoChoice:
    fidelity: str
    resolution: dict
    scene: str
    rel_err: float | None
    wall_per_cycle_s: float | None
    reason: str
    candidates: list = field(default_factory=list)


def choose_fidelity(params, Fm: float = 0.0, tolerance: float = 0.05, bench_path: str | None = None) -> AutoChoice:
    """Pick the cheapest rung whose measured relative error in U, on the
    nearest benchmark scene, is within ``tolerance``.  The distance between
    scenes is measured in (H*/0.125, log2 Nm, A*/0.05, L*, log10 Fm).

    A free-space swimmer is matched only to free-space scenes.  A channel
    swimmer (``domain="channel"``) is matched only to the bench's channel
    scenes, by also (y0/W)/0.1 and θ/0.1, and only to the rows that model the
    walls: a wall-less rung's row there (label "free space") measures the
    error of ignoring the walls and is never a candidate."""
    if not (tolerance > 0 and math.isfinite(tolerance)):
        raise ValueError(f"tolerance={tolerance!r} must be a positive finite relative error")
    with open(bench_path or BENCH_DATA) as fh:
        rows = json.load(fh)["rows"]
    channel = getattr(params, "domain", "finite") == "channel"
    if channel:
        rows = [r for r in rows if r.get("W") is not None and r.get("walls", True)]
        if not rows:
            raise ValueError("the bench results hold no channel scene; fidelity='auto' between walls takes bem")
    else:
        rows = [r for r in rows if r.get("W") is None]

    def key(d):
        nm = d["Nm"] if d["H"] > 0 else 0
        k = [d["H"] / 0.125, math.log2(nm + 1), d["A"] / 0.05, d["L"], math.log10(d["Fm"]) if d["Fm"] > 0 else -3.0]
        if channel:
            k += [d["y0"] / d["W"] / 0.1, d["theta"] / 0.1]
        return np.array(k)

    me = {"H": params.H, "Nm": params.Nm, "A": params.A, "L": params.L, "Fm": Fm}
    if channel:
        me.update(W=params.W, y0=params.y0, theta=params.theta)
    me = key(me)
    scenes = {}
    for r in rows:
        scenes.setdefault(r["scene"], r)
    nearest = min(scenes, key=lambda s: float(np.linalg.norm(key(scenes[s]) - me)))
    cands = [r for r in rows if r["scene"] == nearest and r["label"] != "reference" and r.get("rel_err") is not None
             and not r.get("sign_error")]
    ok = [r for r in cands if r["rel_err"] <= tolerance]
    if ok:
        best = min(ok, key=lambda r: r["wall_per_cycle_s"])
        reason = (f"nearest benchmark scene '{nearest}': {best['rung']} ({best['label']}) is the cheapest rung with "
                  f"relative error {best['rel_err']:.2%} <= {tolerance:.2%}")
        return AutoChoice(best["rung"], best["resolution"], nearest, best["rel_err"], best["wall_per_cycle_s"], reason,
                          [(r["rung"], r["label"], r["rel_err"]) for r in cands])
    ref = next(r for r in rows if r["scene"] == nearest and r["label"] == "reference")
    reason = (f"nearest benchmark scene '{nearest}': no rung is within {tolerance:.2%}; using the reference "
              f"{ref['rung']} at its resolution")
    return AutoChoice(ref["rung"], ref["resolution"], nearest, 0.0, ref["wall_per_cycle_s"], reason,
                      [(r["rung"], r["label"], r["rel_err"]) for r in cands])


def choose_auto(params: SwimmerParams, options: dict):
    """``fidelity="auto"``: the cheapest rung whose error on the nearest
    benchmark scene is within ``options["tolerance"]`` (default 5 %), with
    that rung's benchmarked resolution.  Returns (fidelity, params, options,
    choice)."""
    options = dict(options)
    tol = options.pop("tolerance", 0.05)
    Fm = options.get("Fm") or 0.0
    if params.domain == "channel":
        # Near a wall no free-space rung is trustworthy (U changes by 14-25 % on
        # the centre line of W = 2-1.5 λ and up to 8x near a wall, docs/walls.md):
        # only bem (rigid hairs) and fsi (flexible) model the walls.
        if Fm:
            options.setdefault("steps_per_cycle", STEPS_PER_CYCLE)
            choice = AutoChoice("fsi", {}, "channel", None, None,
                                "flexible hairs between walls: fsi with the walls (domain='channel')")
            return "fsi", params, options, choice
        choice = AutoChoice("bem", {}, "channel", None, None,
                            "a scene with walls needs a rung that models them: bem (domain='channel')")
        return "bem", params, options, choice
    choice = choose_fidelity(params, Fm=Fm, tolerance=tol)
    res = choice.resolution
    changes = {}
    if "n_per_wavelength" in res:
        changes["n_per_wavelength"] = res["n_per_wavelength"]
    if "n_per_hair" in res and params.has_hairs:
        changes["n_per_hair"] = res["n_per_hair"]
    if changes:
        params = params.replace(**changes)
    if choice.fidelity == "fsi":
        options["steps_per_cycle"] = res.get("steps", STEPS_PER_CYCLE)
    else:
        # a rigid rung chosen for a flexible scene: its benchmarked error
        # already includes treating the hairs as rigid
        options.pop("Fm", None)
    return choice.fidelity, params, options, choice
