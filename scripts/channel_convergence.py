"""Convergence and far-field numbers of the channel solver (docs/walls.md).

    python scripts/channel_convergence.py [--json out.json]

Reference swimmer: A* = 0.05, L* = 1, H* = 1/8, Nm = 16, free mode, n/λ = 64,
4 elements per hair side, 16 phases; W = 2 λ, y0 = 0.3 λ, θ = 0 unless a
table says otherwise.  Prints markdown tables.
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from _common import ROOT  # noqa: F401  (puts the repo on sys.path)
from flagenv.physics import RigidBEM, SwimmerParams
from flagenv.physics.channel import CELL_PAD_W, WALL_N_PER_WAVELENGTH, ChannelBEM

REF = SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=16, n_per_hair=4, mode="free", phases=16)
SMOOTH = REF.smooth()


def run(p, **kw):
    s = ChannelBEM(p, **kw)
    r = s.cycle()
    return {"U": r.U, "V": r.V, "Omega": r.Omega, "Q": r.Q, "dp": r.dp, "cell": s.cell_length,
            "wall_nodes": s.walls.n_nodes, "method": s.method}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    out = {}
    base = dict(W=2.0, y0=0.3)

    print(f"## wall resolution (default {WALL_N_PER_WAVELENGTH}/λ), W=2, y0=0.3")
    print("| wall elements/λ | wall nodes | U [λ/T] | Ω [rad/T] | ΔU vs next |")
    print("|---|---|---|---|---|")
    rows = [dict(n=n, **run(REF, wall_n_per_wavelength=n, **base)) for n in (8, 16, 32, 64)]
    for i, r in enumerate(rows):
        d = f"{abs(r['U'] - rows[i + 1]['U']):.2e}" if i + 1 < len(rows) else "-"
        print(f"| {r['n']} | {r['wall_nodes']} | {r['U']:.7f} | {r['Omega']:.7f} | {d} |")
    out["wall_resolution"] = rows

    print(f"\n## cell length ℓ_cell = x extent + k·W (default k = {CELL_PAD_W:g})")
    print("| k | ℓ_cell [λ] | U [λ/T] | Ω [rad/T] | Δp [μ/T] | ΔU vs next |")
    print("|---|---|---|---|---|---|")
    x_ext = ChannelBEM(REF, **base).envelope
    x_ext = x_ext[1] - x_ext[0]
    rows = [dict(k=k, **run(REF, cell_length=x_ext + k * 2.0, **base)) for k in (1.0, 2.0, 3.0, 4.0, 5.0)]
    for i, r in enumerate(rows):
        d = f"{abs(r['U'] - rows[i + 1]['U']):.2e}" if i + 1 < len(rows) else "-"
        print(f"| {r['k']:g} | {r['cell']:.3f} | {r['U']:.8f} | {r['Omega']:.8f} | {r['dp']:.6f} | {d} |")
    out["cell_length"] = rows

    print("\n## swimmer resolution n/λ (walls at their default)")
    print("| n/λ | U [λ/T] | Ω [rad/T] |")
    print("|---|---|---|")
    rows = [dict(n=n, **run(REF.replace(n_per_wavelength=n), **base)) for n in (32, 64, 128)]
    for r in rows:
        print(f"| {r['n']} | {r['U']:.7f} | {r['Omega']:.7f} |")
    out["swimmer_resolution"] = rows

    print("\n## far field: closed ends, open ends of length ℓ_ch, the bare ring (ℓ_ch = ℓ_cell)")
    print("| swimmer | y0 | far field | U [λ/T] | Ω [rad/T] | Q [λ²/T] | Δp over the cell [μ/T] |")
    print("|---|---|---|---|---|---|---|")
    rows = []
    for name, p in (("smooth", SMOOTH), ("H*=1/8, Nm=16", REF)):
        for y0 in (0.0, 0.3):
            for label, kw in (("closed", {}), ("open, ℓ_ch = 1000 λ", dict(channel_length=1000.0)),
                              ("open, ℓ_ch = 100 λ", dict(channel_length=100.0)),
                              ("open, ℓ_ch = 20 λ", dict(channel_length=20.0)),
                              ("ring (ℓ_ch = ℓ_cell)", dict(far_field="periodic"))):
                r = dict(swimmer=name, y0=y0, far_field=label, **run(p, W=2.0, y0=y0, **kw))
                rows.append(r)
                print(f"| {name} | {y0:g} | {label} | {r['U']:.6f} | {r['Omega']:.6f} | {r['Q']:.3e} | "
                      f"{r['dp']:.3e} |")
    out["far_field"] = rows

    print("\n## far-wall limit W → ∞ (y0 = 0.1 λ): |U - U_free|, and Ω (0 in free space)")
    print("| swimmer | W [λ] | U [λ/T] | |U - U_free| | Ω [rad/T] |")
    print("|---|---|---|---|---|")
    rows = []
    for name, p in (("smooth", SMOOTH), ("H*=1/8, Nm=16", REF)):
        free = RigidBEM(p).cycle().U
        errs, Ws = [], (2.0, 4.0, 8.0, 16.0, 32.0)
        for W in Ws:
            r = run(p, W=W, y0=0.1)
            errs.append(abs(r["U"] - free))
            rows.append(dict(swimmer=name, W=W, U_free=free, **r))
            print(f"| {name} | {W:g} | {r['U']:.7f} | {errs[-1]:.3e} | {r['Omega']:.3e} |")
        slope = np.polyfit(np.log(Ws[1:]), np.log(errs[1:]), 1)[0]
        print(f"| {name} | free space | {free:.7f} | fitted order {slope:.2f} (W ≥ 4) | |")
        out.setdefault("far_wall_order", {})[name] = slope
    out["far_wall"] = rows
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
