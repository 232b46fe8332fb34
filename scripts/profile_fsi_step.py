"""Where one FSI step's time goes, beside a fresh rigid phase.

    python scripts/profile_fsi_step.py                  # both scenes, Fm = 1, two beats each
    python scripts/profile_fsi_step.py --Fm 0.1 10 --beats 3
    python scripts/profile_fsi_step.py --markdown       # the table as Markdown

For the environments' swimmer (A* = 0.05, L* = 1, H* = 1/8, Nm = 16) and the
reference scene (A* = 0.1, L* = 1, H* = 1/8, Nm = 8), default mesh and steps
per beat, after one beat of spin-up from straight hairs: every FSI step
(``FlexibleFSI.step``) is timed and broken into the parts below, and after
each step one fresh rigid phase on the same mesh (``RigidBEM.solve_state``:
assembly, LU and solve, no factors reused) is timed, so that both see the
same machine.  Printed per part: the median over steps [ms] and its share
of the median step; the median step and the median rigid phase, and their
ratio (the median of the per-step ratios).

The parts (exclusive times: a part's time excludes the parts it calls):

* assembly: the single-layer matrix G (``single_layer``); the fluid
  geometry of the step (rigid modes R, mass operator M, the chains' load
  blocks L); the condensed Newton matrix formed from them and the beams'
  tangent (``newton_matrix``, less its factorisation);
* factorisations: the LU of the Newton matrix, the LU of G (a slow start);
* Newton iterations: the linear solves with the factors (count per step),
  the residual evaluations, the line search and the convergence logic;
* beam work: the beams' internal forces and tangent;
* contact: the barrier's forces and tangent, the collision tests of the
  line search and the predictor, the crossing check;
* bookkeeping: everything else (predictor, velocity operator, state copies,
  power, history, BLAS thread limits): the step's wall less the parts.

The timers are wrappers that this script installs on the solver's
functions for the timed steps only, so the solver itself carries no
instrumentation; their own cost (about a microsecond per wrapped call) is
inside the step's total, which is printed beside the median of untimed
steps taken in alternation.  One BLAS thread and one numba thread.
"""
from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import functools
import statistics
import sys
import time
from collections import defaultdict

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from flagenv.physics import SwimmerParams  # noqa: E402
from flagenv.physics.bem import RigidBEM  # noqa: E402
from flagenv.physics.fsi import FlexibleFSI  # noqa: E402
from flagenv.physics.geometry import body_state  # noqa: E402

ENV = SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=16)
REF = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8)
SCENES = {"env swimmer (A*=0.05, Nm=16)": ENV, "reference scene (A*=0.1, Nm=8)": REF}

# (group, part) in the order printed
PARTS = [
    ("assembly", "G (single layer)"),
    ("assembly", "fluid geometry (R, M, L)"),
    ("assembly", "Newton matrix (formed)"),
    ("factorisations", "LU of the Newton matrix"),
    ("factorisations", "LU of G"),
    ("Newton iterations", "linear solves"),
    ("Newton iterations", "residual, line search, logic"),
    ("beam work", "internal forces, tangent"),
    ("contact", "barrier, collision tests, crossing"),
    ("bookkeeping", "predictor, velocity, state, power"),
]


class Clock:
    """Exclusive wall time per part, from wrappers that are live only while
    ``on`` (each wrapped call subtracts the time of the wrapped calls it
    makes)."""

    def __init__(self):
        self.on = False
        self.acc = defaultdict(float)
        self.calls = defaultdict(int)
        self._stack = []

    def reset(self):
        self.acc.clear()
        self.calls.clear()

    def timed(self, part, fn, result=None):
        """fn wrapped to time into ``part``; ``result(out)`` may wrap what
        fn returns (a closure the solver calls later)."""
        clock = self

        @functools.wraps(fn)
        def wrapper(*a, **k):
            if not clock.on:
                return fn(*a, **k)
            name = part(a, k) if callable(part) else part
            t0 = time.perf_counter()
            clock._stack.append(0.0)
            try:
                out = fn(*a, **k)
            finally:
                dt = time.perf_counter() - t0
                inner = clock._stack.pop()
                clock.acc[name] += dt - inner
                clock.calls[name] += 1
                if clock._stack:
                    clock._stack[-1] += dt
            return out if result is None else result(out)

        return wrapper


def instrument(clock: Clock):
    """Install the timers on the solver's classes (whatever of them this
    tree has: the script also profiles older trees)."""
    import flagenv.physics.fsi_newton as fn
    import flagenv.physics.fsi_problem as fp
    import flagenv.physics.fsi_integrator as fi
    from flagenv.physics import bem, contact

    def patch(owner, name, part, result=None, static=False):
        f = owner.__dict__.get(name)
        if f is None:
            return
        raw = f.__func__ if isinstance(f, staticmethod) else f
        w = clock.timed(part, raw, result)
        setattr(owner, name, staticmethod(w) if isinstance(f, staticmethod) else w)

    G_, GEO, NM = PARTS[0][1], PARTS[1][1], PARTS[2][1]
    LU_N, LU_G = PARTS[3][1], PARTS[4][1]
    SOLVE, LOGIC = PARTS[5][1], PARTS[6][1]
    BEAM, CONTACT, BOOK = PARTS[7][1], PARTS[8][1], PARTS[9][1]

    patch(bem.RigidBEM, "single_layer", G_)
    # the LU of the Newton matrix is given away (overwrite=True); G's is not
    patch(fn.DenseLU, "factorize", lambda a, k: LU_N if k.get("overwrite") else LU_G)
    patch(fn._LUFactors, "solve", SOLVE)
    for name in ("fluid", "chain_load", "modes", "mkron"):
        patch(fp.FSIProblem, name, GEO)
    if hasattr(fp, "MassOperator"):
        fp.MassOperator = clock.timed(GEO, fp.MassOperator)
    patch(fp.StepSystem, "__init__", GEO)

    def wrap_solve(solve):
        return clock.timed(SOLVE, solve)

    patch(fp.FSIProblem, "newton_matrix", NM, result=wrap_solve)

    def wrap_beam(out):
        F_, kt = out
        return F_, (clock.timed(BEAM, kt) if callable(kt) else kt)

    patch(fp.FSIProblem, "beam", BEAM, result=wrap_beam)
    for name in ("evaluate", "merit", "update_size", "velocity", "load_scale"):
        patch(fp.StepSystem, name, LOGIC)
    for name in ("solve", "_start", "line_search", "converged", "chord_policy", "_tangent", "_check_update"):
        patch(fn.NewtonSolver, name, LOGIC)
    for name in ("add_forces", "tangent_terms", "safe_step", "first_contact", "gap_at_least", "min_distance", "near"):
        patch(contact.ContactModel, name, CONTACT)
    patch(fp.FSIProblem, "find_crossing", CONTACT)
    patch(fi.FSIStepper, "admissible_prediction", CONTACT)
    patch(fp.StepSystem, "contact_step", CONTACT)


def profile(p, Fm, beats, S=None):
    """Per-step part times [s] (list of dicts), step walls [s], untimed
    step walls [s], rigid phases [s], Newton solves and LUs per step."""
    clock = CLOCK
    fsi = FlexibleFSI(p, Fm) if S is None else FlexibleFSI(p, Fm, S)
    S = fsi.steps_per_cycle
    bem = RigidBEM(p)
    states = [body_state(p, bem.topo, k / S) for k in range(S)]
    bem.solve_state(0.0, *states[0])  # compile / warm up
    fsi.advance(1.0)  # a beat of spin-up
    twin = FlexibleFSI(p, Fm, S)  # untimed steps, in alternation
    twin.set_state(fsi.get_state())
    rows, walls, plain, rigid = [], [], [], []
    n0, j0, l0, s0 = fsi.nnewton, fsi.njacobian, fsi.nlu, fsi.nsteps
    for k in range(beats * S):
        clock.reset()
        clock.on = True
        t0 = time.perf_counter()
        fsi.step()
        w = time.perf_counter() - t0
        clock.on = False
        rows.append(dict(clock.acc))
        walls.append(w)
        t0 = time.perf_counter()
        twin.step()
        plain.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        bem.solve_state(k / S, *states[k % S])
        rigid.append(time.perf_counter() - t0)
    ns = fsi.nsteps - s0
    counts = {"solves": (fsi.nnewton - n0) / ns, "newton_lu": (fsi.njacobian - j0) / ns,
              "lu": (fsi.nlu - l0) / ns}
    return rows, walls, plain, rigid, counts


def table(name, Fm, rows, walls, plain, rigid, counts, markdown):
    med = statistics.median
    wall, rig = med(walls), med(rigid)
    out = []
    if markdown:
        out.append(f"\n**{name}, Fm = {Fm:g}** ({len(walls)} steps)\n")
        out.append("| part | | ms | % of step |")
        out.append("|---|---|---|---|")
    else:
        out.append(f"\n{name}, Fm = {Fm:g}: {len(walls)} steps")
    parts_sum = [sum(r.values()) for r in rows]
    for group, part in PARTS:
        if part == PARTS[-1][1]:
            vals = [w - s + r.get(part, 0.0) for w, s, r in zip(walls, parts_sum, rows)]
        else:
            vals = [r.get(part, 0.0) for r in rows]
        m = med(vals)
        label = part + (f" ({counts['solves']:.2f} per step)" if part == "linear solves" else "")
        label += f" ({counts['newton_lu']:.2f} per step)" if part == "LU of the Newton matrix" else ""
        label += f" ({counts['lu'] - counts['newton_lu']:.2f} per step)" if part == "LU of G" else ""
        if markdown:
            out.append(f"| {group} | {label} | {1e3 * m:.2f} | {100 * m / wall:.0f} |")
        else:
            out.append(f"  {group:18s} {label:48s} {1e3 * m:7.2f} ms {100 * m / wall:5.1f} %")
    ratio = med(w / r for w, r in zip(plain, rigid))
    lines = [("one FSI step (timed)", wall), ("one FSI step (untimed, in alternation)", med(plain)),
             ("a fresh rigid phase (RigidBEM.solve_state)", rig)]
    for label, v in lines:
        if markdown:
            out.append(f"| total | {label} | {1e3 * v:.2f} | {100 * v / wall:.0f} |")
        else:
            out.append(f"  {'total':18s} {label:48s} {1e3 * v:7.2f} ms")
    if markdown:
        out.append(f"| ratio | untimed step / rigid phase (median of pairs) | {ratio:.2f}× | |")
    else:
        out.append(f"  untimed step / rigid phase (median of pairs): {ratio:.2f}x")
    print("\n".join(out), flush=True)


CLOCK = Clock()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--Fm", type=float, nargs="+", default=[1.0])
    ap.add_argument("--beats", type=int, default=2, help="beats timed after the spin-up beat")
    ap.add_argument("--scene", choices=("env", "ref", "both"), default="both")
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args(argv)
    instrument(CLOCK)
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    print(f"profile_fsi_step: one BLAS and numba thread; load average {load:.2f}")
    for name, p in SCENES.items():
        if args.scene != "both" and (p is ENV) != (args.scene == "env"):
            continue
        for Fm in args.Fm:
            table(name, Fm, *profile(p, Fm, args.beats), args.markdown)


if __name__ == "__main__":
    main()
