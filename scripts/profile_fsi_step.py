"""Where one FSI step's time goes, beside a fresh rigid phase.

    python scripts/profile_fsi_step.py                  # both scenes, Fm = 1, two beats each
    python scripts/profile_fsi_step.py --Fm 0.1 10 --beats 3
    python scripts/profile_fsi_step.py --markdown       # the table as Markdown
    python scripts/profile_fsi_step.py --against 5be18ff  # beside another commit's, in alternation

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

``--against REV`` profiles commit REV's solver beside this tree's: one
worker process per tree, blocks of steps timed in alternation (the order
swapped every round), so that both see the same machine.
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

if "--worker" not in sys.argv:  # a worker imports the tree on its PYTHONPATH (``--against``)
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from _workers import ask_line  # noqa: E402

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


RIGID_LU = "LU (rigid phase)"
NOW = time.perf_counter  # the clock of every timer (``--clock``)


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
            t0 = NOW()
            clock._stack.append(0.0)
            try:
                out = fn(*a, **k)
            finally:
                dt = NOW() - t0
                inner = clock._stack.pop()
                clock.acc[name] += dt - inner
                clock.calls[name] += 1
                if clock._stack:
                    clock._stack[-1] += dt
            return out if result is None else result(out)

        return wrapper


def instrument(clock: Clock):
    """Install the timers on the solver's classes (whatever of them this
    tree has: the script also profiles older trees).  Returns a function
    that takes them off again."""
    import flagenv.physics.fsi_newton as fn
    import flagenv.physics.fsi_problem as fp
    import flagenv.physics.fsi_integrator as fi
    from flagenv.physics import bem, contact

    undo = []

    def setattr_kept(owner, name, value):
        undo.append((owner, name, owner.__dict__[name] if isinstance(owner, type) else getattr(owner, name)))
        setattr(owner, name, value)

    def patch(owner, name, part, result=None):
        f = owner.__dict__.get(name)
        if f is None:
            return
        raw = f.__func__ if isinstance(f, staticmethod) else f
        w = clock.timed(part, raw, result)
        setattr_kept(owner, name, staticmethod(w) if isinstance(f, staticmethod) else w)

    G_, GEO, NM = PARTS[0][1], PARTS[1][1], PARTS[2][1]
    LU_N, LU_G = PARTS[3][1], PARTS[4][1]
    SOLVE, LOGIC = PARTS[5][1], PARTS[6][1]
    BEAM, CONTACT, BOOK = PARTS[7][1], PARTS[8][1], PARTS[9][1]

    patch(bem.RigidBEM, "single_layer", G_)
    if hasattr(bem, "lu_factorise"):  # the rigid phase's LU
        setattr_kept(bem, "lu_factorise", clock.timed(RIGID_LU, bem.lu_factorise))
    # the LU of the Newton matrix is given away (overwrite=True); G's is not
    patch(fn.DenseLU, "factorize", lambda a, k: LU_N if k.get("overwrite") else LU_G)
    patch(fn._LUFactors, "solve", SOLVE)
    for name in ("fluid", "chain_load", "modes", "mkron"):
        patch(fp.FSIProblem, name, GEO)
    if hasattr(fp, "MassOperator"):
        setattr_kept(fp, "MassOperator", clock.timed(GEO, fp.MassOperator))
    patch(fp.StepSystem, "__init__", GEO)

    def wrap_solve(solve):
        return clock.timed(SOLVE, solve)

    patch(fp.FSIProblem, "newton_matrix", NM, result=wrap_solve)

    def wrap_beam(out):
        F_, kt = out
        return F_, (clock.timed(BEAM, kt) if callable(kt) else kt)

    patch(fp.FSIProblem, "beam", BEAM, result=wrap_beam)

    def wrap_beam_iterate(out):  # (pos, F_int, the tangent's assembler)
        pos, F_, kt = out
        return pos, F_, clock.timed(BEAM, kt)

    patch(fp.FSIProblem, "beam_iterate", BEAM, result=wrap_beam_iterate)
    for name in ("evaluate", "merit", "update_size", "velocity", "load_scale"):
        patch(fp.StepSystem, name, LOGIC)
    for name in ("solve", "_start", "line_search", "converged", "chord_policy", "_tangent", "_check_update"):
        patch(fn.NewtonSolver, name, LOGIC)
    for name in ("add_forces", "tangent_terms", "safe_step", "first_contact", "gap_at_least", "min_distance", "near"):
        patch(contact.ContactModel, name, CONTACT)
    patch(fp.FSIProblem, "find_crossing", CONTACT)
    patch(fi.FSIStepper, "admissible_prediction", CONTACT)
    patch(fp.StepSystem, "contact_step", CONTACT)

    def restore():
        for owner, name, value in reversed(undo):
            setattr(owner, name, value)

    return restore


class Session:
    """One scene's solver after a beat of spin-up, its untimed twin and the
    rigid phases of its mesh; ``block(n)`` times n more steps."""

    def __init__(self, p, Fm, S=None):
        self.fsi = FlexibleFSI(p, Fm) if S is None else FlexibleFSI(p, Fm, S)
        self.S = S = self.fsi.steps_per_cycle
        self.bem = RigidBEM(p)
        self.states = [body_state(p, self.bem.topo, k / S) for k in range(S)]
        self.bem.solve_state(0.0, *self.states[0])  # compile / warm up
        self.fsi.advance(1.0)  # a beat of spin-up
        self.twin = FlexibleFSI(p, Fm, S)  # untimed steps, in alternation
        self.twin.set_state(self.fsi.get_state())
        self.k = 0

    def block(self, n):
        """Per-step part times [s] (list of dicts), step walls [s], untimed
        step walls [s], rigid phases [s], and the work counters' increments
        (Newton solves, Newton-matrix LUs, all LUs, steps)."""
        clock, fsi, S = CLOCK, self.fsi, self.S
        rows, walls, plain, rigid, rigid_rows = [], [], [], [], []
        n0, j0, l0, s0 = fsi.nnewton, fsi.njacobian, fsi.nlu, fsi.nsteps
        for _ in range(n):
            clock.reset()
            clock.on = True
            t0 = NOW()
            fsi.step()
            w = NOW() - t0
            clock.on = False
            rows.append(dict(clock.acc))
            walls.append(w)
            t0 = NOW()
            self.twin.step()
            plain.append(NOW() - t0)
            clock.reset()
            clock.on = True
            t0 = NOW()
            self.bem.solve_state(self.k / S, *self.states[self.k % S])
            rigid.append(NOW() - t0)
            clock.on = False
            rigid_rows.append(dict(clock.acc))
            self.k += 1
        counts = {"solves": fsi.nnewton - n0, "newton_lu": fsi.njacobian - j0, "lu": fsi.nlu - l0,
                  "steps": fsi.nsteps - s0}
        return {"rows": rows, "walls": walls, "plain": plain, "rigid": rigid, "rigid_rows": rigid_rows, "counts": counts}


def merge(blocks):
    out = {"rows": [], "walls": [], "plain": [], "rigid": [], "rigid_rows": [], "counts": defaultdict(int)}
    for b in blocks:
        for k in ("rows", "walls", "plain", "rigid", "rigid_rows"):
            out[k] += b[k]
        for k, v in b["counts"].items():
            out["counts"][k] += v
    return out


def summary(rec):
    """(the parts' medians [s] in PARTS' order, the step as the sum of its
    parts' medians [s], the rigid phase as the sum of its parts' medians
    (G, LU, the rest) [s], their ratio, the median step wall [s], the median
    untimed step wall [s], the median rigid phase wall [s], solves/step,
    Newton LUs/step, LUs of G/step).  A sum of medians is the robust
    measure on a loaded machine: a step that the scheduler preempts has
    its wall stretched by the time slices of other processes, which lands
    in one part, whose median it does not move."""
    med = statistics.median
    rows, walls = rec["rows"], rec["walls"]
    sums = [sum(r.values()) for r in rows]
    parts = []
    for _, part in PARTS:
        if part == PARTS[-1][1]:  # bookkeeping: the step's wall less the timed parts
            vals = [w - s + r.get(part, 0.0) for w, s, r in zip(walls, sums, rows)]
        else:
            vals = [r.get(part, 0.0) for r in rows]
        parts.append(med(vals))
    rr = rec["rigid_rows"]
    g = med(r.get(PARTS[0][1], 0.0) for r in rr)
    lu = med(r.get(RIGID_LU, 0.0) for r in rr)
    rest = med(w - sum(r.values()) for w, r in zip(rec["rigid"], rr))
    step, rigid = sum(parts), g + lu + rest
    c, ns = rec["counts"], rec["counts"]["steps"]
    return {"parts": parts, "step": step, "rigid": rigid, "rigid_parts": (g, lu, rest), "ratio": step / rigid,
            "wall": med(walls), "plain": med(rec["plain"]), "rigid_wall": med(rec["rigid"]),
            "solves": c["solves"] / ns, "newton_lu": c["newton_lu"] / ns, "lu_G": (c["lu"] - c["newton_lu"]) / ns}


def table(name, Fm, recs, markdown):
    """The profile of each tree in ``recs`` ({label: merged record}), side by side."""
    labels = list(recs)
    sm = {k: summary(v) for k, v in recs.items()}
    nsteps = len(next(iter(recs.values()))["walls"])
    out = []
    if markdown:
        out.append(f"\n**{name}, Fm = {Fm:g}** ({nsteps} steps per tree)\n")
        out.append("| | part | " + " | ".join(f"{lab} [ms] | {lab} [% of step]" for lab in labels) + " |")
        out.append("|---|---|" + "---|---|" * len(labels))
    else:
        out.append(f"\n{name}, Fm = {Fm:g}: {nsteps} steps per tree; ms and % of the step: " + ", ".join(labels))

    def row(group, label, cells):
        if markdown:
            out.append(f"| {group} | {label} | " + " | ".join(f"{a} | {b}" for a, b in cells) + " |")
        else:
            out.append(f"  {group:18s} {label:56s} " + "  ".join(f"{a:>7s} ms {b:>5s} %" for a, b in cells))

    for i, (group, part) in enumerate(PARTS):
        label = part
        extra = {"linear solves": "solves", "LU of the Newton matrix": "newton_lu", "LU of G": "lu_G"}.get(part)
        if extra:
            label += " (" + ", ".join(f"{sm[k][extra]:.2f}" for k in labels) + " per step)"
        row(group, label, [(f"{1e3 * sm[k]['parts'][i]:.2f}", f"{100 * sm[k]['parts'][i] / sm[k]['step']:.0f}")
                           for k in labels])
    row("**step**", "one FSI step: the sum of the parts", [(f"**{1e3 * sm[k]['step']:.2f}**", "100") for k in labels])
    row("rigid phase", "a fresh rigid phase: G + LU + the rest (" + ", ".join(
        "/".join(f"{1e3 * x:.2f}" for x in sm[k]["rigid_parts"]) for k in labels) + " ms)",
        [(f"{1e3 * sm[k]['rigid']:.2f}", f"{100 * sm[k]['rigid'] / sm[k]['step']:.0f}") for k in labels])
    row("**ratio**", "FSI step / fresh rigid phase", [(f"**{sm[k]['ratio']:.2f}×**", "") for k in labels])
    row("walls", "median walls: step timed, untimed, rigid phase (" + ", ".join(
        "/".join(f"{1e3 * sm[k][x]:.2f}" for x in ("wall", "plain", "rigid_wall")) for k in labels) + " ms)",
        [("", "") for k in labels])
    print("\n".join(out), flush=True)


CLOCK = Clock()


def worker():
    """Answer ``init SCENE Fm S`` and ``block n`` on stdin (one JSON line
    each): the timing worker of ``--against``, in the tree on PYTHONPATH."""
    import json

    instrument(CLOCK)
    sess = None
    for line in sys.stdin:
        cmd = line.split()
        if cmd[0] == "init":
            sess = Session(ENV if cmd[1] == "env" else REF, float(cmd[2]), int(cmd[3]) if cmd[3] != "-" else None)
            print(json.dumps({"ok": True}), flush=True)
        elif cmd[0] == "block":
            print(json.dumps(sess.block(int(cmd[1]))), flush=True)


def against(rev, scenes, Fms, beats, block, markdown, clock):
    """This tree's profile beside commit ``rev``'s: one worker process per
    tree (``rev`` unpacked by ``git archive`` into a temporary folder),
    blocks of ``block`` steps in alternation, the order swapped every
    round."""
    import json
    import subprocess
    import tempfile
    from pathlib import Path

    here = Path(__file__).resolve().parents[1]
    tmp = Path(tempfile.mkdtemp(prefix="profile_fsi_"))
    arch = subprocess.run(["git", "-C", str(here), "archive", rev, "flagenv"], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=arch, check=True)
    trees = {rev: tmp, "this tree": here}
    procs = {}
    try:
        for label, tree in trees.items():
            env = dict(os.environ, PYTHONPATH=str(tree))
            procs[label] = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker", "--clock", clock], env=env,
                                            text=True, stdin=subprocess.PIPE, stdout=subprocess.PIPE)

        def ask(label, msg):
            return json.loads(ask_line(procs, label, msg))

        for name, key in scenes:
            for Fm in Fms:
                for label in trees:
                    ask(label, f"init {key} {Fm} -")
                S = FlexibleFSI.__init__.__defaults__[0]
                rounds = max(1, beats * S // block)
                got = {label: [] for label in trees}
                for r in range(rounds):
                    for label in (list(trees) if r % 2 == 0 else list(trees)[::-1]):
                        got[label].append(ask(label, f"block {block}"))
                table(name, Fm, {label: merge(b) for label, b in got.items()}, markdown)
    finally:
        for pr in procs.values():
            pr.kill()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--Fm", type=float, nargs="+", default=[1.0])
    ap.add_argument("--beats", type=int, default=2, help="beats timed (per tree) after the spin-up beat")
    ap.add_argument("--scene", choices=("env", "ref", "both"), default="both")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--against", metavar="REV", default=None,
                    help="profile this tree and commit REV's in alternation (blocks of --block steps)")
    ap.add_argument("--block", type=int, default=8, help="--against: steps per block")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="wall: time.perf_counter; cpu: the thread's CPU time (time.thread_time, ~0.4 µs a read), "
                         "which leaves out the time slices of other processes on a shared machine")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    global NOW
    NOW = time.thread_time if args.clock == "cpu" else time.perf_counter
    if args.worker:
        worker()
        return
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    print(f"profile_fsi_step: one BLAS and numba thread; {args.clock} clock; load average {load:.2f}")
    scenes = [(name, "env" if p is ENV else "ref") for name, p in SCENES.items()
              if args.scene == "both" or (p is ENV) == (args.scene == "env")]
    if args.against:
        against(args.against, scenes, args.Fm, args.beats, args.block, args.markdown, args.clock)
        return
    instrument(CLOCK)
    for name, key in scenes:
        for Fm in args.Fm:
            sess = Session(ENV if key == "env" else REF, Fm)
            table(name, Fm, {"this tree": merge([sess.block(args.beats * sess.S)])}, args.markdown)


if __name__ == "__main__":
    main()
