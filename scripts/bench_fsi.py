"""Benchmark: one FSI time step against one rigid phase solve at the same mesh,
and one converged periodic cycle (issue 3, "Speed").

    python scripts/bench_fsi.py                  # reference scene, Fm = 1
    python scripts/bench_fsi.py --Fm 10 --repeat 30

Reference scene: L* = 1, Nm = 8, H* = 1/8, A* = 0.1 at the default
resolution (SwimmerParams defaults: 64 elements per wavelength, 4 per hair).
Both timings are taken in the same process, medians over ``--repeat`` calls,
after a warm-up (numba compilation, first-touch allocations).

* rigid phase solve: ``RigidBEM.solve_state`` at the rigid shape of a phase
  (G assembly + saddle-point LU + solve), the work of one phase of
  ``RigidBEM.cycle``.
* FSI step: ``FlexibleFSI.step`` after one beat cycle of spin-up (G assembly
  at the predicted configuration, G's LU, the condensed drag stiffness and
  the Newton iterations on the beams).
* converged cycle: ``FlexibleFSI.cycle()`` from straight hairs until the
  hair state is periodic (the Anderson fixed point of the beat map, issue
  10); reported as the wall time of the whole run and per beat.
"""
from __future__ import annotations

import os

# The matrices here are small (a few hundred rows): multithreaded BLAS only
# adds synchronisation, and on a shared machine its spinning threads make a
# 258×258 LU ~70× slower (measured: 1.2 ms on one thread, 86 ms on two under
# load).  One thread unless the caller says otherwise; set before numpy loads.
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from flagenv.physics import SwimmerParams
from flagenv.physics.bem import RigidBEM
from flagenv.physics.fsi import FlexibleFSI
from flagenv.physics.geometry import body_state


def median_time(fn, repeat):
    ts = []
    for i in range(repeat):
        t0 = time.perf_counter()
        fn(i)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), min(ts)


def stability_table(max_cycles=3):
    """Each extreme case of issues 3 and 10 either finishes with finite
    numbers or stops with a specific error, never on contact inside issue
    10's box (the same cases as
    tests/physics/test_fsi.py::test_stability_extremes_finite_or_clear_error,
    on the tests' coarse mesh: 32 elements per wavelength, 3 per hair)."""
    from flagenv.physics.errors import NearContactError, SolverError

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "physics"))
    from flex_reference import stability_cases

    cases = stability_cases()
    print("| case | outcome | U [λ/T] | cycles | Newton max | substeps | wall [s] | CPU [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for label, p, Fm, S, beats, in_box in cases:
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            f = FlexibleFSI(p, Fm, steps_per_cycle=S, min_cycles=1, max_cycles=beats, strict=False)
            r = f.cycle(method="march")
            out = "finite" + ("" if r.converged else f" (not settled in {beats} beats)")
            out += f", min gap {f.min_gap / f.contact.delta:.2f} δ, strain {r.axial_strain_max:.1e}"
            row = (out, f"{r.U:.5g}", f"{r.cycles}", f"{r.newton_iterations_max}", f"{r.counters['nsubsteps']}")
        except (NearContactError, SolverError) as exc:
            row = (f"{type(exc).__name__}: {str(exc)[:110]}", "-", "-", "-", "-")
        print(f"| {label}{'' if in_box else ' (outside the box)'} | " + " | ".join(row)
              + f" | {time.perf_counter() - t0:.1f} | {time.process_time() - c0:.1f} |", flush=True)


def box_table(max_beats, cases=None, log=None):
    """Each box-corner case (``flex_reference.box_corner_cases``: the CLI's
    resolution, as ``flagenv velocity ... --fidelity fsi`` runs them) and its
    periodic-state solve under the beat budget
    ``max_beats`` (None: none): converged (U, beats, residual, |λ|), stopped
    at the budget (the last beat's U and residual) or the solver's error,
    with its wall time.  One progress line per beat goes to ``log``."""
    from flagenv.physics.errors import BeatBudgetError, NearContactError, SolverError

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "physics"))
    from flex_reference import box_corner_cases

    rows = []
    print("| case | outcome | U [λ/T] | beats | state residual | abs(λ) | wall [s] | CPU [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for label, p, Fm, opts, _known in (box_corner_cases() if cases is None else cases):
        t0, c0 = time.perf_counter(), time.process_time()
        f = FlexibleFSI(p, Fm, max_beats=max_beats, **opts)
        report = None if log is None else (lambda info, lab=label: print(f"{lab}: {info.line()}", file=log, flush=True))
        try:
            r = f.cycle(progress=report or False)
            out = "converged" + (f", {r.counters['fallback']}" if r.counters.get("fallback") else "")
        except BeatBudgetError as exc:
            r = exc.state["result"]
            out = f"stopped at the budget of {max_beats} beats"
        except (NearContactError, SolverError) as exc:  # (the message names the last completed beat)
            r, st = None, getattr(exc, "state", {})
            out = f"{type(exc).__name__}: {exc}"
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if r is not None:
            row = (out, f"{r.U:.6g}", f"{r.cycles}", f"{r.state_residual:.2g}", f"{r.leading_eigenvalue:.3f}")
        else:  # the last completed beat's U and residual, if one completed
            row = (out, f"{st['last_U']:.6g}" if "last_U" in st else "-", f"{st.get('beats', 0)} completed",
                   f"{st['last_state_residual']:.2g}" if "last_state_residual" in st else "-", "-")
        rows.append((label, *row, wall, cpu))
        print(f"| {label} | " + " | ".join(row) + f" | {wall:.0f} | {cpu:.0f} |", flush=True)
    return rows


def drag_table(n_per_wavelength=(32, 64, 128, 256)):
    """The extremes of the symmetric part of the discrete drag (M ⊗ I) G⁻¹
    (``fsi_drag``) at straight hairs of the box corner A* = 0.2, H* = 1/8,
    Nm = 8 (the CLI's hairs), and with the upper hair of the last pair laid
    round the flagellum's free end at 1/128 λ (``test_fsi_drag.folded``, half
    an element of the 64 per λ mesh), against the elements per wavelength."""
    from flagenv.physics.fsi_drag import drag_positivity
    from flagenv.physics.params import default_n_per_hair

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tests.physics.test_fsi_drag import folded

    print("| elements per λ | straight: λ_min [μ] | λ_max [μ] | folded at 1/128 λ: λ_min [μ] | its mode |")
    print("|---|---|---|---|---|")
    for n in n_per_wavelength:
        p = SwimmerParams(A=0.2, L=1.0, H=0.125, Nm=8, n_per_wavelength=n, n_per_hair=default_n_per_hair(0.125, 8))
        f = FlexibleFSI(p, 100.0)
        d0 = drag_positivity(f.problem, f.pos, 0.0)
        d1 = drag_positivity(f.problem, folded(f, n / 128)[0], 0.0)
        print(f"| {n} | {d0.lam_min:.3g} | {d0.lam_max:.3g} | {d1.lam_min:.3g} | {d1.where()} |", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--Fm", type=float, default=1.0)
    ap.add_argument("--H", type=float, default=0.125)
    ap.add_argument("--Nm", type=int, default=8)
    ap.add_argument("--A", type=float, default=0.1)
    ap.add_argument("--steps-per-cycle", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--no-cycle", action="store_true", help="skip the converged-cycle timing")
    ap.add_argument("--stability", action="store_true", help="print the stability table at the extremes instead "
                    "(then the box-corner cases at the CLI's resolution, under --max-beats)")
    ap.add_argument("--box-only", action="store_true", help="with --stability: only the box-corner cases")
    ap.add_argument("--max-beats", type=int, default=None,
                    help="with --stability: the box-corner cases' beat budget (default: flagenv velocity's; 0: none)")
    ap.add_argument("--drag", action="store_true", help="print the discrete drag's extreme eigenvalues against "
                    "the mesh instead (straight hairs, and a hair folded round the free end)")
    args = ap.parse_args(argv)
    if args.drag:
        drag_table()
        return None
    if args.stability:
        from flagenv.cli import DEFAULT_MAX_BEATS

        if not args.box_only:
            stability_table()
            print()
        budget = DEFAULT_MAX_BEATS if args.max_beats is None else args.max_beats
        box_table(budget or None, log=sys.stderr)
        return None

    p = SwimmerParams(A=args.A, L=1.0, H=args.H, Nm=args.Nm)
    S = args.steps_per_cycle
    bem = RigidBEM(p)
    states = [body_state(p, bem.topo, k / S) for k in range(S)]
    bem.solve_state(0.0, *states[0])  # warm-up
    t_rigid, t_rigid_min = median_time(lambda i: bem.solve_state(i / S, *states[i % S]), args.repeat)

    fsi = FlexibleFSI(p, args.Fm, steps_per_cycle=S)
    for _ in range(S):  # one cycle of spin-up
        fsi.step()
    its = []

    def one_step(i):
        its.append(fsi.step().newton_iterations)

    t_step, t_step_min = median_time(one_step, args.repeat)

    rows = [
        ("mesh nodes N", f"{bem.topo.n_nodes}"),
        ("hair dofs", f"{fsi.ndof}"),
        ("rigid phase solve, median [ms]", f"{1e3 * t_rigid:.2f} (min {1e3 * t_rigid_min:.2f})"),
        (f"FSI step Fm={args.Fm:g}, median [ms]", f"{1e3 * t_step:.2f} (min {1e3 * t_step_min:.2f})"),
        ("FSI step / rigid phase", f"{t_step / t_rigid:.2f}  (target <= 3)"),
        ("Newton iterations per step", f"{np.mean(its):.2f} mean, {max(its)} max"),
    ]
    if not args.no_cycle:
        fsi2 = FlexibleFSI(p, args.Fm, steps_per_cycle=S)
        t0 = time.perf_counter()
        res = fsi2.cycle()
        wall = time.perf_counter() - t0
        rows += [
            ("converged run: beats", f"{res.cycles} (converged={res.converged}, state residual "
                                     f"{res.state_residual:.2g}, leading eigenvalue {res.leading_eigenvalue:.3f})"),
            ("converged run: wall [s]", f"{wall:.2f}"),
            ("one beat cycle [s]", f"{wall / res.cycles:.2f}  (target <= 2)"),
            ("U [lambda/T]", f"{res.U:.6g}"),
        ]
    w = max(len(r[0]) for r in rows)
    print(f"bench_fsi: A={p.A} L={p.L} H={p.H} Nm={p.Nm} n_per_wavelength={p.n_per_wavelength} "
          f"n_per_hair={p.n_per_hair} steps_per_cycle={S}")
    for k, v in rows:
        print(f"  {k:<{w}}  {v}")


if __name__ == "__main__":
    main()
