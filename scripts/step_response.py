"""Step responses of the flexible hairs (issue 10, section 4): start from the
settled gait at (H_a, Fm_a), switch to (H_b, Fm_b), record U per beat (and
per step over the first beats) until the hair state settles, and tabulate
the settle times (``flagenv/fidelity/step_response.py`` says what each
column means).

    python scripts/step_response.py                 # the shipped table + figure (LocalCluster)
    python scripts/step_response.py --dask tcp://scheduler:8786
    python scripts/step_response.py --plot-only     # redraw the figure from the shipped table
    python scripts/step_response.py --quick         # a coarse mesh, two switches (a smoke run)

Writes flagenv/fidelity/data/step_response.json (with provenance) and
docs/figures/step_response.png.  The switches run on Dask; each finished
one is appended to a JSON-lines store (runs/step_response/points.jsonl) as
it arrives, so a rerun after an interrupt only solves what is missing.
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from flagenv.fidelity import step_response as sr  # noqa: E402
from flagenv.fidelity._build import git_commit, point_key, read_store, solve_points  # noqa: E402
from flagenv.fidelity.surrogate import DATA_DIR  # noqa: E402

OUT = DATA_DIR / "step_response.json"
FIG = ROOT / "docs" / "figures" / "step_response.png"
STORE_FORMAT = "flagenv-step-response-points/2"


def run_rows(rows, swimmer, spc, max_beats, store: Path, dask_address=None, progress=True):
    """The switches on Dask (``fidelity._build.solve_points``): first the
    settled gait at every end point into a shared disk cache, then the
    switches, each appended to ``store`` as it finishes."""
    fixed = {"swimmer": swimmer, "steps_per_cycle": spc, "max_beats": max_beats,
             "cache_dir": str(store.parent / "settled")}
    ends = sorted({(r[h], r[f]) for r in rows for h, f in (("H_a", "Fm_a"), ("H_b", "Fm_b"))})
    points = [{k: r[k] for k in sr.AXES} for r in rows]
    done = read_store(store, fixed, STORE_FORMAT, sr.AXES) if store.exists() else {}
    if any(point_key(p, sr.AXES) not in done for p in points):
        solve_points([{"H": H, "Fm": Fm} for H, Fm in ends], fixed, sr.settle_point, axes=("H", "Fm"),
                     store_format="flagenv-settled-states/1", client=dask_address, progress=progress,
                     desc="settled states")
    done, _ = solve_points(points, fixed, sr.solve_point, axes=sr.AXES, store_format=STORE_FORMAT,
                           client=dask_address, store=store, progress=progress, desc="step responses")
    return [{k: v for k, v in done[point_key(p, sr.AXES)].items() if k != "point"} for p in points]


def table_text(rows) -> str:
    lines = ["| switch | H_a→H_b [λ] | Fm_a→Fm_b | U_a [λ/T] | U_b [λ/T] | beats to 90 % | ρ (state) | τ [beats] | ρ_b (periodic solve) | beats run | settled |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['kind']} | {r['H_a']:.4g}→{r['H_b']:.4g} | {r['Fm_a']:.3g}→{r['Fm_b']:.4g} | "
                         f"failed: {r['error'][:80]} |||||||||")
            continue
        lines.append(
            f"| {r['kind']} {r['direction']} | {r['H_a']:.4g}→{r['H_b']:.4g} | {r['Fm_a']:.3g}→{r['Fm_b']:.4g} | "
            f"{r['U_a']:+.5f} | {r['U_b']:+.5f} | {r['beats_to_90']:g} | {r['rate']:.3f} | {r['tau_beats']:.1f} | "
            f"{r['leading_eigenvalue_b']:.3f} | {r['beats']} | {'yes' if r['settled'] else 'no'} |")
    return "\n".join(lines)


def plot(table, path: Path):
    """Top: U per beat [λ/T] after each switch (beat 0: the settled U_a), with
    the settled U_b dotted.  Bottom: the hair state's distance to the
    settled gait at b (log scale), whose slope is the settling rate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in table["rows"] if "error" not in r]
    groups = (([r for r in rows if r["kind"] == "Fm" and r["direction"] == "softening"], "softening (Fm up), H* = 1/8"),
              ([r for r in rows if r["kind"] == "Fm" and r["direction"] == "stiffening"], "stiffening (Fm down), H* = 1/8"),
              ([r for r in rows if r["kind"] == "H"], "height step, fixed material (Fm ∝ H³)"))
    fig, axes = plt.subplots(2, 3, figsize=(16, 9))
    for col, (group, title) in enumerate(groups):
        top, bot = axes[0, col], axes[1, col]
        for k, r in enumerate(group):
            color = plt.cm.tab20(k % 20)
            n = np.arange(1, len(r["U_beat"]) + 1)
            lab = (f"Fm {r['Fm_a']:.3g}→{r['Fm_b']:.3g}" if r["kind"] == "Fm"
                   else f"H {r['H_a']:g}→{r['H_b']:g}, Fm {r['Fm_a']:.3g}→{r['Fm_b']:.3g}")
            tau = f", τ = {r['tau_beats']:.1f}" if np.isfinite(r["tau_beats"]) else ""
            top.plot(np.r_[0, n], np.r_[r["U_a"], r["U_beat"]], ".-", ms=3, color=color,
                     label=f"{lab} (90 % of U at beat {r['beats_to_90']:g})")
            top.axhline(r["U_b"], color=color, lw=0.8, ls=":")
            bot.semilogy(n, r["state_dist"], ".-", ms=3, color=color, label=f"{lab}{tau}"
                         + ("" if r["settled"] else ", not settled"))
        bot.axhline(table["provenance"]["settle_tol"], color="0.5", lw=0.8, ls="--")
        top.set_xlim(-0.5, 15.5)  # U settles within a few beats; the state's long tail is in the panel below
        top.set_title(title, fontsize=10)
        top.set_ylabel("cycle-mean U per beat [λ/T]")
        bot.set_ylabel("‖x_n − x_b‖∞ (hair state to settled b) [H, rad]")
        bot.set_xlabel("beats after the switch [T]")
        top.legend(fontsize=7)
        bot.legend(fontsize=7)
    sw = table["swimmer"]
    fig.suptitle(f"Step responses of the hairs, environments' swimmer (A* = {sw['A']}, L* = {sw['L']}, Nm = {sw['Nm']}); "
                 f"{table['steps_per_cycle']} steps per beat; dotted: settled U at b; dashed: settle tolerance",
                 fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dask", default=None, metavar="ADDRESS", help="Dask scheduler (default: a LocalCluster)")
    ap.add_argument("--store", default=None, help="JSON-lines store of finished switches (resume file)")
    ap.add_argument("--out", default=None, help=f"output JSON (default {OUT.relative_to(ROOT)})")
    ap.add_argument("--fig", default=None, help=f"figure (default {FIG.relative_to(ROOT)})")
    ap.add_argument("--steps-per-cycle", type=int, default=64)
    ap.add_argument("--max-beats", type=int, default=sr.MAX_BEATS)
    ap.add_argument("--plot-only", action="store_true", help="redraw the figure from the table")
    ap.add_argument("--quick", action="store_true", help="coarse mesh, two switches, into runs/ (smoke test)")
    args = ap.parse_args(argv)
    out = Path(args.out) if args.out else (ROOT / "runs" / "step_response" / "quick.json" if args.quick else OUT)
    fig = Path(args.fig) if args.fig else (ROOT / "runs" / "step_response" / "quick.png" if args.quick else FIG)
    if args.plot_only:
        table = sr.load(out)
        plot(table, fig)
        print(table_text(table["rows"]))
        print(f"wrote {fig}")
        return 0
    swimmer = dict(sr.ENV_SWIMMER)
    rows = sr.default_rows(swimmer)
    if args.quick:
        swimmer.update(Nm=8, n_per_wavelength=24)
        rows = [r for r in rows if r["kind"] == "Fm" and {r["Fm_a"], r["Fm_b"]} == {1.0, 10.0}]
        args.steps_per_cycle = min(args.steps_per_cycle, 32)
        args.max_beats = min(args.max_beats, 12)
    store = Path(args.store) if args.store else ROOT / "runs" / "step_response" / (
        "quick.jsonl" if args.quick else f"points_spc{args.steps_per_cycle}.jsonl")
    t0 = time.perf_counter()
    commit = git_commit()  # before the solves: the code they ran
    import subprocess

    tree_clean = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", "flagenv"], cwd=ROOT).returncode == 0
    done = run_rows(rows, swimmer, args.steps_per_cycle, args.max_beats, store, args.dask)
    from flagenv.physics.params import SwimmerParams
    import flagenv

    table = {
        "format": sr.FORMAT,
        "swimmer": SwimmerParams(**swimmer).as_dict(),
        "steps_per_cycle": args.steps_per_cycle,
        "provenance": {
            "source": "flagenv.physics.fsi.FlexibleFSI: the settled periodic state at a (fsi_cache.settled_state), "
                      "switched, then advanced beat by beat (flagenv/fidelity/step_response.py)",
            "resolution": {"steps_per_cycle": args.steps_per_cycle, "fsi_options": "defaults",
                           "n_per_wavelength": SwimmerParams(**swimmer).n_per_wavelength,
                           "n_per_hair": SwimmerParams(**swimmer).n_per_hair},
            "settle_tol": sr.SETTLE_TOL, "max_beats": args.max_beats,
            "units": {"H": "λ", "U": "λ/T", "t": "T (beats)", "state_dist": "positions in H, angles in rad",
                      "rate": "per beat", "tau_beats": "beats"},
            "package_version": flagenv.__version__, "git_commit": commit,
            "package_tree_clean": tree_clean,
            "build_command": "python scripts/step_response.py " + " ".join(argv),
            "built_utc": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
            "build_wall_s": round(time.perf_counter() - t0, 1),
            "solver_wall_s_total": round(sum(r["wall_s"] for r in done), 1),
        },
        "rows": done,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(table, indent=None, separators=(",", ":")) + "\n")
    plot(table, fig)
    print(table_text(done))
    print(f"wrote {out} and {fig}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
