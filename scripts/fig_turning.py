"""Turning by the two rows of hairs (issue 13, section 1): the figure.

    python scripts/fig_turning.py [--quick] [--out docs/figures]

The environments' swimmer (A* = 0.05, L* = 1, Nm = 16, rigid hairs) in free
space, free mode (force- and torque-free), with the upper row of height
H_top and the lower row of height H_bottom on a grid of heights.  Cycle
averages over 16 phases, n/λ = 64, the same hair mesh (n_per_hair = 5, enough
for the tallest row, ``params.required_n_per_hair``) at every point so that
the grid compares like with like.

Writes
  turning.png       U [λ/T], the turning rate Ω [rad/T] and the turning radius
                    U/Ω [λ] over (H_top, H_bottom)
  turning_data.json every point, the mirror check (Ω(a, b) = -Ω(b, a),
                    U(a, b) = U(b, a)) and the command

Signs: Ω > 0 is counter-clockwise in the body frame (x along the flagellum,
+x the wave's direction, +y the upper row's side).  The swimmer's path is a
circle of radius |U/Ω| (cycle means; the mean of V is zero by the beat's
fore-aft symmetry, see flagenv/physics/bem.py).  On the diagonal
H_top = H_bottom the swimmer goes straight (Ω = 0, radius infinite).
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from _common import FIG_DIR, pyplot  # puts the repo on sys.path
from flagenv.physics import RigidBEM, SwimmerParams
from flagenv.physics.params import default_n_per_hair

BASE = dict(A=0.05, L=1.0, Nm=16, mode="free", n_per_wavelength=64)


def solve(H_top: float, H_bottom: float, phases: int, n_per_hair: int) -> dict:
    p = SwimmerParams(**BASE, H_top=H_top, H_bottom=H_bottom, phases=phases, n_per_hair=n_per_hair)
    if not p.has_hairs:
        p = p.smooth()
    r = RigidBEM(p).cycle()
    return {"H_top": H_top, "H_bottom": H_bottom, "U": r.U, "V": r.V, "Omega": r.Omega, "power": r.power,
            "wall_s": r.wall_time_s}


def radius(U: float, Om: float) -> float:
    """Turning radius U/Ω [λ], nan where the swimmer goes straight (|Ω| at round-off)."""
    return U / Om if abs(Om) > 1e-10 else float("nan")


def plot(rows, Hs, path):
    plt = pyplot()
    n = len(Hs)
    grid = {k: np.full((n, n), np.nan) for k in ("U", "Omega", "R")}
    for r in rows:
        i, j = Hs.index(r["H_bottom"]), Hs.index(r["H_top"])
        grid["U"][i, j], grid["Omega"][i, j] = r["U"], r["Omega"]
        grid["R"][i, j] = radius(r["U"], r["Omega"])
    edges = np.concatenate([[Hs[0] - 0.5 * (Hs[1] - Hs[0])], 0.5 * (np.array(Hs[1:]) + Hs[:-1]),
                            [Hs[-1] + 0.5 * (Hs[-1] - Hs[-2])]])
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.4))
    panels = (("U", "U [λ/T] (+x = wave direction)", "PuOr", None),
              ("Omega", "turning rate Ω [rad/T] (> 0 counter-clockwise)", "RdBu_r", None),
              ("R", "turning radius U/Ω [λ] (clipped at ±2)", "PiYG", 2.0))
    for ax, (key, title, cmap, clip) in zip(axes, panels):
        z = grid[key]
        vmax = clip if clip else np.nanmax(np.abs(z))
        im = ax.pcolormesh(edges, edges, np.clip(z, -vmax, vmax), cmap=cmap, vmin=-vmax, vmax=vmax)
        for i in range(n):
            for j in range(n):
                dark = np.isfinite(z[i, j]) and abs(z[i, j]) > 0.6 * vmax
                if key == "Omega" and i == j:  # equal rows: zero by the mirror symmetry, round-off in the data
                    label = "0"
                elif np.isfinite(z[i, j]):
                    label = f"{z[i, j]:.3g}"
                else:
                    label = "∞" if key == "R" else ""
                ax.text(Hs[j], Hs[i], label, ha="center", va="center", fontsize=6,
                        color="white" if dark else "black")
        ax.set_xticks(Hs)
        ax.set_yticks(Hs)
        ax.set_xticklabels([f"{h:.3g}" for h in Hs], fontsize=7, rotation=45)
        ax.set_yticklabels([f"{h:.3g}" for h in Hs], fontsize=7)
        fig.colorbar(im, ax=ax, shrink=0.85)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("H_top* = H_top/λ (upper row)")
        ax.set_ylabel("H_bottom* = H_bottom/λ (lower row)")
        ax.set_aspect("equal")
    fig.suptitle(f"free space, free mode: A* = {BASE['A']}, L* = {BASE['L']:g}, Nm = {BASE['Nm']}, rigid hairs, "
                 "cycle averages", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a 3 x 3 grid at 8 phases (a smoke run)")
    ap.add_argument("--out", default=str(FIG_DIR))
    ap.add_argument("--replot", action="store_true", help="redraw the figure from OUT/turning_data.json")
    args = ap.parse_args()
    if args.replot:
        with open(f"{args.out}/turning_data.json") as fh:
            d = json.load(fh)
        plot(d["rows"], d["heights"], f"{args.out}/turning.png")
        return
    t0 = time.perf_counter()
    Hs = [0.0, 0.0625, 0.125] if args.quick else [0.0, 0.03125, 0.0625, 0.09375, 0.125, 0.15625, 0.1875]
    phases = 8 if args.quick else 16
    n_per_hair = default_n_per_hair(max(Hs), BASE["Nm"])
    rows = []
    for hb in Hs:
        for ht in Hs:
            rows.append(solve(ht, hb, phases, n_per_hair))
            r = rows[-1]
            print(f"H_top={ht:.4f} H_bottom={hb:.4f}: U={r['U']:+.5f} λ/T  Omega={r['Omega']:+.5f} rad/T  "
                  f"U/Omega={radius(r['U'], r['Omega']):+.4g} λ", flush=True)
    by = {(r["H_top"], r["H_bottom"]): r for r in rows}
    mirror_U = max(abs(by[a, b]["U"] - by[b, a]["U"]) for a in Hs for b in Hs)
    mirror_Om = max(abs(by[a, b]["Omega"] + by[b, a]["Omega"]) for a in Hs for b in Hs)
    max_V = max(abs(r["V"]) for r in rows)
    plot(rows, Hs, f"{args.out}/turning.png")
    with open(f"{args.out}/turning_data.json", "w") as fh:
        json.dump({"base": BASE, "phases": phases, "n_per_hair": n_per_hair, "heights": Hs, "rows": rows,
                   "mirror_max_dU": mirror_U, "mirror_max_dOmega": mirror_Om, "max_abs_V": max_V,
                   "wall_s": time.perf_counter() - t0,
                   "command": "python scripts/fig_turning.py" + (" --quick" if args.quick else "")}, fh, indent=1)
    print(f"mirror check: max |U(a,b) - U(b,a)| = {mirror_U:.2e} λ/T, max |Ω(a,b) + Ω(b,a)| = {mirror_Om:.2e} rad/T; "
          f"max |V| = {max_V:.2e} λ/T")
    print(f"wrote {args.out}/turning.png and turning_data.json in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
