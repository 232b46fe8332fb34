"""Build the cycle surrogate shipped with flagenv.

    python scripts/build_surrogate.py                      # default: H* in [0, 0.25], 101 nodes
    python scripts/build_surrogate.py --H 0:0.25:101 --out flagenv/fidelity/data/surrogate_rigid_H.json

Source: ``RigidBEM`` (fidelity "bem", rigid hairs) at its default spatial
resolution (64 elements per wavelength; per hair side the default
``physics.params.default_n_per_hair`` of the tallest hair in the grid, 7 for
H* = 0.25, held fixed over the grid so that the table is smooth in H*) for the reference
swimmer A* = 0.05, L* = 1, Nm = 16, paper mode, free space, with 16 phases
per beat (the cycle mean is converged to ~1e-12 against 64 phases; the
velocity carries only even harmonics up to the 4th above 1e-6 of it).
H* = 0 is the smooth flagellum (Nm = 0).

After the grid, the script solves every cell midpoint and records in the
provenance the largest interpolation error of the cycle averages, so the
file states its own accuracy.  The error in U is relative to
max(|U|, 0.1 |U_smooth|): near the reversal height U passes through zero
and a plain relative error means nothing there.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import flagenv  # noqa: E402
from flagenv.physics import RigidBEM, SwimmerParams  # noqa: E402
from flagenv.physics.params import default_n_per_hair  # noqa: E402
from flagenv.fidelity.surrogate import DEFAULT_TABLE, CycleSurrogate  # noqa: E402

FIXED = dict(A=0.05, L=1.0, Nm=16, mode="paper", domain="finite", n_per_wavelength=64, phases=16, log_length=10.0)


def params_at(H: float) -> SwimmerParams:
    return CycleSurrogate.params_for(FIXED, H=float(H))


def solve(H: float):
    return RigidBEM(params_at(H)).cycle()


def parse_grid(spec: str) -> np.ndarray:
    a, b, n = spec.split(":")
    return np.linspace(float(a), float(b), int(n))


def git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
    except Exception:  # not a checkout
        return "unknown"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--H", default="0:0.25:101", help="grid of H* [λ] as start:stop:count (default 0:0.25:101)")
    ap.add_argument("--out", default=str(DEFAULT_TABLE), help="output JSON path")
    ap.add_argument("--no-validate", action="store_true", help="skip the midpoint check")
    args = ap.parse_args(argv)

    H = parse_grid(args.H)
    # One hair resolution over the whole table: the package default for the
    # tallest hair.  The default rule (default_n_per_hair) steps up with H, and
    # each step is a jump of up to 2 % in the power (measured: a table built
    # with the H-dependent rule misses its midpoint check by 1.95 % in power
    # next to the step at H = 0.2415).  Holding n_per_hair fixed keeps U(H)
    # and P(H) smooth, and is at least the default resolution everywhere.
    FIXED["n_per_hair"] = default_n_per_hair(float(H[-1]), FIXED["Nm"])
    t0 = time.perf_counter()
    U_t, P_t, walls = [], [], []
    for h in tqdm(H, desc="surrogate grid (RigidBEM)"):
        r = solve(h)
        U_t.append(r.U_t)
        P_t.append(r.power_t)
        walls.append(r.wall_time_s)
    build_s = time.perf_counter() - t0
    fixed = {k: v for k, v in FIXED.items()}
    provenance = {
        "source_fidelity": "bem",
        "source_solver": "flagenv.physics.bem.RigidBEM",
        "hairs": "rigid",
        "resolution": {"n_per_wavelength": FIXED["n_per_wavelength"],
                       "n_per_hair": FIXED["n_per_hair"],
                       "n_per_hair_rule": "default_n_per_hair(H_max of the grid, Nm), held fixed over the grid",
                       "phases": FIXED["phases"]},
        "grid": {"H": {"start": float(H[0]), "stop": float(H[-1]), "count": int(H.size), "unit": "λ"}},
        "package_version": flagenv.__version__,
        "git_commit": git_commit(),
        "built_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "build_command": "python scripts/build_surrogate.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "build_wall_s": round(build_s, 2),
        "median_cycle_wall_s": float(np.median(walls)),
        "units": {"U_t": "λ/T", "power_t": "μλ²/T²", "H": "λ"},
        "notes": "H = 0 is the smooth flagellum (Nm = 0). Cycle averages are means over the phases.",
    }
    table = CycleSurrogate({"H": H}, fixed, FIXED["phases"], {"U_t": np.array(U_t), "power_t": np.array(P_t)},
                           provenance)

    if not args.no_validate:
        mids = 0.5 * (H[:-1] + H[1:])
        U_smooth = float(np.mean(U_t[0])) if H[0] == 0.0 else float(solve(0.0).U)
        errU, errP = [], []
        for h in tqdm(mids, desc="midpoint check"):
            r = solve(h)
            s = table.cycle(H=float(h))
            errU.append(abs(s["U"] - r.U) / max(abs(r.U), 0.1 * abs(U_smooth)))
            errP.append(abs(s["power"] - r.power) / r.power)
        iU, iP = int(np.argmax(errU)), int(np.argmax(errP))
        table.provenance["validation"] = {
            "points": "every cell midpoint",
            "count": int(mids.size),
            "max_rel_err_U": float(errU[iU]),
            "at_H_U": float(mids[iU]),
            "max_rel_err_power": float(errP[iP]),
            "at_H_power": float(mids[iP]),
            "U_error_definition": "|U_sur - U_bem| / max(|U_bem|, 0.1 |U_smooth|)",
        }
        print(json.dumps(table.provenance["validation"], indent=1))
    table.save(args.out)
    size = Path(args.out).stat().st_size
    print(f"wrote {args.out} ({size / 1024:.1f} KiB, {H.size} nodes, {build_s:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
