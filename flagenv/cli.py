"""The ``flagenv`` command line.

    flagenv velocity --A 0.05 --L 1 --H 0.125 --Nm 16 --mode paper --domain finite --phases 32 --json
    flagenv sweep --vary H=0:0.25:11 [--vary A=0.025,0.05,0.1] --csv out.csv --plot out.png
    flagenv render --id flagenv/Shuttle-v0 --steps 200 --policy bang-bang --out rollout.gif

Bad input gives a one-line message on stderr and exit code 2, never a
traceback, and is refused before any long work: parameters, every point of a
sweep, output paths and formats, environment ids and fidelities are checked
first.

``flagenv velocity`` with the FSI (flexible hairs) reports each beat of the
periodic-state solve on stderr (beat, U, state residual, leading
eigenvalue; ``--quiet`` silences it; never on stdout, so ``--json`` stays
one object) and stops after ``--max-beats`` beats (default
DEFAULT_MAX_BEATS; 0: no limit) with one line on stderr (the last U and the
state residual) and exit code 3.  A solve whose discrete drag loses
positivity (``DiscreteDragError``: a hair closer to an element than the
mesh resolves) stops with one line that names the time, the last completed
beat's U and state residual, and the remedy as flags (``--n-per-wavelength``,
``--contact-delta``), and exit code 4.
"""
from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import os
import sys

import numpy as np

from agents import cli as agents_cli  # flagenv train / evaluate, and the input checks shared with them
from agents.cli import check_output, make_env_or_refuse
from .physics.errors import BeatBudgetError, DiscreteDragError, NearContactError, SolverError
from .physics.params import DOMAINS, MODES, SwimmerParams, check_int, check_range, default_n_per_hair
from .fidelity.solve import FIDELITIES, check_rows, resolve_fidelity, swimming_velocity
from .envs.scripted import POLICIES, scripted_action  # the render command's hand-written policies

SWEEPABLE = {"A": float, "L": float, "H": float, "H_top": float, "H_bottom": float, "Nm": int, "Fm": float,
             "Fm_top": float, "Fm_bottom": float, "n_per_wavelength": int,
             "n_per_hair": int, "phases": int, "W": float, "y0": float, "theta": float}
# units of the result columns (velocity print-out, sweep plot); the columns --y can plot
UNITS = {"U": "λ/T", "U_smooth": "λ/T", "U_star": "U/U_smooth", "V": "λ/T", "U_lab": "λ/T", "V_lab": "λ/T",
         "Omega": "rad/T", "power": "μλ²/T²",
         "wall_time_s": "s", "Q": "λ²/T", "dp": "μ/T", "radius": "λ"}
# axis labels where "NAME [UNIT]" does not say it
LABELS = {"U_star": "U* = U/U_smooth", "A": "A* = A/λ", "L": "L* = L/λ", "H": "H* = H/λ",
          "H_top": "H_top* = H_top/λ (upper row)", "H_bottom": "H_bottom* = H_bottom/λ (lower row)", "Nm": "Nm [hairs per λ]",
          "Fm": "Fm (flexibility number)", "Fm_top": "Fm_top (upper row)", "Fm_bottom": "Fm_bottom (lower row)",
          "n_per_wavelength": "n_per_wavelength [elements per λ]",
          "n_per_hair": "n_per_hair [elements per hair side]", "phases": "phases [per beat]",
          "W": "W* = W/λ (channel width)", "y0": "y0/λ (offset from the centre line)", "theta": "theta [rad]",
          "Q": "Q, flux through the channel [λ²/T]", "dp": "Δp over the cell [μ/T]"}
VIDEO_SUFFIXES = (".gif", ".mp4")
# the beat budget of `flagenv velocity` with the FSI: on the reference scene
# (A* = 0.1, Nm = 8, H* = 1/8) at Fm = 1000, where the periodic solve does not
# settle, 100 beats take 194 s of CPU (1.9 s a beat; docs/flexible.md, "The
# extremes table"); the gaits that settle take 3-24 beats at Fm <= 10 there
# (docs/flexible.md, "Convergence")
DEFAULT_MAX_BEATS = 100
EXIT_BUDGET = 3  # exit code of a solve stopped at its beat budget
EXIT_RESOLUTION = 4  # exit code of a solve whose mesh no longer resolves the geometry (DiscreteDragError)


class CLIError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors (a bad int, a missing value) are one line
    with exit code 2, like every other bad input."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _add_swimmer_args(ap: argparse.ArgumentParser) -> None:
    g = ap.add_argument_group("swimmer (units: λ, T)")
    g.add_argument("--A", type=float, default=0.05, help="wave amplitude A* = A/λ (default 0.05)")
    g.add_argument("--L", type=float, default=1.0, help="flagellum length L* = L/λ (default 1)")
    g.add_argument("--H", type=float, default=0.0, help="mastigoneme height H* = H/λ, both rows (default 0: smooth)")
    g.add_argument("--H-top", type=float, default=None,
                   help="height of the upper row of hairs [λ] (default: H); 0 = no hairs on that side")
    g.add_argument("--H-bottom", type=float, default=None,
                   help="height of the lower row of hairs [λ] (default: H); unequal rows turn the swimmer "
                        "(--mode free reports V and Omega)")
    g.add_argument("--Nm", type=int, default=16, help="mastigonemes per wavelength (default 16)")
    g.add_argument("--mode", default="paper", help=f"kinematics, one of {MODES}")
    g.add_argument("--domain", default="finite", help=f"one of {DOMAINS}")
    c = ap.add_argument_group("channel (with --domain channel; walls at rest, units λ and rad)")
    c.add_argument("--W", type=float, default=None, help="channel width W* = W/λ, walls at y = ±W/2")
    c.add_argument("--y0", type=float, default=None, help="lateral offset of the swimmer from the centre line (default 0)")
    c.add_argument("--theta", type=float, default=None, help="angle of the body axis to the channel axis [rad] (default 0)")
    c.add_argument("--channel-length", type=float, default=None,
                   help="open ends: the channel's length [λ] between two reservoirs at equal pressure "
                        "(default: closed ends, no net flux)")
    g.add_argument("--Fm", type=float, default=None, help="flexibility number; > 0 selects the FSI solver")
    g.add_argument("--Fm-top", type=float, default=None,
                   help="the upper row's Fm (FSI; with --Fm-bottom, rows of different rigidity and one height)")
    g.add_argument("--Fm-bottom", type=float, default=None,
                   help="the lower row's Fm (FSI; with --Fm-top, or with --Fm for the upper row)")
    g.add_argument("--fidelity", default=None,
                   help=f"one of {FIDELITIES} or auto (default: fsi if Fm > 0 else bem)")
    g.add_argument("--tolerance", type=float, default=None,
                   help="with --fidelity auto: the relative error in U you accept (default 0.05)")
    r = ap.add_argument_group("resolution")
    r.add_argument("--phases", type=int, default=32, help="phases per beat cycle (default 32)")
    r.add_argument("--n-per-wavelength", type=int, default=64, help="flagellum elements per wavelength (default 64)")
    r.add_argument("--steps-per-cycle", type=int, default=None,
                   help="time steps per beat for the FSI solver (BDF2) (default 64; unused at Fm = 0)")
    r.add_argument("--n-per-hair", type=int, default=None,
                   help="elements per mastigoneme side (default 4, or more where the hair spacing needs it)")


def _params_from(ns: dict) -> SwimmerParams:
    """The swimmer of the arguments; every value is checked (a negative Nm
    too where H = 0), then a smooth swimmer is reported with Nm = 0."""
    H, Nm = ns["H"], ns["Nm"]
    rows = {k: ns[k] for k in ("H_top", "H_bottom") if ns.get(k) is not None}
    H_mesh = max([H, *rows.values()])  # the taller row sizes the hair mesh (invalid values: SwimmerParams says)
    n_hair = ns["n_per_hair"] if ns["n_per_hair"] is not None else default_n_per_hair(H_mesh, Nm)
    walls = {k: ns[k] for k in ("W", "y0", "theta", "channel_length") if ns.get(k) is not None}
    for k in ("y0", "theta"):
        if ns.get(k) is not None and ns.get("domain") != "channel":  # even --y0 0: it asks for walls
            raise CLIError(f"--{k} needs walls: give --domain channel (domain {ns.get('domain')!r} has none)")
    p = SwimmerParams(A=ns["A"], L=ns["L"], H=H, Nm=Nm, mode=ns["mode"], domain=ns["domain"],
                      n_per_wavelength=ns["n_per_wavelength"], n_per_hair=n_hair, phases=ns["phases"],
                      **walls, **rows)
    if p.domain == "channel":
        from .physics.channel import check_fit

        check_fit(p)  # W wider than the swimmer, no wall crossed at any phase (hairs included)
    return p if p.has_hairs else p.smooth()


def _prepare(ns: dict):
    """Check the arguments of one solve without solving: (params, fidelity, options)."""
    p = _params_from(ns)
    opts = {}
    if ns.get("Fm_top") is not None or ns.get("Fm_bottom") is not None:
        if ns.get("Fm") is not None and ns.get("Fm_top") is not None:
            raise CLIError("give --Fm (both rows) or --Fm-top (the upper row), not both")
        top = ns["Fm_top"] if ns.get("Fm_top") is not None else ns.get("Fm")
        if top is None or ns.get("Fm_bottom") is None:
            raise CLIError("--Fm-top and --Fm-bottom go together (or --Fm for the upper row with --Fm-bottom)")
        check_range("Fm_top", top, 0.0, math.inf, lo_open=True)
        check_range("Fm_bottom", ns["Fm_bottom"], 0.0, math.inf, lo_open=True)
        ns = {**ns, "Fm": top}
        if ns["Fm_bottom"] != top:
            opts["Fm_bottom"] = ns["Fm_bottom"]
    if ns.get("Fm") is not None:
        check_range("Fm", ns["Fm"], 0.0, math.inf)  # 0 means rigid
        opts["Fm"] = ns["Fm"]
    if ns.get("steps_per_cycle") is not None:
        if ns.get("Fm") is None and ns.get("fidelity") != "fsi":
            raise CLIError("--steps-per-cycle needs the FSI solver (--Fm > 0)")
        opts["steps_per_cycle"] = ns["steps_per_cycle"]
    fid = ns.get("fidelity")
    if ns.get("tolerance") is not None:
        if fid != "auto":
            raise CLIError("--tolerance goes with --fidelity auto")
        opts["tolerance"] = ns["tolerance"]
    if ns.get("Fm") == 0:  # Fm = 0 means rigid hairs: no time steps (a sweep over Fm may start at 0)
        opts.pop("Fm")
        opts.pop("steps_per_cycle", None)
        fid = fid or "bem"
    resolved = resolve_fidelity(fid, opts.get("Fm"))
    check_rows(p, resolved)  # an unknown fidelity, or one without unequal rows
    if ns.get("max_beats") is not None:
        check_int("--max-beats", ns["max_beats"], 0, 10**7)
        if resolved != "fsi":
            raise CLIError(f"--max-beats bounds the FSI's periodic-state solve: it needs --fidelity fsi "
                           f"(or --Fm > 0), not {resolved!r}")
    if ns.get("contact_delta") is not None:
        check_range("--contact-delta", ns["contact_delta"], 0.0, math.inf, lo_open=True)
        if resolved != "fsi":
            raise CLIError(f"--contact-delta is the FSI's contact range: it needs --fidelity fsi (or --Fm > 0), "
                           f"not {resolved!r}")
        opts["contact_delta"] = ns["contact_delta"]
    if resolved == "fsi" and "max_beats" in ns:  # (flagenv velocity; a sweep has no budget)
        budget = DEFAULT_MAX_BEATS if ns["max_beats"] is None else ns["max_beats"]
        opts["max_beats"] = budget or None  # 0: no limit
    return p, fid, opts


def _solve(prepared, progress: bool = False) -> dict:
    p, fid, opts = prepared
    return swimming_velocity(p, fid, progress=progress, **opts)


def _beat_reporter(stream=None):
    """A progress callback of the FSI's periodic-state solve that writes
    one line per beat (``fsi_periodic.BeatProgress.line``) to stderr."""

    def report(info):
        print(f"flagenv: {info.line()}", file=stream or sys.stderr, flush=True)

    return report


def cmd_velocity(args) -> int:
    prepared = _prepare(vars(args))
    if resolve_fidelity(prepared[1], prepared[2].get("Fm")) == "fsi":
        progress = False if args.quiet else _beat_reporter()
    else:
        progress = not args.json and not args.quiet and sys.stderr.isatty()
    out = _solve(prepared, progress=progress)
    if args.json:
        print(json.dumps(out))
        return 0
    n_wl, n_hair, phases = ("-" if out[k] is None else f"{out[k]:g}"
                            for k in ("n_per_wavelength_used", "n_per_hair_used", "phases_used"))
    heights = (f"H*={out['H']}" if out.get("H_top") is None
               else f"H_top*={out['H_top']} H_bottom*={out['H_bottom']}")
    print(f"fidelity={out['fidelity']} mode={out['mode']} domain={out['domain']} A*={out['A']} L*={out['L']} "
          f"{heights} Nm={out['Nm']}  (resolution used: n/λ={n_wl}, n/hair={n_hair}, phases={phases})")
    if out.get("domain") == "channel":
        ends = ("closed ends (far field 'closed': no net flux)" if out["channel_length"] is None
                else f"open ends (far field 'open'), length {out['channel_length']:g} λ")
        print(f"  channel: W={out['W']:g} λ, y0={out['y0']:g} λ, theta={out['theta']:g} rad, {ends}")
    for key, name in (("U", "U"), ("U_smooth", "U_smooth"), ("U_star", "U*"), ("V", "V"), ("Omega", "Omega"),
                      ("U_lab", "U_lab"), ("V_lab", "V_lab"),
                      ("Q", "Q"), ("dp", "dp"), ("power", "power"), ("wall_time_s", "wall time")):
        if key not in out:
            continue
        note = {"U": "  (body frame, +x = wave direction)", "V": "  (body frame, +y = upper row's side)",
                "Omega": "  (counter-clockwise)", "U_lab": "  (lab frame, along the channel)",
                "V_lab": "  (lab frame, across the channel)"}.get(key, "") if out["mode"] == "free" else \
            ("  (body frame, +x = wave direction)" if key == "U" else "")
        print(f"  {name:<10s} {out[key]: .6e}  {UNITS[key]}{note}")
    if out.get("H_top") is not None and out["mode"] == "free" and out["Omega"] != 0.0:
        print(f"  {'U/Omega':<10s} {out['U'] / out['Omega']: .6e}  {UNITS['radius']}  (turning radius, cycle means)")
    return 0


def _parse_vary(spec: str):
    """NAME=a:b:n (n points from a to b) or NAME=v1,v2,..."""
    if "=" not in spec:
        raise CLIError(f"--vary {spec!r}: expected NAME=start:stop:count or NAME=v1,v2,...")
    name, vals = spec.split("=", 1)
    if name not in SWEEPABLE:
        raise CLIError(f"--vary {name!r}: can sweep one of {sorted(SWEEPABLE)}")
    cast = SWEEPABLE[name]
    try:
        if ":" in vals:
            a, b, n = vals.split(":")
            if int(n) < 1:
                raise ValueError(f"count {n} must be at least 1")
            values = np.linspace(float(a), float(b), int(n))
        else:
            values = [float(v) for v in vals.split(",")]
    except ValueError as exc:
        raise CLIError(f"--vary {spec!r}: expected NAME=start:stop:count or NAME=v1,v2,... ({exc})") from None
    if not all(math.isfinite(v) for v in values):
        raise CLIError(f"--vary {spec!r}: values must be finite")
    if cast is int:
        if any(abs(v - round(v)) > 1e-12 for v in values):
            raise CLIError(f"--vary {name}: values must be integers")
        values = [int(round(v)) for v in values]
    else:
        values = [float(v) for v in values]
    if not values:
        raise CLIError(f"--vary {spec!r}: no values")
    return name, values


def _check_plot_path(path: str) -> None:
    """An image path matplotlib can write (its format from the suffix)."""
    from matplotlib.backend_bases import FigureCanvasBase

    check_output("--plot", path)
    formats = FigureCanvasBase.get_supported_filetypes()
    suffix = os.path.splitext(path)[1].lower().lstrip(".")
    if suffix not in formats:
        suffixes = ", ".join("." + f for f in sorted(formats))
        raise CLIError(f"--plot {path}: give an image file ending in one of {suffixes}")


def cmd_sweep(args) -> int:
    from tqdm import tqdm

    if not 1 <= len(args.vary) <= 2:
        raise CLIError("give --vary once or twice (one or two swept parameters)")
    axes = [_parse_vary(v) for v in args.vary]
    if len(axes) == 2 and axes[0][0] == axes[1][0]:
        raise CLIError("the two --vary parameters must differ")
    if args.y not in UNITS:
        raise CLIError(f"--y {args.y!r}: can plot one of {sorted(UNITS)}")
    check_output("--csv", args.csv)
    if args.plot:
        _check_plot_path(args.plot)
    base = vars(args)
    grid = list(itertools.product(*[vals for _, vals in axes]))
    # every point is checked before the first is solved
    prepared = [_prepare({**base, **{name: v for (name, _), v in zip(axes, point)}}) for point in grid]
    rows, failures = [], []
    for point, prep in zip(tqdm(grid, desc="sweep", disable=True if args.quiet else None), prepared):
        swept = {name: v for (name, _), v in zip(axes, point)}
        try:
            rows.append({**_solve(prep), **swept, "error": ""})
        except (ValueError, NearContactError, SolverError) as exc:
            # one failed point (a near-contact, a non-converged FSI run) is recorded, not dropped or faked
            failures.append(exc)
            rows.append({**swept, "error": f"{type(exc).__name__}: {exc}"})
    if len(failures) == len(rows):
        raise failures[0]
    # every column of every row (rungs add their own diagnostics), the solved rows' order first
    keys = list(dict.fromkeys(k for r in sorted(rows, key=lambda r: bool(r["error"])) for k in r))
    with open(args.csv, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, restval="", lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    if not args.quiet:
        names = [n for n, _ in axes]
        cols = names + ["U", "U_star", "power", "wall_time_s"]
        print(" ".join(f"{c:>12s}" for c in cols))
        for r in rows:
            if r["error"]:
                print(" ".join(f"{r[c]:>12.5g}" for c in names) + f"  failed: {r['error'][:80]}")
                continue
            print(" ".join(f"{r[c]:>12.5g}" if isinstance(r[c], float) else f"{r[c]:>12}" for c in cols))
        print(f"wrote {len(rows)} rows to {args.csv}")
    if failures:
        print(f"flagenv: warning: {len(failures)} of {len(rows)} points failed (see the 'error' column of {args.csv})",
              file=sys.stderr)
    if args.plot:
        _plot_sweep([r for r in rows if not r["error"]], axes, args.plot, args.y)
        if not args.quiet:
            print(f"wrote {args.plot}")
    return 0


def _label(name: str) -> str:
    """An axis label with its units: "U [λ/T]", "H* = H/λ", ..."""
    return LABELS.get(name) or f"{name} [{UNITS[name]}]"


def _plot_sweep(rows, axes, path, ykey):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.6))
    x_name = axes[0][0]
    if len(axes) == 1:
        ax.plot([r[x_name] for r in rows], [r[ykey] for r in rows], "o-")
    else:
        z_name = axes[1][0]
        for z in axes[1][1]:
            sel = [r for r in rows if r[z_name] == z]
            ax.plot([r[x_name] for r in sel], [r[ykey] for r in sel], "o-", label=f"{z_name}={z:g}")
        ax.legend()
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel(_label(x_name))
    ax.set_ylabel(_label(ykey))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _check_video_path(path: str) -> None:
    """A .gif, or an .mp4 where imageio-ffmpeg is installed."""
    check_output("--out", path)
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in VIDEO_SUFFIXES:
        raise CLIError(f"--out {path}: unsupported format {suffix or '(no suffix)'!r}; write one of {VIDEO_SUFFIXES}")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise CLIError(f"--out {path}: .mp4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg); "
                           "or write a .gif") from None


def cmd_render(args) -> int:
    import imageio.v2 as imageio

    check_int("--steps", args.steps, 1, math.inf)
    check_range("--fps", args.fps, 0.0, math.inf, lo_open=True)
    check_int("--seed", args.seed, 0, 2**32 - 1)
    _check_video_path(args.out)
    kwargs = {"render_mode": "rgb_array"}
    if args.fidelity is not None:
        kwargs["fidelity"] = args.fidelity
    if args.beats_per_step is not None:
        kwargs["beats_per_step"] = args.beats_per_step
    env = make_env_or_refuse("--id", args.id, **kwargs)
    env.action_space.seed(args.seed)
    obs, _ = env.reset(seed=args.seed)
    frames = [env.render()]
    for _ in range(args.steps):
        obs, _, term, trunc, _ = env.step(scripted_action(args.policy, env, obs))
        frames.append(env.render())
        if term or trunc:
            break
    env.close()
    if args.out.lower().endswith(".gif"):
        imageio.mimsave(args.out, frames, duration=1.0 / args.fps, loop=0)
    else:
        imageio.mimsave(args.out, frames, fps=args.fps)
    if not args.quiet:
        print(f"wrote {len(frames)} frames to {args.out}")
    return 0


def cmd_bench(args) -> int:
    from .fidelity.bench import markdown, pareto_plot, run_bench

    if args.workers is not None:
        check_int("--workers", args.workers, 1, math.inf)
    check_output("--out", args.out, folder=True)
    client = None
    if args.dask is not None:
        if args.workers is not None:
            raise CLIError("--workers sets local processes; with --dask the cluster's workers run the bench")
        from dask.distributed import Client

        try:  # reach the scheduler before the bench starts
            client = Client(args.dask, timeout="5s")
        except (OSError, ValueError) as exc:
            raise CLIError(f"--dask {args.dask}: no Dask scheduler there ({exc})") from None
    try:
        rows, wall = run_bench(quick=args.quick, workers=args.workers, dask_address=client,
                               progress=not args.quiet)
    finally:
        if client is not None:
            client.close()
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench.json"), "w") as fh:
        json.dump({"rows": rows, "wall_s": wall, "quick": args.quick}, fh, indent=1)
    table = markdown(rows)
    with open(os.path.join(args.out, "bench.md"), "w") as fh:
        fh.write(table + "\n")
    pareto_plot(rows, os.path.join(args.out, "pareto.png"))
    if not args.quiet:
        print(table)
        print(f"wrote {args.out}/bench.json, bench.md, pareto.png ({wall:.0f} s)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="flagenv", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    v = sub.add_parser("velocity", help="cycle-averaged swimming velocity of one swimmer")
    _add_swimmer_args(v)
    v.add_argument("--json", action="store_true", help="print one JSON object")
    v.add_argument("--max-beats", type=int, default=None,
                   help=f"FSI: the most beats of the periodic-state solve (default {DEFAULT_MAX_BEATS}, a few minutes "
                        "on the reference scene; 0: no limit); past it the solve stops with the last U and the "
                        f"state residual on stderr and exit code {EXIT_BUDGET}")
    v.add_argument("--quiet", action="store_true", help="no progress on stderr (the FSI's beats, a phase bar)")
    v.add_argument("--contact-delta", type=float, default=None,
                   help="FSI: range δ [λ] of the contact barrier between hairs and the flagellum (default "
                        "max(0.05 H, 0.4/n-per-wavelength)); a larger δ keeps floppy hairs further from the "
                        "elements they fold onto, where the discrete drag can lose positivity")
    v.set_defaults(func=cmd_velocity)
    s = sub.add_parser("sweep", help="grid over one or two parameters, written as CSV (and a plot)")
    _add_swimmer_args(s)
    s.add_argument("--vary", action="append", default=[], metavar="NAME=a:b:n|v1,v2",
                   help=f"swept parameter, one of {sorted(SWEEPABLE)}; give once or twice")
    s.add_argument("--csv", default="sweep.csv", help="output CSV path (default sweep.csv)")
    s.add_argument("--plot", default=None, help="optional PNG path")
    s.add_argument("--y", default="U", help="column to plot (default U)")
    s.add_argument("--quiet", action="store_true")
    s.set_defaults(func=cmd_sweep)
    b = sub.add_parser("bench", help="measure the speed/accuracy trade of every fidelity rung over a scene suite")
    b.add_argument("--out", default="runs/bench", help="output folder: bench.json, bench.md, pareto.png")
    b.add_argument("--quick", action="store_true", help="the 5 quick scenes (bench.QUICK_SCENES) instead of all 17")
    b.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores)")
    b.add_argument("--dask", default=None, metavar="ADDRESS", help="run on a Dask cluster at this scheduler address")
    b.add_argument("--quiet", action="store_true")
    b.set_defaults(func=cmd_bench)
    r = sub.add_parser("render", help="roll out an environment and write a GIF (or MP4) of it")
    r.add_argument("--id", default="flagenv/Reach-v0", help="environment id (default flagenv/Reach-v0)")
    r.add_argument("--steps", type=int, default=150, help="control steps (default 150)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--policy", choices=POLICIES, default="bang-bang",
                   help="hand-written policy: bang-bang toward the target (default; pursuit steering on the 2-D "
                        "ids), random, hold-max, hold-min")
    r.add_argument("--fidelity", default=None, help="env fidelity: surrogate (default), rft, bem")
    r.add_argument("--beats-per-step", type=float, default=None, help="control step in beats [T]")
    r.add_argument("--fps", type=float, default=15.0, help="frames per second of the output (default 15)")
    r.add_argument("--out", default="rollout.gif", help="output path, .gif or .mp4 (default rollout.gif)")
    r.add_argument("--quiet", action="store_true")
    r.set_defaults(func=cmd_render)
    agents_cli.register(sub)  # flagenv train / evaluate (agents/; imports torch only when run)
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except BeatBudgetError as exc:  # not bad input: the solve ran out of beats (one line, its own exit code)
        print(f"flagenv: {exc}; raise --max-beats (0: no limit)", file=sys.stderr)
        return EXIT_BUDGET
    except DiscreteDragError as exc:  # not bad input: the mesh stopped resolving the hairs (one line, its own code)
        remedy = exc.state.get("remedy", {})
        flags = " or ".join(f"--{k.replace('_', '-')} {v:g}" for k, v in remedy.items())
        print(f"flagenv: error: {exc}; on the command line: {flags}", file=sys.stderr)
        return EXIT_RESOLUTION
    except (CLIError, ValueError, NearContactError, SolverError) as exc:
        print(f"flagenv: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flagenv: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of our output left (flagenv velocity | head -1)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
