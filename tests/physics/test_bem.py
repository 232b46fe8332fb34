"""Validation of the rigid-hair BEM against closed-form Stokes solutions."""
import numpy as np
import pytest

from flagenv.physics import RigidBEM, SwimmerParams
from flagenv.physics.kernels import FreeSpaceKernel
from flagenv.physics.quadrature import single_layer_matrix

from .analytical import rotating_circle_flow, rotating_circle_torque, sheet_speed_spectral, taylor_sheet_series
from .tolerances import CIRCLE_MIN_ORDER, SPECTRAL_MATCH_RTOL, TAYLOR_SHEET_RTOL


def rotating_circle(n, a=0.3, Omega=1.3):
    """Closed polygon of n elements inscribed in a circle of radius a,
    rotating at Ω: returns torque on the fluid and the field velocity at
    r = 2a, 3a."""
    th = 2 * np.pi * np.arange(n) / n
    pos = a * np.stack([np.cos(th), np.sin(th)], axis=1)
    elems = np.stack([np.arange(n), (np.arange(n) + 1) % n], axis=1)
    A, B = pos[elems[:, 0]], pos[elems[:, 1]]
    ker = FreeSpaceKernel()
    G, _ = single_layer_matrix(pos, np.arange(n), A, B, elems, n, ker)
    u = Omega * np.stack([-pos[:, 1], pos[:, 0]], axis=1).ravel()
    # The single layer of a closed curve annihilates a normal traction (the
    # pressure mode): fix it with ∫ f·n ds = 0 through a bordered system.
    le = np.linalg.norm(B - A, axis=1)
    w = np.zeros(n)
    np.add.at(w, elems[:, 0], le / 2)
    np.add.at(w, elems[:, 1], le / 2)
    nrm = pos / a
    c = (w[:, None] * nrm).ravel()
    S = np.block([[G, c[:, None]], [c[None, :], np.zeros((1, 1))]])
    t = np.linalg.solve(S, np.append(u, 0.0))[:-1].reshape(n, 2)
    # torque ∫ r × f ds with linear r and f on each element (consistent mass)
    torque = 0.0
    for i, j in elems:
        L = np.linalg.norm(pos[j] - pos[i])
        for p, q, m in ((i, i, L / 3), (j, j, L / 3), (i, j, L / 6), (j, i, L / 6)):
            torque += m * (pos[p, 0] * t[q, 1] - pos[p, 1] * t[q, 0])
    r = np.array([2 * a, 3 * a])
    pts = np.stack([r * np.cos(0.3), r * np.sin(0.3)], axis=1)
    Gf, _ = single_layer_matrix(pts, -np.ones(2, int), A, B, elems, n, ker)
    uf = (Gf @ t.ravel()).reshape(-1, 2)
    u_theta = -uf[:, 0] * np.sin(0.3) + uf[:, 1] * np.cos(0.3)
    return torque, u_theta, rotating_circle_torque(a, Omega), rotating_circle_flow(a, Omega, r)


def test_rotating_circle_torque_and_flow_converge():
    errs_T, errs_u = [], []
    ns = [16, 32, 64, 128]
    for n in ns:
        T, u, T_ref, u_ref = rotating_circle(n)
        errs_T.append(abs(T - T_ref) / T_ref)
        errs_u.append(np.max(np.abs(u - u_ref) / u_ref))
    errs_T, errs_u = np.array(errs_T), np.array(errs_u)
    assert np.all(np.diff(errs_T) < 0) and np.all(np.diff(errs_u) < 0)
    order_T = np.polyfit(np.log(ns), np.log(errs_T), 1)[0]
    order_u = np.polyfit(np.log(ns), np.log(errs_u), 1)[0]
    assert -order_T >= CIRCLE_MIN_ORDER and -order_u >= CIRCLE_MIN_ORDER
    assert errs_T[-1] < 1e-3 and errs_u[-1] < 1e-3


def sheet(eps, n=64, mode="paper"):
    A = eps / (2 * np.pi)
    p = SwimmerParams(A=A, L=1, domain="periodic", mode=mode, n_per_wavelength=n, phases=2)
    return RigidBEM(p).cycle()


def test_taylor_sheet_small_amplitude():
    res = sheet(0.05)
    assert res.U < 0  # against the wave
    assert abs(-res.U / taylor_sheet_series(0.05) - 1) < TAYLOR_SHEET_RTOL
    assert res.power > 0


def test_periodic_sheet_matches_independent_spectral_solution():
    for eps in (0.1, 0.3):
        assert sheet(eps, n=128).U == pytest.approx(sheet_speed_spectral(eps), rel=SPECTRAL_MATCH_RTOL)


def test_sheet_converges_second_order_in_elements():
    ref = sheet_speed_spectral(0.3)
    ns = np.array([16, 32, 64])
    errs = np.array([abs(sheet(0.3, n).U - ref) for n in ns])
    order = -np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert order > 1.7


def test_free_mode_sheet_matches_paper_mode():
    # In the periodic domain, with the y-force balanced by symmetry, the free
    # and paper kinematics coincide, and V vanishes.
    a, b = sheet(0.2, 32), sheet(0.2, 32, mode="free")
    assert b.U == pytest.approx(a.U, rel=1e-9)
    assert abs(b.V) < 1e-10


def test_power_positive_and_finite_with_hairs():
    for mode in ("paper", "free"):
        p = SwimmerParams(A=0.05, L=1, H=0.125, Nm=8, mode=mode, n_per_wavelength=32, n_per_hair=2, phases=4)
        res = RigidBEM(p).cycle()
        assert np.all(res.power_t > 0)
        assert np.all(np.isfinite(res.U_t))


def test_free_mode_finite_is_force_and_torque_free():
    p = SwimmerParams(A=0.1, L=1.5, H=0.1, Nm=4, mode="free", n_per_wavelength=32, n_per_hair=2, phases=2)
    s = RigidBEM(p)
    ph = s.solve_phase(0.2)
    from flagenv.physics.geometry import mass_matrix

    M = mass_matrix(s.topo, ph.pos)
    F = np.array([np.sum(M @ ph.traction[:, 0]), np.sum(M @ ph.traction[:, 1])])
    c = s.center(ph.pos)
    torque = (M @ (ph.pos[:, 0] - c[0])) @ ph.traction[:, 1] - (M @ (ph.pos[:, 1] - c[1])) @ ph.traction[:, 0]
    scale = np.abs(M @ ph.traction).sum()
    assert np.all(np.abs(F) < 1e-10 * scale) and abs(torque) < 1e-10 * scale


def test_field_velocity_matches_no_slip_near_the_body():
    p = SwimmerParams(A=0.05, L=1, n_per_wavelength=64, phases=1)
    s = RigidBEM(p)
    ph = s.solve_phase(0.0)
    # at the midpoint of an element the flow equals the interpolated body velocity
    i = 20
    mid = 0.5 * (ph.pos[i] + ph.pos[i + 1])
    h = np.linalg.norm(ph.pos[i + 1] - ph.pos[i])
    # the single layer is continuous across the body; its normal derivative
    # jumps with the traction, so average the two sides
    u = s.field_velocity(ph, mid[None, :] + np.array([[0.0, 0.05 * h], [0.0, -0.05 * h]]))
    expect = 0.5 * (ph.vel[i] + ph.vel[i + 1])
    assert np.allclose(u.mean(axis=0), expect, atol=1e-3 * np.abs(ph.vel).max())
    # force- and torque-free (free mode): the disturbance decays like 1/r
    # (paper mode leaves a net y-force, whose 2D flow grows like ln r)
    sf = RigidBEM(p.replace(mode="free"))
    phf = sf.solve_phase(0.0)
    far = [np.abs(sf.field_velocity(phf, np.array([[0.5, y]]))).max() for y in (10.0, 20.0)]
    assert far[1] < 0.6 * far[0] and far[0] < 0.01 * np.abs(phf.vel).max()


def test_no_degenerate_scale_near_L_4():
    # With -ln(R/λ), a flagellum of L* ≈ 4 sits on the single layer's
    # degenerate scale (capacity L/4 = 1) and U jumps; the default
    # log_length keeps U(L) smooth and monotone.
    Ls = [3.0, 3.5, 4.0, 4.5, 5.0]
    us = [RigidBEM(SwimmerParams(A=0.05, L=L, phases=8, n_per_wavelength=32)).cycle().U for L in Ls]
    assert np.all(np.diff(us) < 0)
    assert np.all(np.abs(np.diff(us, 2)) < 0.5 * np.abs(np.diff(us)).max())


def test_free_mode_does_not_depend_on_log_length():
    base = SwimmerParams(A=0.08, L=1.0, H=0.1, Nm=8, mode="free", n_per_wavelength=32, n_per_hair=2, phases=2)
    u1 = RigidBEM(base).cycle().U
    u2 = RigidBEM(base.replace(log_length=100.0)).cycle().U
    assert u2 == pytest.approx(u1, rel=1e-9)


def test_phase_cache_repeats_a_cycle_with_solves_only():
    p = SwimmerParams(A=0.05, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=3, phases=4)
    s = RigidBEM(p)
    first = s.cycle()
    second = s.cycle()
    assert second.U == first.U and second.power == first.power
    assert second.counters["nlu"] == first.counters["nlu"] == 4
    assert second.counters["nsolve"] == 8
    uncached = RigidBEM(p, cache_phases=False)
    uncached.cycle()
    assert uncached.cycle().counters["nlu"] == 8
