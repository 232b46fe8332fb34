"""Benchmark of the FSI's speed and time accuracy (issue 10, section 5).

    python scripts/bench_fsi_speed.py              # everything (several minutes on one core)
    python scripts/bench_fsi_speed.py --quick      # fewer repeats, Δt table at Fm = 1 only
    python scripts/bench_fsi_speed.py --no-conv    # timings only
    python scripts/bench_fsi_speed.py --geometry   # Δt error: predicted vs implicit fluid geometry
    python scripts/bench_fsi_speed.py --chord-ab   # the Newton chord policy against the previous one
    python scripts/bench_fsi_speed.py --against REV  # this tree's FSI against commit REV's, interleaved:
        # step / rigid phase (both scenes), beats/s (env swimmer), fsi in the loop (Reach, stiffness) steps/s;
        # --parts steps,beats,reach picks rows, --clock cpu times CPU time (a shared machine)

Three tables, each measured in this one process on one BLAS thread, so the
ratios compare like with like on a loaded machine (read ratios, not
absolute times):

1. Step cost.  For the reference scene (A* = 0.1, L* = 1, H* = 1/8, Nm = 8)
   and the environments' swimmer (A* = 0.05, L* = 1, H* = 1/8, Nm = 16), both
   at the default mesh: the median time of one rigid phase
   (``RigidBEM.solve_state``: G assembly, saddle-point LU, solve) against
   one FSI step (``FlexibleFSI.step``, after a beat of spin-up), taken in
   interleaved blocks (rigid block, FSI block, rigid block, ...) so that
   both see the same load; the ratio is the median over blocks of the
   block ratios.  Target: FSI step ≤ 3× the rigid phase.
2. Beats per second of the environments' swimmer at the default steps per
   beat and at 32, Fm = 0.1 and 10, ``fsi.advance(1.0)`` from the settled
   periodic state (``--quick``: after two beats from straight hairs; median
   over beats), with a rigid-phase time taken just
   after (how fast the machine is now).  Target ≥ 2.
3. Δt convergence: the cycle-averaged U of the periodic gait (the fixed
   point of the beat map, ``cycle()``) at 16, 32, 64, 128 steps per beat
   against 256, for the scheme before issue 10 §5 (``euler-absolute``:
   backward Euler on absolute positions), backward Euler on the root-frame
   shape (``euler``) and BDF2 (``bdf2``, the default), with the observed
   order log2(e_S / e_2S).  Each periodic solve starts from the settled
   state at 64 steps (the fixed point is that of each S's own map), so the
   table costs a few beats per row.  Then the transient: from the settled
   gait at Fm = 0.1, switch to Fm = 10 and march two beats; the per-beat
   mean U (trapezoidal rule over the beat, including the value at its
   start) against 256 steps.
"""
from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import statistics
import sys
import time

import numpy as np
from _workers import ask_line

from flagenv.physics import SwimmerParams
from flagenv.physics.bem import RigidBEM
from flagenv.physics.fsi import FlexibleFSI
from flagenv.physics.geometry import body_state

REF = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8)
ENV = SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=16)
DEFAULT_S = FlexibleFSI.__init__.__defaults__[0]  # the default steps per beat
SCHEMES = ("euler-absolute", "euler", "bdf2")


def step_cost(p, Fm, S, blocks, per_block):
    """(rigid phase median [s], FSI step median [s], median block ratio,
    Newton iterations per step, Newton-matrix LUs per step)."""
    bem = RigidBEM(p)
    states = [body_state(p, bem.topo, k / S) for k in range(S)]
    bem.solve_state(0.0, *states[0])  # warm-up (numba)
    fsi = FlexibleFSI(p, Fm, steps_per_cycle=S)
    fsi.advance(1.0)  # one beat of spin-up
    n0, j0, s0 = fsi.nnewton, fsi.njacobian, fsi.nsteps
    tr, tf, ratios = [], [], []
    k = 0
    for _ in range(blocks):
        a = []
        for _ in range(per_block):
            t0 = time.perf_counter()
            bem.solve_state(k / S, *states[k % S])
            a.append(time.perf_counter() - t0)
            k += 1
        b = []
        for _ in range(per_block):
            t0 = time.perf_counter()
            fsi.step()
            b.append(time.perf_counter() - t0)
        tr += a
        tf += b
        ratios.append(statistics.median(b) / statistics.median(a))
    ns = fsi.nsteps - s0
    return (statistics.median(tr), statistics.median(tf), statistics.median(ratios),
            (fsi.nnewton - n0) / ns, (fsi.njacobian - j0) / ns)


def beats_per_second(p, Fm, S, beats, settle=True):
    """Median beats per second of ``advance(1.0)`` after settling (the
    periodic solve) or, with ``settle=False``, after two beats of spin-up
    from straight hairs; also the beats and wall time [s] of that start."""
    fsi = FlexibleFSI(p, Fm, steps_per_cycle=S)
    t0 = time.perf_counter()
    if settle:
        res = fsi.cycle()
        fsi.set_state(res.state)
        nb = res.cycles
    else:
        fsi.advance(2.0)
        nb = 2
    t_settle = time.perf_counter() - t0
    ts = []
    for _ in range(beats):
        t0 = time.perf_counter()
        fsi.advance(1.0)
        ts.append(time.perf_counter() - t0)
    return 1.0 / statistics.median(ts), nb, t_settle


def orders(errs):
    return [float(np.log2(a / b)) if a > 0 and b > 0 else float("nan") for a, b in zip(errs[:-1], errs[1:])]


def dt_table_periodic(p, Fm, Ss, S_ref=256, schemes=SCHEMES):
    seed = FlexibleFSI(p, Fm, steps_per_cycle=64).cycle().state
    print(f"\nΔt convergence, periodic gait: {p}, Fm={Fm:g}; cycle-averaged U [λ/T], error against "
          f"{S_ref} steps per beat, observed order", flush=True)
    print("| scheme | " + " | ".join(f"S={S}" for S in Ss) + f" | U(S={S_ref}) | orders |")
    print("|---|" + "---|" * len(Ss) + "---|---|")
    out = {}
    for sch in schemes:
        U = {}
        t0 = time.perf_counter()
        conv = {}
        for S in list(Ss) + [S_ref]:
            r = FlexibleFSI(p, Fm, steps_per_cycle=S, integrator=sch, strict=False, max_cycles=60).cycle(state=seed)
            U[S], conv[S] = r.U, r.converged
        e = [abs(U[S] - U[S_ref]) for S in Ss]
        out[sch] = (U, e)
        # * : the periodic solve did not reach state_tol in 60 beats (U of the last beat)
        print(f"| {sch} | " + " | ".join(f"{x:.2e}{'' if conv[S] else '*'}" for x, S in zip(e, Ss))
              + f" | {U[S_ref]:.7f}{'' if conv[S_ref] else '*'} | "
              + ", ".join(f"{o:.2f}" for o in orders(e)) + f" | ({time.perf_counter() - t0:.0f} s)", flush=True)
    return out


def dt_table_geometry(p, Fm, Ss, S_ref=256):
    """Which part of the Δt error is the predicted fluid geometry: the
    periodic gait's U with G built once per step at the predictor (the
    default) and with the fully implicit geometry (``fluid_geometry=
    "implicit"``: G rebuilt until the configuration settles), both BDF2,
    against the predictor at S_ref steps per beat.  If the predictor's
    geometry error dominated, the implicit column would be much smaller."""
    seed = FlexibleFSI(p, Fm, steps_per_cycle=64).cycle().state
    ref = FlexibleFSI(p, Fm, steps_per_cycle=S_ref).cycle(state=seed).U
    print(f"\nΔt error and the fluid geometry: periodic gait, {p}, Fm={Fm:g}, BDF2; |U − U(predictor, S={S_ref})| [λ/T]",
          flush=True)
    print("| fluid geometry | " + " | ".join(f"S={S}" for S in Ss) + " | orders |")
    print("|---|" + "---|" * len(Ss) + "---|")
    for geo in ("predictor", "implicit"):
        t0 = time.perf_counter()
        e = [abs(FlexibleFSI(p, Fm, steps_per_cycle=S, fluid_geometry=geo).cycle(state=seed).U - ref) for S in Ss]
        print(f"| {geo} | " + " | ".join(f"{x:.2e}" for x in e) + " | " + ", ".join(f"{o:.2f}" for o in orders(e))
              + f" | ({time.perf_counter() - t0:.0f} s)", flush=True)


def dt_table_switch(p, Fm_a, Fm_b, Ss, S_ref=256, beats=2, schemes=SCHEMES):
    """Per-beat mean U after a switch Fm_a → Fm_b at t = 0 of the settled
    gait at Fm_a (each S from its own settled state)."""
    seed = FlexibleFSI(p, Fm_a, steps_per_cycle=64).cycle().state
    print(f"\nΔt convergence, transient: settled at Fm={Fm_a:g}, switched to Fm={Fm_b:g} at t = 0; "
          f"per-beat mean U (trapezoidal), error against {S_ref} steps per beat", flush=True)
    print("| scheme | beat | " + " | ".join(f"S={S}" for S in Ss) + f" | U(S={S_ref}) | orders |")
    print("|---|---|" + "---|" * len(Ss) + "---|---|")
    for sch in schemes:
        U = {}
        for S in list(Ss) + [S_ref]:
            f = FlexibleFSI(p, Fm_a, steps_per_cycle=S, integrator=sch, strict=False, max_cycles=60)
            r0 = f.cycle(state=seed)
            f.set_state(r0.state)
            f.set_Fm(Fm_b)
            u_prev = r0.U_t[-1]  # U at t = 0 (the end of the settled beat)
            ub = []
            for _ in range(beats):
                r = f.advance(1.0)
                u = np.concatenate([[u_prev], r.U_t])
                ub.append(float(np.sum(0.5 * (u[1:] + u[:-1]) * r.dt)))
                u_prev = r.U_t[-1]
            U[S] = ub
        for b in range(beats):
            e = [abs(U[S][b] - U[S_ref][b]) for S in Ss]
            print(f"| {sch} | {b + 1} | " + " | ".join(f"{x:.2e}" for x in e) + f" | {U[S_ref][b]:.7f} | "
                  + ", ".join(f"{o:.2f}" for o in orders(e)) + " |", flush=True)


CHORD_POLICIES = {"previous (refactorise after an update > 1e-3)": (1e-3, float("inf")),
                  "current": None}  # None: the module's constants


def chord_ab(reps: int = 4) -> None:
    """The wall per beat of the current Newton chord policy against the
    previous one (CHORD_MAX_UPDATE = 1e-3, no CHORD_MAX_MORE), both scenes,
    Fm = 0.1, 1, 10: one solver per policy from the same settled start,
    half-beats timed in alternation in this process (the policies are
    module constants, set before each block)."""
    import flagenv.physics.fsi_newton as F  # (the policy's constants live in the Newton solver's module)

    current = (F.CHORD_MAX_UPDATE, F.CHORD_MAX_MORE)
    print("\n| scene | Fm | previous policy [s/beat] | current / previous |")
    print("|---|---|---|---|")
    try:
        for name, p in (("reference A*=0.1 Nm=8", REF), ("env A*=0.05 Nm=16", ENV)):
            for Fm in (0.1, 1.0, 10.0):
                walls = {}
                solvers = {}
                for label, pol in CHORD_POLICIES.items():
                    F.CHORD_MAX_UPDATE, F.CHORD_MAX_MORE = pol or current
                    solvers[label] = FlexibleFSI(p, Fm, DEFAULT_S)
                    solvers[label].advance(3.0)
                for _ in range(reps):
                    for label, pol in CHORD_POLICIES.items():
                        F.CHORD_MAX_UPDATE, F.CHORD_MAX_MORE = pol or current
                        t0 = time.perf_counter()
                        solvers[label].advance(0.5)
                        walls.setdefault(label, []).append(2.0 * (time.perf_counter() - t0))
                old, new = (statistics.median(walls[k]) for k in CHORD_POLICIES)
                print(f"| {name} | {Fm:g} | {old:.3f} | {new / old:.2f} |", flush=True)
    finally:
        F.CHORD_MAX_UPDATE, F.CHORD_MAX_MORE = current


# One timing worker per source tree (``--against``): it imports flagenv from
# its own tree (PYTHONPATH) and answers commands on stdin, so the two trees'
# work can be timed in alternation on the same core.  Only public API, so an
# older tree runs it too.
_WORKER = r"""
import os, sys, time, statistics
for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[v] = "1"
from flagenv.physics import SwimmerParams
from flagenv.physics.fsi import FlexibleFSI
from flagenv.physics.bem import RigidBEM
from flagenv.physics.geometry import body_state
now = time.process_time if os.environ.get("BENCH_CLOCK") == "cpu" else time.perf_counter
SCENES = {"env": SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=16), "ref": SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8)}
fsi = env = None
k = 0
for line in sys.stdin:
    cmd = line.split()
    if cmd[0] == "init":  # init SCENE Fm S: a solver after one beat of spin-up, and the rigid phases of its mesh
        p, Fm, S = SCENES[cmd[1]], float(cmd[2]), int(cmd[3])
        bem = RigidBEM(p)
        states = [body_state(p, bem.topo, j / S) for j in range(S)]
        bem.solve_state(0.0, *states[0])
        fsi = FlexibleFSI(p, Fm, steps_per_cycle=S)
        fsi.advance(1.0)
        k = 0
        print("ok", flush=True)
    elif cmd[0] == "steps":  # steps n: n FSI steps, each followed by a fresh rigid phase
        n, ws, rs, n0 = int(cmd[1]), [], [], fsi.nnewton
        for _ in range(n):
            t0 = now()
            r = fsi.step()
            ws.append(now() - t0)
            t0 = now()
            bem.solve_state(k / S, *states[k % S])
            rs.append(now() - t0)
            k += 1
        print(statistics.median(ws), statistics.median(rs), sum(ws) / sum(rs), (fsi.nnewton - n0) / n, repr(r.U),
              flush=True)
    elif cmd[0] == "beat":  # beat: advance(1.0), then a rigid phase every 4th step's phase
        n0, t0 = fsi.nnewton, now()
        r = fsi.advance(1.0)
        w = now() - t0
        t1 = now()
        for j in range(0, S, 4):
            bem.solve_state(j / S, *states[j])
        tr = (now() - t1) / len(range(0, S, 4))
        print(w, tr, w / S / tr, (fsi.nnewton - n0) / S, repr(r.U), flush=True)
    elif cmd[0] == "reach_init":  # Reach, stiffness steering, fsi in the loop, from reset(seed=0)
        import gymnasium as gym
        import flagenv
        env = gym.make("flagenv/Reach-v0", action_mode="stiffness", fidelity="fsi", channel_length=1000.0)
        env.reset(seed=0)
        level, nlev, episode = 0, env.action_space.n, 0
        print("ok", nlev, flush=True)
    elif cmd[0] == "reach":  # reach n: n env steps at the next stiffness level (resets, untimed, on episode ends)
        n, ws = int(cmd[1]), []
        for _ in range(n):
            t0 = now()
            obs, rew, term, trunc, info = env.step(level)
            ws.append(now() - t0)
            if term or trunc:
                episode += 1
                env.reset(seed=episode)
        level = (level + 1) % nlev
        print(statistics.median(ws), 0.0, 0.0, 0.0, repr(float(obs[0])), flush=True)
"""


def against(rev: str, rounds: int = 5, S: int = DEFAULT_S, parts=("steps", "beats", "reach"),
            Fms=(0.1, 1.0, 10.0), step_block: int = 16, reach_steps: int = 4, clock: str = "wall") -> None:
    """This tree's FSI against commit ``rev``'s (a temporary git worktree),
    one worker process per tree, their work timed in alternation (the order
    swapped every round) so that both see the same machine.

    * "steps": one FSI step (``FlexibleFSI.step`` after a beat of spin-up)
      against a fresh rigid phase (``RigidBEM.solve_state``) on the same
      mesh, each step followed by one rigid phase, in blocks of
      ``step_block`` steps; the environments' swimmer and the reference
      scene, Fm = 1.  Per tree the median step, rigid phase and the median
      over blocks of the block's ratio (its steps' total time over its
      rigid phases').
    * "beats": beats per second of the environments' swimmer
      (``advance(1.0)``) at ``Fms``, with a rigid phase timed after each
      beat (how fast the machine was then).
    * "reach": fsi in the loop: Reach-v0, action_mode="stiffness",
      fidelity="fsi", one beat per step, ``reach_steps`` env steps per
      stiffness level, the levels in turn; steps per second (the median
      over blocks of each block's median step).

    The ratio column is this tree's over ``rev``'s (wall per beat or per
    step: the median of the paired rounds; for the step rows the step/rigid
    ratios).  The last column is the largest difference of the paired
    results (U [λ/T], or the env's first observation): the trees agree to
    the Newton tolerance unless the physics changed.

    ``clock="cpu"``: the workers time with their CPU time
    (``time.process_time``), which leaves out the time slices of other
    processes on a shared machine; "wall": ``time.perf_counter``."""
    import subprocess
    import tempfile
    from pathlib import Path

    here = Path(__file__).resolve().parents[1]
    tmp = Path(tempfile.mkdtemp(prefix="bench_against_"))
    wt = tmp / "tree"
    subprocess.run(["git", "-C", str(here), "worktree", "add", "--detach", "-q", str(wt), rev], check=True)
    trees = {rev: wt, "this tree": here}
    procs = {}
    med = statistics.median
    try:
        for label, tree in trees.items():
            # both trees read and write one settled-state cache (the FSI's numbers are the trees' to compare)
            env = dict(os.environ, PYTHONPATH=str(tree), BENCH_CLOCK=clock,
                       FLAGENV_FSI_CACHE=os.environ.get("FLAGENV_FSI_CACHE", str(tmp / "cache")))
            procs[label] = subprocess.Popen([sys.executable, "-c", _WORKER], cwd=str(tree), env=env, text=True,
                                            stdin=subprocess.PIPE, stdout=subprocess.PIPE)

        def ask(label, msg):
            return ask_line(procs, label, msg).split()

        def alternate(msg):
            rec = {label: [] for label in trees}
            for r in range(rounds):
                for label in (list(trees) if r % 2 == 0 else list(trees)[::-1]):
                    rec[label].append(tuple(float(x) for x in ask(label, msg)))
            return rec[rev], rec["this tree"]

        print(f"\none core per tree, timed in alternation ({rounds} rounds, {clock} clock); {rev} against this tree; "
              f"load average {os.getloadavg()[0]:.2f}")
        if "steps" in parts:
            print(f"\n| scene (Fm = 1, S = {S}) | step [ms] ({rev}, this) | rigid phase [ms] ({rev}, this) "
                  f"| step / rigid phase ({rev}) | step / rigid phase (this tree) | Newton solves/step | max abs ΔU [λ/T] |")
            print("|---|---|---|---|---|---|---|")
            for scene, name in (("env", "environments' swimmer (A*=0.05, Nm=16)"), ("ref", "reference scene (A*=0.1, Nm=8)")):
                for label in trees:
                    ask(label, f"init {scene} 1.0 {S}")
                old, new = alternate(f"steps {step_block}")
                dU = max(abs(a[4] - b[4]) for a, b in zip(old, new))
                print(f"| {name} | {1e3 * med(x[0] for x in old):.2f}, {1e3 * med(x[0] for x in new):.2f} "
                      f"| {1e3 * med(x[1] for x in old):.2f}, {1e3 * med(x[1] for x in new):.2f} "
                      f"| {med(x[2] for x in old):.2f} | {med(x[2] for x in new):.2f} "
                      f"| {med(x[3] for x in old):.2f}, {med(x[3] for x in new):.2f} | {dU:.1e} |", flush=True)
        if "beats" in parts:
            print(f"\nenvironments' swimmer, S={S} steps per beat, beats timed in alternation")
            print(f"| Fm | beats/s, {rev} | beats/s, this tree | this / {rev} (wall per beat, median of pairs) "
                  f"| step / rigid phase ({rev}, this) | Newton its/step ({rev}, this) | max abs ΔU [λ/T] |")
            print("|---|---|---|---|---|---|---|")
            for Fm in Fms:
                for label in trees:
                    ask(label, f"init env {Fm} {S}")
                old, new = alternate("beat")
                ratio = med(b[0] / a[0] for a, b in zip(old, new))
                dU = max(abs(a[4] - b[4]) for a, b in zip(old, new))
                print(f"| {Fm:g} | {1 / med(x[0] for x in old):.2f} | {1 / med(x[0] for x in new):.2f} "
                      f"| {ratio:.2f} | {med(x[2] for x in old):.2f}, {med(x[2] for x in new):.2f} "
                      f"| {med(x[3] for x in old):.2f}, {med(x[3] for x in new):.2f} | {dU:.1e} |", flush=True)
        if "reach" in parts:
            nlev = 0
            for label in trees:
                nlev = int(ask(label, "reach_init")[1])
            old, new = alternate(f"reach {reach_steps}")
            ratio = med(a[0] / b[0] for a, b in zip(old, new))
            d = max(abs(a[4] - b[4]) for a, b in zip(old, new))
            print(f"\n| fsi in the loop (Reach-v0, stiffness, 1 beat/step, {reach_steps} steps per level, {nlev} levels in turn) "
                  f"| steps/s, {rev} | steps/s, this tree | this / {rev} (steps/s, median of pairs) | max abs Δobs |")
            print("|---|---|---|---|---|")
            print(f"| {rounds} blocks | {1 / med(x[0] for x in old):.2f} | {1 / med(x[0] for x in new):.2f} | {ratio:.2f} "
                  f"| {d:.1e} |", flush=True)
    finally:
        for pr in procs.values():
            pr.kill()
        subprocess.run(["git", "-C", str(here), "worktree", "remove", "--force", str(wt)], check=False)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true",
                    help="fewer repeats; beats/s after two spin-up beats instead of the settled state; Δt tables at Fm = 1 only")
    ap.add_argument("--no-conv", action="store_true", help="timings only")
    ap.add_argument("--conv-only", action="store_true", help="Δt tables only")
    ap.add_argument("--geometry", action="store_true",
                    help="only the table of the Δt error with the predicted against the implicit fluid geometry (Fm = 1)")
    ap.add_argument("--chord-ab", action="store_true",
                    help="only the wall per beat of the Newton chord policy against the previous one")
    ap.add_argument("--against", metavar="REV", default=None,
                    help="only: this tree's beats/s against commit REV's, interleaved (a temporary git worktree)")
    ap.add_argument("--rounds", type=int, default=5, help="--against: blocks per tree and row")
    ap.add_argument("--parts", default="steps,beats,reach",
                    help="--against: which rows, of steps (step / rigid phase, both scenes), beats (env swimmer "
                         "beats/s at Fm = 0.1, 1, 10), reach (fsi in the loop, Reach stiffness steps/s)")
    ap.add_argument("--step-block", type=int, default=16, help="--against steps: FSI steps per block")
    ap.add_argument("--reach-steps", type=int, default=4, help="--against reach: env steps per block (one level)")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="--against: wall (time.perf_counter) or the workers' CPU time (time.process_time: leaves "
                         "out other processes' time slices on a shared machine)")
    ap.add_argument("--steps-per-cycle", type=int, default=DEFAULT_S)
    ap.add_argument("--conv-Fm", type=float, nargs="*", default=None, help="Fm of the periodic Δt table (default 1 10)")
    args = ap.parse_args(argv)
    S = args.steps_per_cycle
    if args.geometry:
        dt_table_geometry(ENV, 1.0, (16, 32, 64))
        return
    if args.chord_ab:
        chord_ab()
        return
    if args.against:
        against(args.against, rounds=args.rounds, S=S, parts=tuple(args.parts.split(",")), step_block=args.step_block,
                reach_steps=args.reach_steps, clock=args.clock)
        return
    blocks, per_block, beats = (5, 4, 3) if args.quick else (9, 6, 5)
    print(f"bench_fsi_speed: default steps per beat {DEFAULT_S}; timings at S={S}; one BLAS thread", flush=True)
    if not args.conv_only:
        print("\n| scene | Fm | rigid phase [ms] | FSI step [ms] | FSI / rigid (target ≤ 3) | Newton its/step | LUs of the Newton matrix/step |")
        print("|---|---|---|---|---|---|---|")
        for name, p in (("reference A*=0.1 Nm=8", REF), ("env A*=0.05 Nm=16", ENV)):
            for Fm in (0.1, 1.0, 10.0):
                tr, tf, ratio, its, jac = step_cost(p, Fm, S, blocks, per_block)
                print(f"| {name} | {Fm:g} | {1e3 * tr:.2f} | {1e3 * tf:.2f} | {ratio:.2f} | {its:.2f} | {jac:.2f} |", flush=True)
        print("\n| env swimmer | steps per beat | beats/s (target ≥ 2) | beats to settle | settle wall [s] | rigid phase [ms] |")
        print("|---|---|---|---|---|---|")
        for S_b in sorted({S, 32}, reverse=True):
            for Fm in (0.1, 10.0):
                bps, nb, ts = beats_per_second(ENV, Fm, S_b, beats, settle=not args.quick)
                tr = step_cost(ENV, Fm, S_b, 1, per_block)[0]  # the machine's speed now
                print(f"| Fm={Fm:g} | {S_b} | {bps:.2f} | {nb} | {ts:.1f} | {1e3 * tr:.2f} |", flush=True)
    if not args.no_conv:
        Ss = (16, 32, 64, 128)
        for Fm in (args.conv_Fm if args.conv_Fm is not None else ([1.0] if args.quick else [1.0, 10.0])):
            dt_table_periodic(ENV, Fm, Ss)
        dt_table_switch(ENV, 0.1, 10.0, Ss, schemes=("euler-absolute", "bdf2") if args.quick else SCHEMES)
        if not args.quick:
            dt_table_geometry(ENV, 1.0, (16, 32, 64))


if __name__ == "__main__":
    main()
