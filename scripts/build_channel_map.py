"""Build the channel map shipped with flagenv: the environments' swimmer
(A* = 0.05, L* = 1, Nm = 16, free mode, rigid hairs) between walls at
y = ±W/2, its per-phase U, V, Ω and power tabulated over (H, y0/W, θ) from
``ChannelBEM`` (flagenv/fidelity/channel_map.py).

    python scripts/build_channel_map.py                       # LocalCluster, default grid, W = 2
    python scripts/build_channel_map.py --dask tcp://scheduler:8786
    python scripts/build_channel_map.py --H 0:0.125:5 --y0=-0.24:0.24:7 --theta=-0.3:0.3:7 --W 2 --held-out 8
    python scripts/build_channel_map.py --rows                # two rows: (H_top, H_bottom, y0/W, θ)
    python scripts/build_channel_map.py --rows --free         # two rows in free space: (H_top, H_bottom), RigidBEM
    python scripts/build_channel_map.py --rows --eta          # two rows, the whole channel: (H_top, H_bottom, eta, θ)

With ``--rows`` the --H grid is that of each row (H_top and H_bottom on one
grid: the mirror swaps them); the map goes to channel_map_rows_W2.json (W = 2),
and with ``--free`` (no walls, no y0/θ) to free_rows.json.  ``--eta`` tabulates
over η = y0 / y_max(θ) ∈ [−1, 1] and θ ∈ [−π/2, π/2] instead of y0/W (every
pose the swimmer can take, up to --gap from contact; channel_map.py); this is
the map the 2-D environments use (channel_map_rows_W2.json).

Only the mirror half y0 >= 0 is solved ((y0, θ) -> (−y0, −θ) fills the rest).
Finished points go to a JSON-lines store (default runs/channel_map/points_W<W>.jsonl)
as they arrive: rerun the same command after an interrupt and only the
missing points are solved.  ``--held-out N`` solves N cell centres after the
grid and records the interpolation error in the provenance.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from flagenv.fidelity._build import format_axis as _fmt, parse_axis  # noqa: E402
from flagenv.fidelity.channel_map import (DEFAULT_FIXED, DEFAULT_GRID, DEFAULT_MAP, ETA_FIXED, FREE_FIXED,  # noqa: E402
                                          FREE_ROWS_GRID, FREE_ROWS_MAP, ROWS_GRID, ROWS_MAP, build_channel_map)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", action="store_true", help="two rows: tabulate over (H_top, H_bottom, y0/W, θ)")
    ap.add_argument("--free", action="store_true", help="with --rows: free space (RigidBEM) over (H_top, H_bottom)")
    ap.add_argument("--eta", action="store_true", help="with --rows: the whole channel, (H_top, H_bottom, eta, θ)")
    ap.add_argument("--eta-count", type=int, default=7, help="--eta: eta nodes over [-1, 1]")
    ap.add_argument("--theta-count", type=int, default=9, help="--eta: θ nodes over [-π/2, π/2]")
    ap.add_argument("--gap", type=float, default=0.05, help="--eta: closest approach to contact [λ]")
    ap.add_argument("--H", default=None, help="H* [λ] as start:stop:count (each row's, with --rows)")
    ap.add_argument("--y0", default=_fmt(DEFAULT_GRID["y0_over_W"]), help="y0/W as start:stop:count (symmetric)")
    ap.add_argument("--theta", default=_fmt(DEFAULT_GRID["theta"]), help="θ [rad] as start:stop:count (symmetric)")
    ap.add_argument("--W", type=float, default=DEFAULT_FIXED["W"], help="channel width [λ] (default 2)")
    ap.add_argument("--n", type=int, default=DEFAULT_FIXED["n_per_wavelength"], help="flagellum elements per λ")
    ap.add_argument("--phases", type=int, default=DEFAULT_FIXED["phases"], help="phases per beat (even)")
    ap.add_argument("--held-out", type=int, default=8, help="cell centres solved to measure the error (0: none)")
    ap.add_argument("--dask", default=None, metavar="ADDRESS", help="Dask scheduler (default: a LocalCluster)")
    ap.add_argument("--store", default=None, help="JSON-lines point store (resume file)")
    ap.add_argument("--out", default=None, help="output JSON (default: the shipped map for W = 2, else runs/)")
    args = ap.parse_args(argv)
    if args.phases % 2:
        ap.error("--phases must be even (the mirror fill shifts by half a beat)")
    if (args.free or args.eta) and not args.rows:
        ap.error("--free and --eta tabulate the two rows: give --rows too")
    if args.free and args.eta:
        ap.error("--free has no walls: no eta")
    if args.rows:
        H = parse_axis(args.H) if args.H else (FREE_ROWS_GRID if args.free else ROWS_GRID)["H_top"]
        grid = {"H_top": H, "H_bottom": H}
    else:
        grid = {"H": parse_axis(args.H or _fmt(DEFAULT_GRID["H"]))}
    if args.free:
        fixed = {**FREE_FIXED, "n_per_wavelength": args.n, "phases": args.phases}
        tag, shipped = "free", FREE_ROWS_MAP
    elif args.eta:
        grid.update({"eta": (-1.0, 1.0, args.eta_count), "theta": (-math.pi / 2, math.pi / 2, args.theta_count)})
        r_c = ETA_FIXED["A"] + grid["H_top"][1]
        fixed = {**ETA_FIXED, "W": args.W, "n_per_wavelength": args.n, "phases": args.phases, "contact_radius": r_c,
                 "gap": args.gap}
        tag = f"eta_W{args.W:g}"
        shipped = ROWS_MAP if args.W == 2.0 else None
    else:
        grid.update({"y0_over_W": parse_axis(args.y0), "theta": parse_axis(args.theta)})
        fixed = {**DEFAULT_FIXED, "W": args.W, "n_per_wavelength": args.n, "phases": args.phases}
        tag = f"W{args.W:g}"
        shipped = (None if args.rows else DEFAULT_MAP) if args.W == 2.0 else None
    tag = ("rows_" if args.rows else "") + tag
    store = Path(args.store or ROOT / "runs" / "channel_map" / f"points_{tag}.jsonl")
    out = Path(args.out) if args.out else (shipped or ROOT / "runs" / "channel_map" / f"channel_map_{tag}.json")
    t0 = time.perf_counter()
    table, stats = build_channel_map(grid=grid, fixed=fixed, store=store, client=args.dask, held_out=args.held_out,
                                     build_command="python scripts/build_channel_map.py " + " ".join(argv))
    print(f"points: {stats['reused']} from {store}, {stats['computed']} solved ({stats['half_points']} in the half)")
    if "validation" in table.provenance:
        v = {k: x for k, x in table.provenance["validation"].items() if k != "per_point"}
        print(json.dumps(v, indent=1))
    out.parent.mkdir(parents=True, exist_ok=True)
    table.save(out)
    print(f"wrote {out} ({out.stat().st_size / 1024:.1f} KiB, {table.provenance['table_points']} nodes, "
          f"{time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
