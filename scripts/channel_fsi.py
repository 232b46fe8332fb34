"""The flexible swimmer between channel walls at any pose (y₀, θ), with rows
of different rigidity: validation, convergence and speed of ``FlexibleFSI``
on ``ChannelBEM.single_layer`` (docs/walls.md, "Flexible hairs between walls").

    python scripts/channel_fsi.py --validate      # rigid limit, mirror, periodic state
    python scripts/channel_fsi.py --heights       # rows of different height, rigid limit
    python scripts/channel_fsi.py --proxy         # the proxy's tolerance against the exact operator
    python scripts/channel_fsi.py --near          # the near-wall proxy tier against the exact operator
    python scripts/channel_fsi.py --convergence   # time-step and mesh table of the periodic gait
    python scripts/channel_fsi.py --convergence --fine   # with a fourth mesh level
    python scripts/channel_fsi.py --speed         # a channel FSI step against the free-space one, alternated
    python scripts/channel_fsi.py --all           # all three

Velocities are in the body frame (``bem.VELOCITY_FRAME``): U along the
body's axis, V across it [λ/T], Ω [rad/T].  Fm → 0 is rigid.

* Rigid limit: the periodic gait at Fm = 0.01 and 0.001 against
  ``ChannelBEM`` with rigid hairs (the rigid solver: lab-frame rigid modes,
  the far-field unknown kept; the FSI's wall mesh, ``flexible=True``), 32
  phases = the FSI's 32 steps, at two poses off the centre line.
* Mirror: rows swapped (Fm_top ↔ Fm_bottom) at (−y₀, −θ): U the same, V and
  Ω opposite.
* Periodic state: one beat from the settled state, ‖Φ(x) − x‖_∞ [H, rad].
* Convergence: the periodic gait of rows Fm_top = 0.1, Fm_bottom = 3 at
  (0.3, 0.4), W = 2, against the finest level, Δt at the middle mesh and the
  mesh (flagellum and hair elements together) at 64 steps.
* Speed: the environments' swimmer (A = 0.05, L = 1, H = 0.125, Nm = 16,
  free mode, Fm = 1) in their channel (W = 2) against free space, one step
  each in turn after a quarter beat of spin-up (blocks of ``--per-block``
  steps, ``--blocks`` rounds); the median step [s], the median of the
  per-round ratios, and beats/s at 64 steps per beat.  One thread (BLAS and numba).
"""
from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # one core: BLAS and the compiled assembly (numba) on one thread

import argparse
import json
import math
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from flagenv.physics import channel  # noqa: E402
from flagenv.physics.channel import ChannelBEM  # noqa: E402
from flagenv.physics.fsi import FlexibleFSI  # noqa: E402
from flagenv.physics.params import SwimmerParams  # noqa: E402
from flagenv.physics.periodic import state_vector  # noqa: E402

MEDIUM = SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=4, mode="free",
                       domain="channel", W=2.0, y0=0.3, theta=0.4, phases=32)
POSES = ((0.3, 0.4), (-0.4, -0.9))  # (y0 [λ], θ [rad]) off the centre line, turned
ENV = SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=16, mode="free")
ENV_W = 2.0  # the environments' channel width [λ] (flagenv.envs.pose: channel_width)
ROWS = (0.1, 3.0)  # (Fm_top, Fm_bottom) of the mirror and convergence cases


def _vec(r):
    return np.array([r.U, r.V, r.Omega])


def validate(quick: bool = False) -> dict:
    out = {"rigid_limit": [], "mirror": [], "periodic_state": []}
    print("rigid limit: periodic gait (32 steps) - ChannelBEM rigid hairs (32 phases), body frame", flush=True)
    print(f"{'y0':>6} {'theta':>6} {'Fm':>7} {'U_rigid':>11} {'|dU|':>9} {'|dV|':>9} {'|dOmega|':>9} "
          f"{'max/|U|':>9} {'beats':>5}")
    poses = POSES[:1] if quick else POSES
    for y0, th in poses:
        p = MEDIUM.replace(y0=y0, theta=th)
        rig = ChannelBEM(p, flexible=True, method="direct").cycle()
        for Fm in (0.01, 0.001):
            r = FlexibleFSI(p, Fm, steps_per_cycle=32).cycle()
            d = np.abs(_vec(r) - _vec(rig))
            row = dict(y0=y0, theta=th, Fm=Fm, U_rigid=rig.U, V_rigid=rig.V, Omega_rigid=rig.Omega,
                       dU=d[0], dV=d[1], dOmega=d[2], rel=d.max() / abs(rig.U), beats=r.cycles)
            out["rigid_limit"].append(row)
            print(f"{y0:6.2f} {th:6.2f} {Fm:7.3g} {rig.U:11.6f} {d[0]:9.2e} {d[1]:9.2e} {d[2]:9.2e} "
                  f"{row['rel']:9.2e} {r.cycles:5d}", flush=True)
    print("\nmirror: rows (Fm_top, Fm_bottom) at (y0, theta) vs swapped at (-y0, -theta), periodic gaits", flush=True)
    for y0, th in poses:
        p = MEDIUM.replace(y0=y0, theta=th)
        a = FlexibleFSI(p, ROWS[0], steps_per_cycle=32, Fm_bottom=ROWS[1]).cycle()
        b = FlexibleFSI(p.replace(y0=-y0, theta=-th), ROWS[1], steps_per_cycle=32, Fm_bottom=ROWS[0]).cycle()
        row = dict(y0=y0, theta=th, U=a.U, V=a.V, Omega=a.Omega, dU=abs(b.U - a.U), sV=abs(b.V + a.V),
                   sOmega=abs(b.Omega + a.Omega))
        out["mirror"].append(row)
        print(f"  (y0, theta) = ({y0}, {th}), rows {ROWS}: U = {a.U:.6f}, V = {a.V:.3e}, Omega = {a.Omega:.3e}; "
              f"|U_b - U_a| = {row['dU']:.1e}, |V_b + V_a| = {row['sV']:.1e}, |Omega_b + Omega_a| = "
              f"{row['sOmega']:.1e}", flush=True)
    print("\nperiodic state: one beat from the settled state", flush=True)
    for Fm, Fb in ((1.0, 0.1),) if quick else ((1.0, 0.1), (0.01, 10.0)):
        p = MEDIUM
        res = FlexibleFSI(p, Fm, steps_per_cycle=32, Fm_bottom=Fb).cycle()
        g = FlexibleFSI(p, Fm, steps_per_cycle=32, Fm_bottom=Fb)
        g.set_state(res.state)
        x0 = state_vector(g)
        beat = g.advance(1.0)
        row = dict(Fm_top=Fm, Fm_bottom=Fb, beats=res.cycles, state_residual=res.state_residual,
                   return_after_beat=float(np.abs(state_vector(g) - x0).max()), dU_beat=abs(beat.U - res.U),
                   leading_eigenvalue=res.leading_eigenvalue, tip_deflection_max=res.tip_deflection_max, U=res.U,
                   V=res.V, Omega=res.Omega)
        out["periodic_state"].append(row)
        print(f"  Fm_top = {Fm:g}, Fm_bottom = {Fb:g} at ({p.y0}, {p.theta}): {res.cycles} beats, residual "
              f"{res.state_residual:.1e}, |Phi(x) - x| after one more beat {row['return_after_beat']:.1e} [H, rad], "
              f"|lambda| = {res.leading_eigenvalue:.3f}, U = {res.U:.6f}, V = {res.V:.3e}, Omega = {res.Omega:.3e}",
              flush=True)
    return out


def heights() -> dict:
    """Rows of different height (H_top = 1/8, H_bottom = 1/16) in the rigid
    limit: the second beat from straight hairs (16 steps) against the rigid
    solver at the same 16 phases, in the channel at (0.3, 0.4) and in free
    space (coarse: 16 elements per λ, 3 per hair)."""
    from flagenv.physics.bem import RigidBEM

    base = dict(A=0.05, L=1.0, H_top=0.125, H_bottom=0.0625, Nm=8, n_per_wavelength=16, n_per_hair=3,
                mode="free", phases=16)
    out = []
    print("rows of different height (H_top, H_bottom) = (0.125, 0.0625): second beat (16 steps) - rigid solver",
          flush=True)
    for dom in ("channel", "finite"):
        kw = dict(domain="channel", W=2.0, y0=0.3, theta=0.4) if dom == "channel" else {}
        p = SwimmerParams(**base, **kw)
        rig = (ChannelBEM(p, flexible=True, method="direct") if dom == "channel" else RigidBEM(p)).cycle()
        for Fm in (0.01, 0.001):
            f = FlexibleFSI(p, Fm, steps_per_cycle=16)
            f.advance(1.0)
            r = f.advance(1.0)
            d = np.abs(_vec(r) - _vec(rig))
            out.append(dict(domain=dom, Fm=Fm, U_rigid=rig.U, dU=d[0], dV=d[1], dOmega=d[2], max=d.max()))
            print(f"  {dom:8s} Fm = {Fm:6.3g}: U_rigid = {rig.U:.6f}, |dU| = {d[0]:.2e}, |dV| = {d[1]:.2e}, "
                  f"|dOmega| = {d[2]:.2e}, max = {d.max():.2e}", flush=True)
    return out


def proxy_tolerance() -> dict:
    """The proxy's tolerance against the exact Schur complement on the FSI
    regression record's channel scene (A* = 0.1, Nm = 8, 32 elements per λ,
    3 per hair, W = 2, y0 = 0.3, θ = 0, Fm = 1, 16 steps): one beat from
    straight hairs, the largest per-step |ΔU| [λ/T] and |Δpower| [μλ²/T²]."""
    p = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=3, domain="channel", W=2.0,
                      y0=0.3)
    saved = channel.FLEXIBLE_METHOD
    channel.FLEXIBLE_METHOD = "direct"
    try:
        ref = FlexibleFSI(p, 1.0, steps_per_cycle=16).advance(1.0)
    finally:
        channel.FLEXIBLE_METHOD = saved
    out = []
    print("proxy tolerance vs the exact Schur complement (the regression record's channel scene, one beat)",
          flush=True)
    for tol in (channel.PROXY_TOL, 1e-9, channel.FLEXIBLE_PROXY_TOL):
        f = FlexibleFSI(p, 1.0, steps_per_cycle=16)
        f.bem.proxy_tol = tol
        f.bem.set_method("proxy")
        r = f.advance(1.0)
        row = dict(tol=tol, grid=f.bem.proxy_shape, dU=float(np.abs(r.U_t - ref.U_t).max()),
                   dpower=float(np.abs(r.power_t - ref.power_t).max()))
        out.append(row)
        print(f"  tol {tol:.0e}: grid/rank {row['grid']}, max |dU| = {row['dU']:.1e} λ/T, max |dpower| = "
              f"{row['dpower']:.1e}", flush=True)
    return out


NEAR_POSES = ((0.6, 0.0), (0.45, 0.3), (-0.55, 0.3))  # (y0 [λ], θ [rad]) near a wall (the last: direct)


def near_wall(poses=NEAR_POSES) -> list:
    """The operator near a wall, where the proxy misses FLEXIBLE_PROXY_TOL and
    ``method="auto"`` takes it at FLEXIBLE_NEAR_TOL: the environments'
    swimmer (ENV, Fm = 1, 64 steps per beat, W = 2), the second beat from
    straight hairs, against the exact Schur complement: the largest per-step
    |ΔU|, |ΔV| [λ/T], |ΔΩ| [rad/T] and the beat means' differences (body frame)."""
    out = []
    print(f"near a wall: the proxy at FLEXIBLE_NEAR_TOL = {channel.FLEXIBLE_NEAR_TOL:g} vs the exact Schur "
          "complement (env swimmer, Fm = 1, 64 steps, the second beat from straight hairs, body frame)", flush=True)
    for y0, th in poses:
        p = ENV.replace(domain="channel", W=ENV_W, y0=y0, theta=th)
        saved = channel.FLEXIBLE_METHOD
        channel.FLEXIBLE_METHOD = "direct"
        try:
            ex = FlexibleFSI(p, 1.0, steps_per_cycle=64)
        finally:
            channel.FLEXIBLE_METHOD = saved
        t0 = time.perf_counter()
        px = FlexibleFSI(p, 1.0, steps_per_cycle=64)
        t_set = time.perf_counter() - t0
        b = px.bem
        ex.advance(1.0)
        px.advance(1.0)
        re, rp = ex.advance(1.0), px.advance(1.0)
        d = {k: float(np.abs(getattr(rp, k) - getattr(re, k)).max()) for k in ("U_t", "V_t", "Omega_t")}
        dm = {k: abs(getattr(rp, k) - getattr(re, k)) for k in ("U", "V", "Omega")}
        row = dict(y0=y0, theta=th, gap=b._gap_min, method=b.method, tier=b.proxy_tier, proxy_tol=b.proxy_tol,
                   proxy_error=b.proxy_error, proxy_shape=getattr(b, "proxy_shape", None), setup_s=t_set,
                   outside=b.nproxy_outside, U=re.U, V=re.V, Omega=re.Omega, dU_step=d["U_t"], dV_step=d["V_t"],
                   dOmega_step=d["Omega_t"], dU=dm["U"], dV=dm["V"], dOmega=dm["Omega"])
        out.append(row)
        print(f"  (y0, theta) = ({y0}, {th}), gap {row['gap']:.3f} λ: {b.method} ({b.proxy_tier}, tol "
              f"{b.proxy_tol:g}, error {b.proxy_error:.1e}, grid/rank {row['proxy_shape']}, set-up {t_set:.2f} s, "
              f"{b.nproxy_outside} calls outside); U = {re.U:.6f}, V = {re.V:.3e}, Omega = {re.Omega:.3e}; "
              f"max per-step |dU| = {d['U_t']:.1e}, |dV| = {d['V_t']:.1e}, |dOmega| = {d['Omega_t']:.1e}; "
              f"beat means |dU| = {dm['U']:.1e}, |dV| = {dm['V']:.1e}, |dOmega| = {dm['Omega']:.1e}", flush=True)
    return out


def _order(e):
    return [math.log2(a / b) if a > 0 and b > 0 else float("nan") for a, b in zip(e[:-1], e[1:])]


def convergence(quick: bool = False, fine: bool = False) -> dict:
    """The periodic gait of ROWS at (0.3, 0.4), W = 2: against Δt at the
    middle mesh and against the mesh at 64 steps per beat."""
    out = {"dt": [], "mesh": []}
    base = MEDIUM
    Ss = (16, 32, 64) if quick else (16, 32, 64, 128)
    seed = FlexibleFSI(base, ROWS[0], steps_per_cycle=32, Fm_bottom=ROWS[1]).cycle().state
    res = []
    for S in Ss:
        t0 = time.perf_counter()
        r = FlexibleFSI(base, ROWS[0], steps_per_cycle=S, Fm_bottom=ROWS[1]).cycle(state=seed)
        res.append((S, r, time.perf_counter() - t0))
    ref = _vec(res[-1][1])
    print(f"time step: rows (Fm_top, Fm_bottom) = {ROWS}, (y0, theta) = ({base.y0}, {base.theta}), W = {base.W}, "
          f"n_per_wavelength = {base.n_per_wavelength}, n_per_hair = {base.n_per_hair}; error against "
          f"S = {Ss[-1]}", flush=True)
    print(f"{'S':>5} {'U':>11} {'V':>11} {'Omega':>11} {'|dU|':>9} {'|dV|':>9} {'|dOmega|':>9} {'beats':>5} {'wall_s':>7}")
    for S, r, w in res:
        d = np.abs(_vec(r) - ref)
        out["dt"].append(dict(S=S, U=r.U, V=r.V, Omega=r.Omega, dU=d[0], dV=d[1], dOmega=d[2], beats=r.cycles,
                              wall_s=w))
        print(f"{S:5d} {r.U:11.7f} {r.V:11.3e} {r.Omega:11.3e} {d[0]:9.2e} {d[1]:9.2e} {d[2]:9.2e} {r.cycles:5d} "
              f"{w:7.1f}", flush=True)
    eU = [x["dU"] for x in out["dt"][:-1]]
    print("  observed order (U):", " ".join(f"{o:.2f}" for o in _order(eU)), flush=True)
    meshes = ((16, 2), (32, 4)) if quick else ((16, 2), (32, 4), (64, 8)) + (((128, 8),) if fine else ())
    res = []
    for n, nh in meshes:
        p = base.replace(n_per_wavelength=n, n_per_hair=nh)
        t0 = time.perf_counter()
        r = FlexibleFSI(p, ROWS[0], steps_per_cycle=64, Fm_bottom=ROWS[1]).cycle()
        res.append(((n, nh), r, time.perf_counter() - t0))
    ref = _vec(res[-1][1])
    print(f"\nmesh: 64 steps per beat; error against (n_per_wavelength, n_per_hair) = {meshes[-1]}", flush=True)
    print(f"{'n/λ':>5} {'n_hair':>6} {'U':>11} {'V':>11} {'Omega':>11} {'|dU|':>9} {'|dV|':>9} {'|dOmega|':>9} "
          f"{'beats':>5} {'wall_s':>7}")
    for (n, nh), r, w in res:
        d = np.abs(_vec(r) - ref)
        out["mesh"].append(dict(n_per_wavelength=n, n_per_hair=nh, U=r.U, V=r.V, Omega=r.Omega, dU=d[0], dV=d[1],
                                dOmega=d[2], beats=r.cycles, wall_s=w))
        print(f"{n:5d} {nh:6d} {r.U:11.7f} {r.V:11.3e} {r.Omega:11.3e} {d[0]:9.2e} {d[1]:9.2e} {d[2]:9.2e} "
              f"{r.cycles:5d} {w:7.1f}", flush=True)
    return out


def speed(blocks: int = 8, per_block: int = 4, poses=((0.3, 0.4), (0.0, 0.0), (0.6, 0.0))) -> dict:
    """One FSI step in the channel (the default operator, and the exact
    Schur complement) against one in free space, alternated."""
    S = 64
    Fm = 1.0
    free = FlexibleFSI(ENV, Fm, steps_per_cycle=S)
    free.advance(0.25)
    out = {"swimmer": dict(A=ENV.A, L=ENV.L, H=ENV.H, Nm=ENV.Nm, mode=ENV.mode, W=ENV_W, Fm=Fm, steps_per_cycle=S),
           "rows": []}
    for y0, th in poses:
        p = ENV.replace(domain="channel", W=ENV_W, y0=y0, theta=th)
        t0 = time.perf_counter()
        dflt = FlexibleFSI(p, Fm, steps_per_cycle=S)
        t_set = time.perf_counter() - t0
        saved = channel.FLEXIBLE_METHOD
        channel.FLEXIBLE_METHOD = "direct"
        try:
            direct = FlexibleFSI(p, Fm, steps_per_cycle=S)
        finally:
            channel.FLEXIBLE_METHOD = saved
        solvers = {"free": free, "default": dflt, "direct": direct}
        for f in (dflt, direct):
            f.advance(0.25)
        times = {k: [] for k in solvers}
        ratios = {k: [] for k in ("default", "direct")}
        for _ in range(blocks):
            med = {}
            for k, f in solvers.items():
                ts = []
                for _ in range(per_block):
                    t1 = time.perf_counter()
                    f.step()
                    ts.append(time.perf_counter() - t1)
                times[k] += ts
                med[k] = statistics.median(ts)
            for k in ratios:
                ratios[k].append(med[k] / med["free"])
        m = {k: statistics.median(v) for k, v in times.items()}
        row = dict(y0=y0, theta=th, method=dflt.bem.method, proxy_shape=getattr(dflt.bem, "proxy_shape", None),
                   proxy_tol=dflt.bem.proxy_tol if dflt.bem.method == "proxy" else None,
                   setup_s=t_set, gap=dflt.bem._gap_min, step_free_s=m["free"], step_default_s=m["default"],
                   step_direct_s=m["direct"], ratio_default=statistics.median(ratios["default"]),
                   ratio_direct=statistics.median(ratios["direct"]),
                   beats_per_s_free=1.0 / (S * m["free"]), beats_per_s_default=1.0 / (S * m["default"]),
                   beats_per_s_direct=1.0 / (S * m["direct"]), proxy_outside=dflt.bem.nproxy_outside,
                   image_shape=direct.bem.image_shape)
        out["rows"].append(row)
        print(f"(y0, theta) = ({y0}, {th}), gap {row['gap']:.3f} λ: default method {row['method']} "
              f"(tol {row['proxy_tol']}, set-up {t_set:.2f} s, proxy grid/rank {row['proxy_shape']}); step free {m['free'] * 1e3:.1f} ms, "
              f"channel default {m['default'] * 1e3:.1f} ms (ratio {row['ratio_default']:.2f}), direct "
              f"{m['direct'] * 1e3:.1f} ms (ratio {row['ratio_direct']:.2f}, images' grid/rank {row['image_shape']}); "
              f"beats/s at S = {S}: free "
              f"{row['beats_per_s_free']:.2f}, default {row['beats_per_s_default']:.2f}, direct "
              f"{row['beats_per_s_direct']:.2f}", flush=True)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--validate", action="store_true")
    ap.add_argument("--convergence", action="store_true")
    ap.add_argument("--speed", action="store_true")
    ap.add_argument("--heights", action="store_true", help="rows of different height in the rigid limit (~20 s)")
    ap.add_argument("--proxy", action="store_true", help="the proxy's tolerance against the exact operator (~20 s)")
    ap.add_argument("--near", action="store_true", help="the near-wall proxy tier against the exact operator (~1 min)")
    ap.add_argument("--all", action="store_true")
    ap.add_argument("--quick", action="store_true", help="one pose, fewer levels")
    ap.add_argument("--fine", action="store_true", help="--convergence: a fourth mesh level, (128, 8) (~10 min)")
    ap.add_argument("--blocks", type=int, default=8)
    ap.add_argument("--per-block", type=int, default=4)
    ap.add_argument("--json", metavar="FILE", help="write the numbers as JSON")
    args = ap.parse_args(argv)
    if not (args.validate or args.convergence or args.speed or args.heights or args.proxy or args.near or args.all):
        ap.error("give --validate, --heights, --proxy, --near, --convergence, --speed or --all")
    rec = {}
    if args.proxy or args.all:
        rec["proxy"] = proxy_tolerance()
        print()
    if args.near or args.all:
        rec["near"] = near_wall()
        print()
    if args.heights or args.all:
        rec["heights"] = heights()
        print()
    if args.validate or args.all:
        rec["validate"] = validate(args.quick)
        print()
    if args.convergence or args.all:
        rec["convergence"] = convergence(args.quick, args.fine)
        print()
    if args.speed or args.all:
        rec["speed"] = speed(args.blocks, args.per_block)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rec, fh, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
