"""Build the steady-gait table over (H, Fm) for the stiffness modes: the
environments' swimmer (A* = 0.05, L* = 1, Nm = 16, paper mode) with flexible
mastigonemes, its per-phase U and power at the settled periodic FSI state of
every node (flagenv/fidelity/stiffness_map.py).

    python scripts/build_stiffness_map.py                         # LocalCluster, default grid
    python scripts/build_stiffness_map.py --dask tcp://scheduler:8786
    python scripts/build_stiffness_map.py --H 0:0.125:6 --Fm 0.01:10:7 --steps 64 --held-out 4

H is linear (start:stop:count), Fm geometric (start:stop:count).  Finished
nodes go to a JSON-lines store (default runs/stiffness_map/points.jsonl) as
they arrive: rerun the same command after an interrupt and only the missing
nodes are solved.  ``--held-out N`` solves N cell centres (midway in H and
ln Fm) and records the interpolation error in the provenance.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from flagenv.fidelity._build import format_axis as _fmt, parse_axis  # noqa: E402
from flagenv.fidelity.stiffness_map import DEFAULT_FIXED, DEFAULT_GRID, DEFAULT_MAP, build_stiffness_map  # noqa: E402


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--H", default=_fmt(DEFAULT_GRID["H"]), help="H* [λ] as start:stop:count (linear)")
    ap.add_argument("--Fm", default=_fmt(DEFAULT_GRID["Fm"]), help="Fm as start:stop:count (geometric)")
    ap.add_argument("--n", type=int, default=DEFAULT_FIXED["n_per_wavelength"], help="flagellum elements per λ")
    ap.add_argument("--n-per-hair", type=int, default=DEFAULT_FIXED["n_per_hair"], help="elements per hair")
    ap.add_argument("--Nm", type=int, default=DEFAULT_FIXED["Nm"], help="mastigonemes per λ")
    ap.add_argument("--steps", type=int, default=DEFAULT_FIXED["phases"], help="FSI steps per beat (= phases)")
    ap.add_argument("--held-out", type=int, default=0, help="cell centres solved to measure the error (0: none)")
    ap.add_argument("--dask", default=None, metavar="ADDRESS", help="Dask scheduler (default: a LocalCluster)")
    ap.add_argument("--store", default=None, help="JSON-lines point store (resume file)")
    ap.add_argument("--out", default=None, help=f"output JSON (default {DEFAULT_MAP.relative_to(ROOT)})")
    args = ap.parse_args(argv)
    grid = {"H": parse_axis(args.H), "Fm": parse_axis(args.Fm)}
    fixed = {**DEFAULT_FIXED, "n_per_wavelength": args.n, "n_per_hair": args.n_per_hair, "Nm": args.Nm,
             "phases": args.steps}
    store = Path(args.store or ROOT / "runs" / "stiffness_map" / "points.jsonl")
    out = Path(args.out) if args.out else DEFAULT_MAP
    t0 = time.perf_counter()
    table, stats = build_stiffness_map(grid=grid, fixed=fixed, store=store, client=args.dask,
                                       held_out=args.held_out,
                                       build_command="python scripts/build_stiffness_map.py " + " ".join(argv))
    print(f"nodes: {stats['reused']} from {store}, {stats['computed']} solved ({stats['nodes']} in the grid)")
    if "validation" in table.provenance:
        print(json.dumps({k: v for k, v in table.provenance["validation"].items() if k != "per_point"}, indent=1))
    out.parent.mkdir(parents=True, exist_ok=True)
    table.save(out)
    print(f"wrote {out} ({out.stat().st_size / 1024:.1f} KiB, {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
