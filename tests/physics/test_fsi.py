"""Flexible mastigonemes: implicit beam–Stokeslet FSI (flagenv.physics.fsi).

Reference scene of the paper's Fig. 6: Nm = 8, A* = 0.1, L* = 1, H* = 1/8.
Sign convention: +x is the wave direction; a smooth flagellum swims with
U < 0, so U > 0 means the mastigonemes reversed the swimming direction.
"""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import flex_reference as ref  # noqa: E402

from flagenv.physics import SwimmerParams  # noqa: E402
from flagenv.physics.bem import RigidBEM  # noqa: E402
from flagenv.physics.errors import ConvergenceError, NearContactError  # noqa: E402
from flagenv.physics.fsi import FlexibleFSI, bending_rigidity  # noqa: E402

REF = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8)
# a coarser mesh for the tests that only need the qualitative answer
COARSE = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=3)


def rigid_U(p):
    """Cycle-averaged U of rigid hairs [λ/T]: RigidBEM.cycle() (params.phases
    phases, the trapezoid rule on a periodic function)."""
    return RigidBEM(p).cycle().U


# --- input validation -------------------------------------------------------


@pytest.mark.parametrize("Fm", [0.0, -1.0, float("nan"), float("inf"), True, "1", None, 1e9])
def test_bad_Fm_raises(Fm):
    with pytest.raises(ValueError, match="Fm"):
        FlexibleFSI(COARSE, Fm)


@pytest.mark.parametrize("S", [0, 1, 2.5, 64.0, True, -8])
def test_bad_steps_per_cycle_raises(S):
    with pytest.raises(ValueError, match="steps_per_cycle"):
        FlexibleFSI(COARSE, 1.0, steps_per_cycle=S)


def test_bad_options_raise():
    with pytest.raises(ValueError, match="H > 0"):
        FlexibleFSI(COARSE.smooth(), 1.0)
    with pytest.raises(ValueError, match="fluid_geometry"):
        FlexibleFSI(COARSE, 1.0, fluid_geometry="explicit")
    with pytest.raises(ValueError, match="thickness_ratio"):
        FlexibleFSI(COARSE, 1.0, thickness_ratio=0.0)
    with pytest.raises(ValueError, match="isolate_hair"):
        FlexibleFSI(COARSE, 1.0, isolate_hair=COARSE.n_hairs)
    with pytest.raises(ValueError, match="params"):
        FlexibleFSI({"A": 0.1}, 1.0)


def test_rigidity_from_Fm():
    """Fm = 12 μ k A ω H³/(E h³) with EI = E h³/12, μ = 1, k = ω = 2π."""
    f = FlexibleFSI(COARSE, 0.5, thickness_ratio=0.05)
    k = w = 2 * math.pi
    assert f.EI == pytest.approx(k * COARSE.A * w * COARSE.H**3 / 0.5, rel=1e-14)
    h = 0.05 * COARSE.H
    E = 12 * f.EI / h**3
    assert 12 * k * COARSE.A * w * COARSE.H**3 / (E * h**3) == pytest.approx(0.5, rel=1e-12)
    assert f.EA == pytest.approx(E * h, rel=1e-12)
    assert bending_rigidity(COARSE, 2.0) == pytest.approx(f.EI / 4, rel=1e-14)


def test_result_interface_and_snapshots():
    """The CycleResult fields of RigidBEM plus the FSI's record (issue 3 JSON:
    Fm, cycles, converged, newton_iterations_max, steps_per_cycle)."""
    res = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16, max_cycles=2, strict=False,
                      periodic_fallback=False).cycle(keep_snapshots=True)
    d = res.as_dict()
    for k in ("U", "V", "Omega", "power", "Fm", "cycles", "converged", "newton_iterations_max", "steps_per_cycle"):
        assert k in d
    assert d["Fm"] == 1.0 and d["steps_per_cycle"] == 16 and d["cycles"] == 2
    assert res.U_t.shape == (16,) and res.U == pytest.approx(res.U_t.mean())
    assert res.snapshots.shape == (16, res.params.n_hairs * 2 * res.params.n_per_hair + 33, 2)
    assert np.all(np.isfinite(res.snapshots))


# --- failure modes are loud ---------------------------------------------------


def test_newton_cap_raises_with_diagnostics():
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16, newton_max_iter=1, max_substep_depth=0)
    with pytest.raises(ConvergenceError) as exc:
        f.step()
    st = exc.value.state
    assert st["t"] == pytest.approx(1 / 16) and len(st["updates"]) == 1 and st["Fm"] == 1.0


def test_failed_newton_is_retried_with_substeps():
    """A Newton cap the full steps cannot meet (7 iterations; 8 are needed at
    Fm = 1, 16 steps) is met by halved steps; the step still lands on t_{n+1}."""
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16, newton_max_iter=7, max_substep_depth=4)
    r1, r2 = f.step(), f.step()
    assert f.nsubsteps > 0 and r2.t == pytest.approx(2 / 16) and np.isfinite(r2.U)
    assert f.t == pytest.approx(2 / 16)


def test_cycle_nonconvergence_raises_or_is_flagged():
    """The march's U rule (cycle_method="march"); the periodic solve's own
    failure is tested in test_fsi_periodic.py."""
    kw = dict(steps_per_cycle=16, min_cycles=2, max_cycles=2, cycle_rtol=0.0, cycle_atol=1e-14, cycle_method="march")
    with pytest.raises(ConvergenceError) as exc:
        FlexibleFSI(COARSE, 1.0, **kw).cycle()
    res = exc.value.state["result"]
    assert not res.converged and res.cycles == 2 and np.isfinite(res.U)
    res = FlexibleFSI(COARSE, 1.0, strict=False, **kw).cycle()
    assert not res.converged and np.isfinite(res.cycle_change)


def test_near_contact_is_refused():
    """A hair tip 1e-6 λ from an element of another hair: the step refuses
    (the quadrature cannot integrate it) instead of returning numbers.  Both
    hairs belong to one root, so the predictor carries them together and
    keeps the gap."""
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16)
    hn = f.topo.hair_nodes
    tip = hn[0, 1, -1]
    a, b = hn[0, 0, 1], hn[0, 0, 2]
    mid = 0.5 * (f.pos[a] + f.pos[b])
    normal = np.array([-(f.pos[b] - f.pos[a])[1], (f.pos[b] - f.pos[a])[0]])
    f.pos[tip] = mid + 1e-6 * normal / np.linalg.norm(normal)
    with pytest.raises(NearContactError, match="FSI step"):
        f.step()


def test_crossing_is_detected():
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16)
    for t in np.linspace(0, 1, 9):
        assert f.find_crossing(f.rigid_positions(t)) is None  # collinear pairs are not crossings
    pos = f.rigid_positions(0.0)
    hn = f.topo.hair_nodes
    pos[hn[0, 0, -1]] = pos[hn[1, 0, 1]] + 0.5 * (pos[hn[1, 0, 2]] - pos[hn[1, 0, 1]]) + np.array([0.02, 0.0])
    assert f.find_crossing(pos) is not None


# --- physics -------------------------------------------------------------------


def test_rigid_limit_matches_rigid_bem():
    """Fm = 1e-3 (paper: 'rigid'): the FSI cycle-averaged U equals the rigid
    BEM's within 1 % (issue 3), at the default steps per cycle."""
    U_rigid = rigid_U(REF)
    res = FlexibleFSI(REF, 1e-3).cycle()
    assert res.converged and res.Fm == 1e-3 and res.steps_per_cycle == 64
    assert abs(res.U / U_rigid - 1) < ref.TOL_RIGID_LIMIT, (res.U, U_rigid)
    assert res.tip_deflection_max < 0.01 * REF.H  # the hairs stay straight
    assert np.all(np.isfinite(res.U_t)) and res.power > 0


def test_rigid_hairs_reverse_at_H_one_eighth():
    """Fm = 0.1 (rigid-like): U > 0, reversed (paper Fig. 6a)."""
    res = FlexibleFSI(REF, 0.1, steps_per_cycle=32).cycle()
    assert res.converged and res.U > 0, res.U_cycles


@pytest.mark.parametrize(
    "kw",
    [dict(mode="free"), dict(domain="periodic"), dict(mode="free", domain="periodic")],
    ids=["free", "periodic", "free-periodic"],
)
def test_rigid_limit_other_modes_and_domains(kw):
    """Free mode (U, V, Ω force- and torque-free) and the periodic domain,
    rigid limit on the coarse mesh: the cycle averages match RigidBEM's.
    (At 32 steps the backward-Euler error of the rigid limit is ~1 %, see
    test_rigid_limit_matches_rigid_bem; the bound here is 2 %.)"""
    p = COARSE.replace(**kw)
    rig = RigidBEM(p).cycle()
    res = FlexibleFSI(p, 1e-3, steps_per_cycle=32).cycle()
    assert res.converged
    assert abs(res.U / rig.U - 1) < 2 * ref.TOL_RIGID_LIMIT, (res.U, rig.U)
    scale = abs(rig.U)
    assert abs(res.V - rig.V) < 0.02 * scale + 1e-6, (res.V, rig.V)
    if p.mode == "free" and p.domain == "finite":
        assert abs(res.Omega - rig.Omega) < 0.02 * abs(rig.Omega_t).max() + 1e-6, (res.Omega, rig.Omega)
    assert res.power == pytest.approx(rig.power, rel=2 * ref.TOL_RIGID_LIMIT)


@pytest.mark.slow
@pytest.mark.parametrize("Fm", [0.01, 0.1])
def test_rigid_like_reverse_default_resolution(Fm):
    res = FlexibleFSI(REF, Fm).cycle()
    assert res.converged and res.U > 0, res.U_cycles


@pytest.mark.slow
@pytest.mark.parametrize("Fm", [2.0, 3.0])
def test_floppy_hairs_do_not_reverse(Fm):
    """Fm ≥ 2 (floppy): U < 0, the swimmer goes the smooth flagellum's way
    (paper Fig. 6a, 'floppy mastigonemes Fm > 2 can not reverse')."""
    res = FlexibleFSI(REF, Fm).cycle()
    assert res.converged and res.U < 0, res.U_cycles
    assert res.tip_deflection_mean > 0.05 * REF.H  # and they are visibly deformed


@pytest.mark.slow
def test_very_floppy_hairs_fold_into_contact_without_crossing():
    """Fm = 10: the hairs fold towards the flagellum and touch it (issue 10:
    this stopped with NearContactError before the contact barrier).  Ten
    beats marched from straight hairs at the default resolution: every beat
    finite and not reversed, the hairs folded, in contact (gap below δ) and
    never crossed, the axial strain small (the EA floor)."""
    f = FlexibleFSI(REF, 10.0, max_cycles=10, strict=False, cycle_method="march", cycle_atol=1e-12, cycle_rtol=0.0)
    res = f.cycle()
    assert res.cycles == 10
    assert np.all(np.isfinite(res.U_cycles)) and np.all(res.U_cycles < 0), res.U_cycles
    assert res.tip_deflection_mean > 0.5 * REF.H  # folded
    assert f.find_crossing(f.pos) is None and 0 < f.min_gap
    assert res.axial_strain_max < 0.03
    assert np.all(res.power_t > 0)


@pytest.mark.slow
def test_isolated_hair_deforms_far_less():
    """Paper, Fig. 6 discussion: one mastigoneme pair alone in still fluid,
    driven by the same root displacement and basal angle, deforms far less
    than the floppy hairs on the beating flagellum of Fig. 6b.
    'Deformation' is the cycle-mean tip displacement from the rigid shape in
    the root's frame (the persistent deformed configuration of Fig. 6b),
    largest over the hairs, after the same 6 cycles from straight hairs.

    Measured (default resolution, 64 steps): Fm = 10: isolated 0.026 λ,
    on the flagellum 0.122 λ (ratio 0.21).  The observation does NOT hold
    at Fm = 2 (0.011 against 0.019, ratio 0.57), nor for the largest
    instantaneous deflection (Fm = 10: 0.091 against 0.136); see the report
    of issue 3."""
    Fm = 10.0
    kw = dict(min_cycles=6, max_cycles=6, strict=False, cycle_method="march")
    on = FlexibleFSI(REF, Fm, **kw).cycle()
    iso = FlexibleFSI(REF, Fm, isolate_hair=REF.n_hairs // 2, **kw).cycle()
    assert np.isfinite(iso.tip_deflection_mean) and np.isfinite(on.tip_deflection_mean)
    assert iso.tip_deflection_mean < ref.ISOLATED_RATIO_MAX * on.tip_deflection_mean, (
        iso.tip_deflection_mean,
        on.tip_deflection_mean,
    )


# observed Δt orders: BDF2 (second order; the predicted fluid geometry is
# second order too) and backward Euler on absolute positions (first order
# asymptotically, with a large second-order part at these steps)
ORDER_BDF2_MIN, ORDER_BDF2_MAX = 1.7, 2.6


@pytest.mark.slow
def test_time_step_convergence_orders():
    """The error of the cycle-averaged U falls like Δt² with BDF2 (the
    default) and like Δt with the old backward Euler on absolute positions
    (``integrator="euler-absolute"``).  Observed order from three step
    sizes, p = log2(|U₁−U₂| / |U₂−U₄|).  Measured (coarse mesh, Fm = 1):
    BDF2 U = 0.012853, 0.012945, 0.012968 at 64, 128, 256 steps (order
    2.03); the old scheme 0.010918, 0.011924, 0.012242, 0.012358 at 32, 64,
    128, 256 (orders 1.66, 1.45)."""
    Fm = 1.0
    for integ, lo, hi in (("bdf2", ORDER_BDF2_MIN, ORDER_BDF2_MAX), ("euler-absolute", ref.ORDER_DT_MIN, ref.ORDER_DT_MAX)):
        Us = [FlexibleFSI(COARSE, Fm, steps_per_cycle=S, cycle_atol=1e-6, integrator=integ).cycle().U for S in (64, 128, 256)]
        order = math.log2(abs(Us[0] - Us[1]) / abs(Us[1] - Us[2]))
        assert lo < order < hi, (integ, Us, order)
        assert abs(Us[2] - Us[1]) < abs(Us[1] - Us[0])


# --- stability at the extremes (issue 3) ------------------------------------------

STABILITY_CASES = ref.stability_cases()


def stability_outcome(p, Fm, S, max_cycles=3):
    """Run up to ``max_cycles`` cycles: ('ok', result) with every number
    finite, or ('error', exception) for a clear, specific refusal."""
    from flagenv.physics.errors import SolverError

    try:
        res = FlexibleFSI(p, Fm, steps_per_cycle=S, min_cycles=1, max_cycles=max_cycles, strict=False).cycle(method="march")
    except (NearContactError, SolverError) as exc:  # ConvergenceError is a SolverError
        return "error", exc
    return "ok", res


@pytest.mark.slow
@pytest.mark.parametrize("label,p,Fm,S,max_cycles,in_box", STABILITY_CASES, ids=[c[0] for c in STABILITY_CASES])
def test_stability_extremes_finite_or_clear_error(label, p, Fm, S, max_cycles, in_box):
    if label in ref.KNOWN_BOX_FAILURES:
        pytest.xfail(ref.KNOWN_BOX_FAILURES[label])
    kind, out = stability_outcome(p, Fm, S, max_cycles=max_cycles)
    if in_box:
        # inside the issue-10 box hairs never cross and never stop on contact
        assert not isinstance(out, NearContactError), (label, str(out))
    if kind == "ok":
        for name in ("U", "V", "Omega", "power") + (("cycle_change",) if out.cycles > 1 else ()):
            assert np.isfinite(getattr(out, name)), (label, name)
        assert out.counters.get("min_gap", 1.0) > 0
        assert np.all(np.isfinite(out.U_t)) and np.all(np.isfinite(out.power_t))
        assert out.power > 0
    else:
        msg = str(out)
        assert len(msg) > 20 and ("t=" in msg or "T" in msg), msg


@pytest.mark.slow
def test_predictor_geometry_error_is_second_order():
    """G built once per step at the extrapolated configuration ("predictor")
    against the fully implicit geometry (G rebuilt until the configuration
    settles).  Their difference in U falls at second order in Δt, while the
    implicit scheme itself converges at first order (backward Euler on
    absolute positions, the pre-BDF2 scheme, with the pre-§7 linear load).
    Measured (coarse mesh, Fm = 1), steps 32 / 64 / 128:
    predictor 0.010918 / 0.011924 / 0.012242, implicit 0.011821 / 0.012141 /
    0.012295: differences 9.0e-4, 2.2e-4, 5.3e-5 (ratio 4.1); implicit
    increments 3.2e-4, 1.5e-4 (ratio 2.1)."""
    Fm = 1.0
    kw = dict(cycle_atol=1e-6, integrator="euler-absolute", fluid_load="linear")  # the scheme of these numbers
    pred = [FlexibleFSI(COARSE, Fm, steps_per_cycle=S, **kw).cycle().U for S in (32, 64)]
    impl = [FlexibleFSI(COARSE, Fm, steps_per_cycle=S, fluid_geometry="implicit", **kw).cycle().U for S in (32, 64, 128)]
    ratio_geo = abs(pred[0] - impl[0]) / abs(pred[1] - impl[1])
    order_geo = math.log2(ratio_geo)
    order_be = math.log2(abs(impl[0] - impl[1]) / abs(impl[1] - impl[2]))
    assert order_geo > 1.7, (pred, impl, order_geo)
    assert ref.ORDER_DT_MIN < order_be < 1.3, (impl, order_be)


def test_step_power_is_the_consistent_dissipation():
    """Issue 10 §7: the step's power is tᵀ (M⊗I) u_lab on the fluid geometry
    of the step, where G t = u_lab holds for the step's own velocities; it is
    positive at every step (and a non-positive one raises SolverError)."""
    f = FlexibleFSI(COARSE, 2.0, steps_per_cycle=16)
    f.advance(1.0)
    old = f.pos.copy()
    r = f.step()
    u_lab = ((r.pos - old) / r.dt).ravel()
    u_lab[0::2] += r.U  # paper mode: ξ = U along x
    assert r.power > 0
    # the tractions reproduce the no-slip velocities: ∫ f·u ds recomputed from them
    from flagenv.physics.geometry import mass_matrix

    t = r.traction.ravel()
    # M at the solved geometry differs from the fluid geometry's by O(Δt²) only
    Mb = mass_matrix(f.topo, r.pos)
    P = t[0::2] @ (Mb @ u_lab[0::2]) + t[1::2] @ (Mb @ u_lab[1::2])
    assert P == pytest.approx(r.power, rel=1e-2)


# --- the Newton solve's linear algebra ---------------------------------------


def test_newton_update_chain_blocks_equal_dense_tangent():
    """``_newton_matrix`` gives the same update from the chains' diagonal
    blocks of the beam tangent as from the dense tangent (the path taken when
    a contact pair joins two chains), and that update solves the linearised
    step: K δq + L δt = −r_q, G δt − P_h B δx − R δξ = −r_F, MRᵀ δt = −r_ξ."""
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16)
    t_new, pos, theta, G, R, Lc, Bv, MR = ref.newton_inputs(f, 0.5)
    F, kt_chains = f._beam(pos, theta, f._clamp_angles(t_new), tangent=False)
    Kb = kt_chains()
    Kd = f._beam(pos, theta, f._clamp_angles(t_new), tangent=True)[1]
    assert Kb.ndim == 3 and Kd.ndim == 2
    nc, m = Kb.shape[:2]
    assert np.allclose(Kd.reshape(nc, m, nc, m)[np.arange(nc), :, np.arange(nc), :], Kb, rtol=0, atol=1e-12 * np.abs(Kb).max())
    rng = np.random.default_rng(3)
    res = rng.normal(size=f.ndof + R.shape[1])
    rF = rng.normal(size=G.shape[0])
    dw_b, dt_b = f._newton_matrix(Kb, G, Lc, Bv, R, MR, t_new)(res, rF)
    dw_d, dt_d = f._newton_matrix(Kd, G, Lc, Bv, R, MR, t_new)(res, rF)
    assert np.allclose(dw_b, dw_d, rtol=1e-9, atol=1e-12 * np.abs(dw_d).max())
    assert np.allclose(dt_b, dt_d, rtol=1e-9, atol=1e-12 * np.abs(dt_d).max())
    nd = f.ndof
    dq, dxi = dw_d[:nd], dw_d[nd:]
    assert np.allclose(Kd @ dq + f._apply_load(Lc, dt_d), -res[:nd], atol=1e-8 * np.abs(res).max())
    u = R @ dxi
    u[f.hpos_idx] += Bv @ dq[f.dof_pos]
    assert np.allclose(G @ dt_d - u, -rF, atol=1e-8 * np.abs(rF).max())
    assert np.allclose(MR.T @ dt_d, -res[nd:], atol=1e-8 * np.abs(res).max())


def test_fast_start_gives_the_consistent_start_trajectory(monkeypatch):
    """A step's first Newton update taken in full from zero tractions (no LU
    of G) gives the trajectory of the start from the predictor's consistent
    tractions (forced here for every step) to Newton's tolerance, and the
    fast start is what the default steps use."""
    import flagenv.physics.fsi as fsi_mod

    runs = {}
    for label, cap in (("fast", fsi_mod.FAST_START_MAX_UPDATE), ("consistent", 0.0)):
        monkeypatch.setattr(fsi_mod, "FAST_START_MAX_UPDATE", cap)
        f = FlexibleFSI(COARSE, 2.0)
        r = f.advance(1.0)
        runs[label] = (r.U_t, f.pos.copy(), f.nslow_start, f.nsteps)
    (U_f, pos_f, slow_f, n), (U_c, pos_c, slow_c, _) = runs["fast"], runs["consistent"]
    assert slow_c == n and slow_f < n // 2, (slow_f, slow_c, n)
    assert np.abs(U_f - U_c).max() < 1e-9
    assert np.abs(pos_f - pos_c).max() < 1e-8 * COARSE.H


def test_quadratic_newton_start_changes_iterations_not_the_answer():
    """Newton started from the quadratic extrapolation of the last three
    shapes (the default) reaches the same trajectory as from the fluid
    geometry's linear prediction, to Newton's tolerance, in fewer
    iterations; the quadratic weights reproduce a quadratic in time exactly
    on unequal steps."""
    runs = {}
    for q in (True, False):
        f = FlexibleFSI(COARSE, 2.0, quadratic_start=q)
        f.advance(0.37)  # ends with a shortened step: unequal steps in the history
        r = f.advance(1.0)
        runs[q] = (r.U_t, f.pos.copy(), f.nnewton, f.nquadratic_start, f.nsteps)
    (U_q, pos_q, it_q, nq, n), (U_l, pos_l, it_l, nl, _) = runs[True], runs[False]
    assert nl == 0 and nq >= n - 4, (nq, n)
    assert it_q < 0.95 * it_l, (it_q, it_l)  # (443 against 504 when written)
    assert np.abs(U_q - U_l).max() < 1e-9
    assert np.abs(pos_q - pos_l).max() < 1e-8 * COARSE.H
    # the weights: a shape moving as a quadratic in time is extrapolated exactly
    f = FlexibleFSI(COARSE, 2.0)
    rel, ang = f._root_relative(f.pos, f.theta, f.t)
    c0, c1, c2 = rel, 0.01 * np.ones_like(rel), -0.2 * np.ones_like(rel)
    shape = lambda t: c0 + c1 * t + c2 * t * t  # noqa: E731
    h2, h1, h = 0.03, 0.05, 0.02
    t0 = f.t
    f._prev2, f._prev2_dt = (shape(-h1 - h2), ang), h2
    f._prev, f._prev_dt = (shape(-h1), ang), h1
    f.pos, f.theta = _place(f, shape(0.0), ang, t0)
    f._rel_memo, f._nsince = None, 5
    _, start = f._predict(t0 + h, start=True)
    rel_s, _ = f._root_relative(start[0], start[1], t0 + h)
    assert np.abs(rel_s - shape(h)).max() < 1e-13


def _place(f, rel, ang, t):
    from flagenv.physics.fsi_state import place_hairs
    return place_hairs(f.params, f.topo, f.pos, rel, ang, t)


# --- rows of different rigidity (issue 13 §1) -------------------------------

FREE_COARSE = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8, mode="free", n_per_wavelength=32, n_per_hair=3)


def test_row_rigidity_options_and_state():
    """Fm_bottom: validated, equal rows collapse to the symmetric solver bit
    for bit, the lower row's elements get the lower row's EI, and states,
    set_Fm and with_height carry it."""
    with pytest.raises(ValueError, match="Fm_bottom"):
        FlexibleFSI(COARSE, 1.0, Fm_bottom=-1.0)
    with pytest.raises(ValueError, match="Fm_bottom"):
        FlexibleFSI(COARSE, 1.0, Fm_bottom=float("nan"))
    same = FlexibleFSI(COARSE, 1.0, Fm_bottom=1.0, steps_per_cycle=16)
    plain = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16)
    assert same.Fm_bottom is None
    assert np.array_equal(same.advance(0.5).U_t, plain.advance(0.5).U_t)
    f = FlexibleFSI(COARSE, 0.1, Fm_bottom=10.0, steps_per_cycle=16)
    lower = f.he_side == 1
    assert np.allclose(f.EI[~lower], bending_rigidity(COARSE, 0.1)) and np.allclose(f.EI[lower], bending_rigidity(COARSE, 10.0))
    f.advance(0.25)
    st = f.get_state()
    assert st.Fm_bottom == 10.0
    g = FlexibleFSI(COARSE, 0.1, steps_per_cycle=16)
    g.set_state(st)  # the state brings the lower row's rigidity with it
    assert g.Fm_bottom == 10.0 and np.array_equal(g.advance(0.25).U_t, f.advance(0.25).U_t)
    g.set_Fm(2.0)
    assert g.Fm == 2.0 and g.Fm_bottom is None and np.ndim(g.EI) == 0
    h = f.with_height(COARSE.H / 2, keep="EI")
    assert h.Fm == pytest.approx(0.1 / 8) and h.Fm_bottom == pytest.approx(10.0 / 8)


@pytest.mark.slow
def test_rows_of_different_rigidity_turn_with_mirror_symmetry():
    """A stiff upper row and a floppy lower row turn the free swimmer;
    swapping them keeps U and flips V and Ω (periodic gaits, to the state
    tolerance); equal rows give Ω = 0.  Measured (coarse mesh, 32 steps):
    U = 0.050365, V = ±0.0020709, Ω = ∓0.060350 rad/T."""
    runs = {ab: FlexibleFSI(FREE_COARSE, ab[0], Fm_bottom=ab[1], steps_per_cycle=32).cycle()
            for ab in ((0.01, 10.0), (10.0, 0.01), (1.0, 1.0))}
    a, b, s = runs[(0.01, 10.0)], runs[(10.0, 0.01)], runs[(1.0, 1.0)]
    assert abs(a.Omega) > 0.01, a.Omega
    assert a.U == pytest.approx(b.U, abs=1e-6)
    assert a.V == pytest.approx(-b.V, abs=1e-6) and a.Omega == pytest.approx(-b.Omega, abs=1e-6)
    assert abs(s.Omega) < 1e-8 and abs(s.V) < 1e-8


@pytest.mark.parametrize("domain", ["finite", "periodic"])
def test_compiled_crossing_check_matches_numpy_reference(domain):
    """The compiled crossing test gives the numpy reference's answer (the
    same first pair, or None) on shapes with and without crossings."""
    p = COARSE if domain == "finite" else COARSE.replace(domain="periodic")
    f = FlexibleFSI(p, 1.0, steps_per_cycle=16)
    rng = np.random.default_rng(11)
    hits = 0
    for scale in (0.0, 0.02, 0.05, 0.1, 0.2, 0.4) * 3:
        pos = f.pos.copy()
        pos[f.topo.n_flag:] += scale * p.H * rng.normal(size=(f.n_hn, 2))
        got, ref_ = f.find_crossing(pos), f._find_crossing_numpy(pos)
        assert got == ref_
        hits += got is not None
    assert hits >= 3  # the large perturbations do cross
