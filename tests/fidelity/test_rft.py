"""Resistive-force theory: the time-resolved solver against the paper's
closed-form small-amplitude average (Eqs. (5)-(6)), its convergence, sign
conventions, power, input checks, and the qualitative trend of the BEM."""
from __future__ import annotations

import math

import numpy as np
import pytest

from flagenv.physics import RigidBEM, SwimmerParams
from flagenv.physics.bem import CycleResult
from flagenv.physics.geometry import mass_matrix
from flagenv.fidelity.rft import (
    CN_FLAGELLUM,
    CT_FLAGELLUM,
    RFTSolver,
    gray_hancock_coefficients,
    rft_small_amplitude,
)

TAYLOR_POWER_PER_LENGTH = 16.0 * math.pi**3  # 2μω²k per A² per λ, with k = ω = 2π


def rel_err(a: float, b: float) -> float:
    return abs(a / b - 1.0)


# -- the closed form, Eqs. (5)-(6) -------------------------------------------
def test_eq5_smooth_is_taylor_sheet_for_ratio_two():
    for A in (0.01, 0.05, 0.1):
        r = rft_small_amplitude(A, 0.0, 0)
        assert r["U"] == pytest.approx(-2.0 * math.pi**2 * A**2, rel=1e-14)  # -½kωA²
        assert r["U_star"] == pytest.approx(1.0, rel=1e-14)


def test_eq5_and_eq6_agree_and_reverse_at_H_rev():
    for ratio in (1.5, 2.0, 3.0):
        Ct = 1.3
        r = rft_small_amplitude(0.05, 0.1, 8, Ct_f=Ct, Cn_f=ratio * Ct)
        assert r["U"] / r["U_f"] == pytest.approx(r["U_star"], rel=1e-13)
        assert rft_small_amplitude(0.05, 0.0, 0, Ct_f=Ct, Cn_f=ratio * Ct)["U_star"] == pytest.approx(ratio - 1.0)
    # default coefficients: H*Nm = (Cn-Ct)/(2(Cn-Ct)) = 1/2 at reversal
    r = rft_small_amplitude(0.05, 0.1, 16)
    assert r["H_rev"] == pytest.approx(1.0 / 32.0, rel=1e-14)
    at = rft_small_amplitude(0.05, r["H_rev"], 16)
    assert abs(at["U"]) < 1e-15
    assert rft_small_amplitude(0.05, 0.9 * r["H_rev"], 16)["U"] < 0 < rft_small_amplitude(0.05, 1.1 * r["H_rev"], 16)["U"]


def test_eq6_depends_on_H_and_Nm_only_through_their_product():
    """The paper's criticism of Eq. (6): H* and Nm collapse into H*·Nm."""
    for hn in (0.125, 0.25, 0.5, 1.0):
        vals = [rft_small_amplitude(0.05, hn / nm, nm)["U_star"] for nm in (2, 4, 8, 16, 32)]
        assert np.ptp(vals) < 1e-13
    # and it does depend on the product
    assert rft_small_amplitude(0.05, 1 / 32, 8)["U_star"] != pytest.approx(rft_small_amplitude(0.05, 1 / 16, 8)["U_star"])


def test_time_resolved_rft_inherits_the_HNm_collapse_at_small_amplitude():
    """The collapse is a property of local drag, not of the linearisation:
    at small A the time-resolved solver gives the same U for equal H*·Nm."""
    Us = []
    for H, Nm in ((1 / 16, 4), (1 / 32, 8), (1 / 64, 16)):
        p = SwimmerParams(A=0.005, L=1.0, H=H, Nm=Nm, n_per_wavelength=64, n_per_hair=2, phases=8)
        Us.append(RFTSolver(p).cycle().U)
    assert np.ptp(Us) < 1e-6 * abs(np.mean(Us))


# -- the time-resolved solver tends to Eq. (5) --------------------------------
@pytest.mark.parametrize("H,Nm", [(0.0, 0), (1 / 16, 4), (0.1, 8)])
def test_rft_tends_to_eq5_as_amplitude_vanishes(H, Nm):
    errs = []
    for A in (0.04, 0.02, 0.01, 0.005, 0.0025):
        p = SwimmerParams(A=A, L=1.0, H=H, Nm=Nm, n_per_wavelength=256, n_per_hair=2, phases=8)
        errs.append(rel_err(RFTSolver(p).cycle().U, rft_small_amplitude(A, H, Nm)["U"]))
    assert all(e2 < e1 for e1, e2 in zip(errs, errs[1:])), errs
    # the O(A²) part shrinks by ~4 per halving until the mesh floor (~3e-4 at 256/λ)
    assert errs[0] / errs[1] > 3.0, errs
    assert errs[-1] < 1e-3, errs
    # and U* = U/U_smooth of the time-resolved solver tends to Eq. (6)
    A = 0.0025
    p = SwimmerParams(A=A, L=1.0, H=H, Nm=Nm, n_per_wavelength=256, n_per_hair=2, phases=8)
    U_star = RFTSolver(p).cycle().U / RFTSolver(p.smooth()).cycle().U
    assert U_star == pytest.approx(rft_small_amplitude(A, H, Nm)["U_star"], rel=1e-3, abs=1e-4)


def test_rft_mesh_convergence_is_second_order():
    """At vanishing A the remaining error against Eq. (5) is the chord
    approximation of the flagellum, O(h²)."""
    A, H, Nm = 1e-3, 1 / 16, 4
    target = rft_small_amplitude(A, H, Nm)["U"]
    errs = []
    for n in (32, 64, 128, 256):
        p = SwimmerParams(A=A, L=1.0, H=H, Nm=Nm, n_per_wavelength=n, n_per_hair=1, phases=4)
        errs.append(rel_err(RFTSolver(p).cycle().U, target))
    ratios = [e1 / e2 for e1, e2 in zip(errs, errs[1:])]
    assert all(3.5 < r < 4.5 for r in ratios), (errs, ratios)


def test_rft_phase_average_converges_spectrally():
    """Free mode, L* = 1.25: U(t), V(t), Ω(t) are rich periodic functions;
    the equally spaced phase mean converges spectrally."""
    base = dict(A=0.05, L=1.25, H=1 / 16, Nm=4, mode="free", n_per_wavelength=64, n_per_hair=2)
    ref = RFTSolver(SwimmerParams(**base, phases=64)).cycle()
    assert np.ptp(ref.U_t) > 0.1 * abs(ref.U)  # the phase really matters here
    errs = [abs(RFTSolver(SwimmerParams(**base, phases=P)).cycle().U - ref.U) for P in (2, 4, 8, 16)]
    assert all(e2 < e1 for e1, e2 in zip(errs, errs[1:])), errs
    assert errs[-1] < 1e-10 * abs(ref.U), errs


def test_rft_paper_mode_phase_refinement_reaches_eq5():
    """Paper mode with L* = 1.25 (not a whole wavelength): U(t) varies at
    O(A²) with the phase, but the cycle mean still tends to Eq. (5)."""
    A, H, Nm = 0.002, 1 / 16, 4
    target = rft_small_amplitude(A, H, Nm)["U"]
    Ps = {P: RFTSolver(SwimmerParams(A=A, L=1.25, H=H, Nm=Nm, n_per_wavelength=256, n_per_hair=1, phases=P)).cycle() for P in (3, 6, 12)}
    assert np.ptp(Ps[12].U_t) > 0.05 * abs(target)
    for res in Ps.values():
        assert rel_err(res.U, target) < 5e-4
    assert abs(Ps[12].U - Ps[6].U) < 1e-6 * abs(target)


# -- signs, scaling, power ---------------------------------------------------
@pytest.mark.parametrize("mode", ["paper", "free"])
@pytest.mark.parametrize("domain", ["finite", "periodic"])
def test_smooth_flagellum_swims_against_the_wave(mode, domain):
    p = SwimmerParams(A=0.05, L=2.0, mode=mode, domain=domain, n_per_wavelength=64, phases=8)
    res = RFTSolver(p).cycle()
    assert isinstance(res, CycleResult)
    assert res.U < 0
    assert res.U_t.shape == (8,) and np.all(np.isfinite(res.U_t))
    assert res.counters["nsolve"] == 8


def test_isotropic_drag_does_not_swim():
    """RFT propulsion needs drag anisotropy: Cn = Ct gives U = 0 exactly."""
    p = SwimmerParams(A=0.1, L=1.0, n_per_wavelength=64, phases=8)
    res = RFTSolver(p, Cn_over_Ct=1.0).cycle()
    assert abs(res.U) < 1e-14
    assert rft_small_amplitude(0.1, 0.0, 0, Ct_f=1.0, Cn_f=1.0)["U"] == 0.0


def test_U_scales_as_A_squared():
    """U = c A² (1 + O(A²)): the ratio U(2A)/U(A) tends to 4, and its
    deviation from 4 shrinks ~4× per halving of A."""
    Us = {}
    for A in (0.005, 0.01, 0.02, 0.04):
        p = SwimmerParams(A=A, L=1.0, H=0.1, Nm=8, n_per_wavelength=64, n_per_hair=2, phases=8)
        Us[A] = RFTSolver(p).cycle().U
    dev = [abs(Us[2 * A] / Us[A] - 4.0) for A in (0.02, 0.01, 0.005)]
    assert dev[-1] < 0.02
    assert dev[0] / dev[1] > 3.0 and dev[1] / dev[2] > 3.0, dev


def test_hairs_reverse_the_swimmer_beyond_H_rev():
    Nm = 8
    H_rev = rft_small_amplitude(0.02, 0.1, Nm)["H_rev"]  # 1/16 with the defaults
    assert H_rev == pytest.approx(1 / 16)
    below = RFTSolver(SwimmerParams(A=0.02, H=0.8 * H_rev, Nm=Nm, n_per_wavelength=64, n_per_hair=2, phases=8)).cycle()
    above = RFTSolver(SwimmerParams(A=0.02, H=1.2 * H_rev, Nm=Nm, n_per_wavelength=64, n_per_hair=2, phases=8)).cycle()
    assert below.U < 0 < above.U


@pytest.mark.parametrize("mode", ["paper", "free"])
def test_power_positive_and_smooth_limit_is_taylor(mode):
    p = SwimmerParams(A=0.05, L=1.5, H=0.1, Nm=8, mode=mode, n_per_wavelength=64, n_per_hair=2, phases=8)
    res = RFTSolver(p).cycle()
    assert np.all(res.power_t > 0)
    # smooth, small amplitude: P = ½ Cn ω² A² L = 2μω²kA² L (Taylor's two-sided
    # sheet).  In free mode a finite flagellum heaves and pitches and so
    # dissipates less; the periodic free sheet cannot pitch and gets Taylor.
    A = 0.004
    domain = "finite" if mode == "paper" else "periodic"
    ps = SwimmerParams(A=A, L=1.0, mode=mode, domain=domain, n_per_wavelength=128, phases=8)
    assert RFTSolver(ps).cycle().power == pytest.approx(TAYLOR_POWER_PER_LENGTH * A**2, rel=2e-3)
    if mode == "free":
        pf = SwimmerParams(A=A, L=1.0, mode="free", n_per_wavelength=128, phases=8)
        assert 0 < RFTSolver(pf).cycle().power < TAYLOR_POWER_PER_LENGTH * A**2


def test_phase_solution_is_force_and_torque_free():
    p = SwimmerParams(A=0.1, L=1.3, H=0.1, Nm=8, mode="free", n_per_wavelength=64, n_per_hair=3, phases=4)
    s = RFTSolver(p)
    ph = s.solve_phase(0.3)
    M = mass_matrix(s.topo, ph.pos)
    F = np.array([np.sum(M @ ph.traction[:, 0]), np.sum(M @ ph.traction[:, 1])])
    # torque about the origin from the linearly interpolated traction
    fw = np.stack([M @ ph.traction[:, 0], M @ ph.traction[:, 1]], axis=1)
    # fw are nodal weights of ∫N f; torque needs ∫ x × f, exact for linear x, f:
    a, b = s.topo.elems[:, 0], s.topo.elems[:, 1]
    xa, xb, fa, fb = ph.pos[a], ph.pos[b], ph.traction[a], ph.traction[b]
    le = np.linalg.norm(xb - xa, axis=1)
    cross = lambda x, f: x[:, 0] * f[:, 1] - x[:, 1] * f[:, 0]
    torque = np.sum(le * (cross(xa, fa) / 3 + cross(xb, fb) / 3 + cross(xa, fb) / 6 + cross(xb, fa) / 6))
    scale = np.abs(fw).sum()
    assert np.all(np.abs(F) < 1e-12 * scale)
    assert abs(torque) < 1e-12 * scale
    # the power from the tractions equals the solver's power
    P = float(ph.traction[:, 0] @ (M @ ph.vel[:, 0]) + ph.traction[:, 1] @ (M @ ph.vel[:, 1]))
    assert P == pytest.approx(ph.power, rel=1e-10)


def test_same_mesh_as_bem():
    p = SwimmerParams(A=0.05, L=1.0, H=0.1, Nm=8, n_per_wavelength=32, n_per_hair=2, phases=4)
    r, b = RFTSolver(p), RigidBEM(p)
    assert r.topo.n_nodes == b.topo.n_nodes
    assert np.array_equal(r.topo.elems, b.topo.elems)
    assert int(r.elem_is_hair.sum()) == p.n_hairs * 2 * p.n_per_hair


def test_default_coefficients_and_gray_hancock():
    assert CN_FLAGELLUM == pytest.approx(8.0 * math.pi)  # 4μk
    assert CN_FLAGELLUM / CT_FLAGELLUM == pytest.approx(2.0)
    s = RFTSolver(SwimmerParams(H=0.1, Nm=8), Cn_over_Ct=1.8, Ct=2.0, hair_Cn_over_Ct=1.5, hair_Ct=3.0)
    assert s.coefficients == pytest.approx({"Ct_f": 2.0, "Cn_f": 3.6, "Ct_m": 3.0, "Cn_m": 4.5})
    Ct, Cn = gray_hancock_coefficients(radius=0.002, length=1.0)
    L = math.log(2.0 / 0.002)
    assert Ct == pytest.approx(2 * math.pi / (L - 0.5)) and Cn == pytest.approx(4 * math.pi / (L + 0.5))
    assert 1.5 < Cn / Ct < 2.0  # tends to 2 only as the log grows


def test_only_ratios_enter_the_velocity():
    p = SwimmerParams(A=0.05, H=0.1, Nm=8, n_per_wavelength=64, n_per_hair=2, phases=8)
    a = RFTSolver(p).cycle()
    b = RFTSolver(p, Ct=3.0 * CT_FLAGELLUM, hair_Ct=3.0 * CT_FLAGELLUM).cycle()
    assert b.U == pytest.approx(a.U, rel=1e-12)
    assert b.power == pytest.approx(3.0 * a.power, rel=1e-12)


# -- bad input ---------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs,name",
    [
        ({"Cn_over_Ct": 0.0}, "Cn_over_Ct"),
        ({"Cn_over_Ct": -2.0}, "Cn_over_Ct"),
        ({"Cn_over_Ct": float("nan")}, "Cn_over_Ct"),
        ({"Cn_over_Ct": "2"}, "Cn_over_Ct"),
        ({"Ct": float("inf")}, "Ct"),
        ({"hair_Ct": 0.0}, "hair_Ct"),
        ({"hair_Cn_over_Ct": -1.0}, "hair_Cn_over_Ct"),
        ({"Fm": 2.0}, "Fm"),
    ],
)
def test_bad_solver_input_raises_naming_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        RFTSolver(SwimmerParams(H=0.1, Nm=8), **kwargs)


def test_bad_params_type_raises():
    with pytest.raises(ValueError, match="params"):
        RFTSolver({"A": 0.05})


@pytest.mark.parametrize(
    "args,kwargs,name",
    [
        ((0.0, 0.1, 8), {}, "A"),
        ((float("nan"), 0.1, 8), {}, "A"),
        ((0.05, -0.1, 8), {}, "H"),
        ((0.05, 0.1, -1), {}, "Nm"),
        ((0.05, 0.1, 8), {"Cn_m": 0.0}, "Cn_m"),
        ((0.05, 0.1, 8), {"Ct_f": float("inf")}, "Ct_f"),
    ],
)
def test_bad_closed_form_input_raises_naming_the_parameter(args, kwargs, name):
    with pytest.raises(ValueError, match=name):
        rft_small_amplitude(*args, **kwargs)


def test_gray_hancock_rejects_fat_filament():
    with pytest.raises(ValueError, match="radius"):
        gray_hancock_coefficients(radius=2.0, length=1.0)


# -- against the BEM, qualitatively -------------------------------------------
def test_rft_reversed_speed_is_capped_below_the_smooth_speed():
    """As H*·Nm → ∞ Eq. (6) tends to -(Cn_m - Ct_m)/Cn_m (= -1/2 with the
    defaults) from above: local drag can reverse the swimmer but never make
    it swim with the wave faster than the smooth one swims against it."""
    cap = -(1.0 - 1.0 / 2.0)
    vals = [rft_small_amplitude(0.05, hn / 16, 16)["U_star"] for hn in (0.5, 1, 2, 4, 16, 256, 1e6)]
    assert all(v2 < v1 for v1, v2 in zip(vals, vals[1:]))
    assert all(v > cap for v in vals)
    assert vals[-1] == pytest.approx(cap, abs=1e-5)


def test_rft_and_bem_both_reverse_for_tall_dense_hairs():
    """Nm = 16: both the RFT and the (coarse) BEM swim against the wave when
    smooth and with the wave at H* = 3/16.  The BEM's reversal is much
    stronger (U* ≈ -2.5 at this resolution) than local drag allows
    (U* > -1/2, see above): RFT misses the hairs' collective sweeping."""
    res = {}
    for H in (0.0, 3 / 16):
        p = SwimmerParams(A=0.05, L=1.0, H=H, Nm=16 if H else 0, n_per_wavelength=32, n_per_hair=5, phases=8)
        res[H] = (RFTSolver(p).cycle().U, RigidBEM(p).cycle().U)
    (rft0, bem0), (rft1, bem1) = res[0.0], res[3 / 16]
    assert rft0 < 0 and bem0 < 0
    assert rft1 > 0 and bem1 > 0
    assert -0.5 < rft1 / rft0 < 0
    assert bem1 / bem0 < rft1 / rft0
