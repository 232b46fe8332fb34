"""Channel walls (issue 12): the swimmer between two no-slip walls.

The far field is ``closed`` (no net flux, a pressure drop across the
swimmer) unless a test says otherwise.  References: Faxén's cylinder series,
the sheet beside walls (small amplitude, spectral, lubrication), all in
``analytical.py``; free space as W → ∞; the symmetries of the beat.
"""
import math
import types

import numpy as np
import pytest

from flagenv.physics import RigidBEM, SwimmerParams
from flagenv.physics.channel import ChannelBEM, _interleave_mass
from flagenv.physics.geometry import mass_matrix

from .analytical import (faxen_cylinder_drag, sheet_speed_gap_spectral, sheet_speed_lubrication,
                         sheet_speed_walls_small_amplitude)
from .tolerances import (CHANNEL_CONSTANT_RTOL, CHANNEL_FLUX_RTOL, CHANNEL_PROXY_RTOL, CHANNEL_SYMMETRY_ATOL,
                         FAXEN_RTOL, LUBRICATION_RTOL, SHEET_WALL_SPECTRAL_RTOL)

HAIRY = SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=8, n_per_hair=4, mode="free", n_per_wavelength=32, phases=4)
SMOOTH = SwimmerParams(A=0.05, L=1.0, mode="free", n_per_wavelength=32, phases=8)


# -- the far field and the kernel's constant -----------------------------------
@pytest.mark.parametrize("method", ["direct", "proxy"])
def test_answer_does_not_depend_on_the_kernel_constant(method):
    # the constant in K_xx multiplies the net x-force of all densities, which
    # the solver holds at zero (multiplier u0): U, V, Ω, Q, Δp are unchanged
    out = []
    for C in (0.0, 4.0, -30.0):
        ph = ChannelBEM(HAIRY, W=2.0, y0=0.3, theta=0.1, method=method, kernel_constant=C).solve_phase(0.15)
        out.append(np.array([ph.U, ph.V, ph.Omega, ph.dp]))
    for o in out[1:]:
        assert np.allclose(o, out[0], rtol=CHANNEL_CONSTANT_RTOL, atol=CHANNEL_CONSTANT_RTOL * np.abs(out[0]).max())


def test_proxy_matches_the_direct_schur_complement():
    for y0, theta in ((0.0, 0.0), (0.3, 0.2)):
        d = ChannelBEM(HAIRY, W=2.0, y0=y0, theta=theta, method="direct").cycle()
        p = ChannelBEM(HAIRY, W=2.0, y0=y0, theta=theta, method="proxy").cycle()
        for a, b in ((d.U, p.U), (d.V, p.V), (d.Omega, p.Omega)):
            assert abs(a - b) < CHANNEL_PROXY_RTOL * abs(d.U)


def test_auto_falls_back_to_direct_near_a_wall():
    s = ChannelBEM(SMOOTH, W=0.5, y0=0.1)  # gap 0.1 λ: the proxy would need too many points
    assert s.method == "direct"
    assert ChannelBEM(SMOOTH, W=2.0).method == "proxy"


def _section_flux(s, ph, x, n=24):
    """∫ u_x dy across the channel at abscissa x (Gauss-Legendre) of the
    computed lab-frame field, Poiseuille part included: a flux measured from
    the densities, independent of the reciprocal-theorem weights the solve uses."""
    g, w = np.polynomial.legendre.leggauss(n)
    y = s.y_c + 0.5 * s.W * g
    u = s.field_velocity(ph, np.stack([np.full(n, x), y], axis=1))
    return 0.5 * s.W * float(w @ u[:, 0])


def _sections(s):
    """Abscissae [λ] of three cross-sections clear of the swimmer: just
    ahead, just behind, and half a cell away (the coarsest wall elements)."""
    x_lo, x_hi = s.envelope[:2]
    return (x_hi + 0.3, x_lo - 0.5, x_hi + 0.5 * s.cell_length - 0.5 * (x_hi - x_lo))


# the closed channel's leak through a section, relative to the ring's flux:
# measured 2e-5 .. 5e-5 (the same 2e-7 .. 5e-7 λ²/T the ring's sections miss
# its formula flux by: the wall mesh, coarsest half a cell away)
CLOSED_LEAK_RTOL = 1e-4


def test_flux_formula_matches_the_flow_through_a_section():
    # the ring (periodic far field, Δ = 0) carries a real flux: the
    # reciprocal-theorem Q against the field's flow through three sections
    s = ChannelBEM(HAIRY, W=2.0, y0=0.3, method="direct", far_field="periodic")
    ph = s.solve_phase(0.2)
    assert ph.dp == 0.0
    for x in _sections(s):
        assert _section_flux(s, ph, x) == pytest.approx(ph.Q, rel=CHANNEL_FLUX_RTOL)
    assert abs(ph.u0) < 1e-6 * np.abs(ph.vel).max()  # the zero-net-force row costs nothing


def test_closed_channel_carries_no_flux_through_a_section():
    # Closed ends: Q = 0 is what the far-field row imposes (through the same
    # weights ph.Q is computed with), so the leak is measured from the field
    # instead, across three sections, against the open ring's flux measured
    # the same way (the ring of the same cell: what the swimmer pumps when
    # nothing holds it back).  Measured: ring 1.09e-2 λ²/T, closed 2e-7 ..
    # 5.3e-7 λ²/T (2e-5 .. 5e-5 of the ring's).
    kw = dict(W=2.0, y0=0.3, method="direct")
    ring_s = ChannelBEM(HAIRY, far_field="periodic", **kw)
    ring = ring_s.solve_phase(0.2)
    closed_s = ChannelBEM(HAIRY, **kw)
    closed = closed_s.solve_phase(0.2)
    assert closed_s.cell_length == ring_s.cell_length
    q_ring = np.array([_section_flux(ring_s, ring, x) for x in _sections(ring_s)])
    assert np.all(np.abs(q_ring) > 1e-3)  # the swimmer pumps: something to hold back
    bound = CLOSED_LEAK_RTOL * np.abs(q_ring).min()
    leak = np.array([_section_flux(closed_s, closed, x) for x in _sections(closed_s)])
    assert np.all(np.abs(leak) < bound), (leak, bound)
    assert closed.dp != 0.0  # the swimmer holds a pressure drop instead
    # the measurement resolves a leak of this size: an open channel 1000 λ
    # long between reservoirs lets through Q = 7.7e-5 λ²/T (7e-3 of the
    # ring's, 70 times the bound), and the sections see it to 5e-7
    open_s = ChannelBEM(HAIRY, far_field="open", channel_length=1000.0, **kw)
    opened = open_s.solve_phase(0.2)
    q_open = np.array([_section_flux(open_s, opened, x) for x in _sections(open_s)])
    assert np.all(np.abs(q_open) > 10 * bound)
    assert np.allclose(q_open, opened.Q, rtol=0.0, atol=bound)


def test_open_ends_without_the_row_the_walls_carry_no_net_force():
    # The ring channel (periodic far field): solved without the zero-net-force
    # row, the walls' net x-force comes out ~0 by itself, and U is the same.
    for cell in (7.0, 9.0):
        a = ChannelBEM(HAIRY, W=2.0, y0=0.3, method="direct", far_field="periodic", cell_length=cell,
                       net_force_row=False).solve_phase(0.1)
        b = ChannelBEM(HAIRY, W=2.0, y0=0.3, method="direct", far_field="periodic", cell_length=cell).solve_phase(0.1)
        per_wall = np.abs(a.wall_force[:, 0]).max()
        assert abs(a.wall_force[:, 0].sum()) < 1e-3 * per_wall
        assert b.U == pytest.approx(a.U, rel=1e-9)


@pytest.mark.parametrize("params, kw", [
    (HAIRY, dict(y0=0.3)),  # closed ends: the swimmer holds Δ ≠ 0, Q = 0
    (HAIRY, dict(y0=0.3, far_field="open", channel_length=30.0)),  # Δ and Q both ≠ 0
    (HAIRY.replace(mode="paper"), dict(y0=0.2, theta=0.2)),  # an unbalanced swimmer x-force
    (HAIRY, dict(y0=0.3, far_field="periodic")),  # the ring: Δ = 0
], ids=["closed", "open", "paper-turned", "ring"])
def test_wall_force_balances_the_pressure_drop(params, kw):
    # x-momentum over the cell (f: force on the fluid): walls + swimmer + the
    # ends' pressures p(-ℓ/2)W - p(ℓ/2)W = Δ·W sum to zero, so the walls'
    # net x-force is -Δ·W - F_x.  The densities alone carry -F_x (the
    # zero-net-force row); the Poiseuille part's shear -μ G W/2 per length on
    # each wall, G = Δ/ℓ, carries the -Δ·W.  (Before it was added:
    # -4e-16 against 0.231 at the closed case.)
    s = ChannelBEM(params, W=2.0, method="direct", **kw)
    ph = s.solve_phase(0.2)
    F_s = (mass_matrix(s.topo, ph.pos) @ ph.traction).sum(axis=0)  # the swimmer's force on the fluid
    net = ph.wall_force[:, 0].sum()
    scale = abs(ph.dp) * s.W + abs(F_s[0]) + np.abs(ph.wall_force[:, 0]).max()
    assert net == pytest.approx(-ph.dp * s.W - F_s[0], abs=1e-9 * scale)
    if kw.get("far_field") != "periodic":
        assert abs(ph.dp * s.W) > 0.1 * np.abs(ph.wall_force[:, 0]).max()  # Δ·W is not lost in the sum
    # The shear's sign and size, independently of that sum: half a cell
    # from the swimmer its disturbance has decayed (e^-4.21|x|/W), and the
    # walls' total traction there (density + Poiseuille, mean of the two
    # walls) is the wall shear of a Poiseuille flow of the flux Q that
    # passes, -6 μ Q/W²: zero for closed ends, where the density's far
    # traction alone is +μ G W/2.  Measured: within 6e-4 (closed, ring),
    # 8e-4 (open) and 8e-3 (paper mode, turned: larger forces) of the larger
    # of μ G W/2 and 6 μ |Q|/W²; a wrong sign would miss by 2.
    x = s.walls.x
    x_mid = 0.5 * (s.envelope[0] + s.envelope[1])
    far = np.argmax(np.abs((x - x_mid + 0.5 * s.cell_length) % s.cell_length - 0.5 * s.cell_length))
    total = ph.wall_traction[[far, s.walls.n_x + far], 0] + s.scene.poiseuille_wall_traction(ph.dp)[:, 0]
    shear_Q = -6.0 * ph.Q / s.W**2
    tol = 2e-2 * max(abs(ph.dp) * s.W / (2 * s.cell_length), abs(shear_Q))
    assert abs(total.mean() - shear_Q) < tol, (total, shear_Q, tol)


def test_open_channel_of_length_l_matches_the_ring_of_length_l():
    # An open channel of length ℓ_ch between equal-pressure reservoirs, in a
    # short cell with the outer Poiseuille resistance, is the bare periodic
    # cell of length ℓ_ch: the far-field model, checked end to end.
    long_cell = 13.0
    ring = ChannelBEM(SMOOTH, W=2.0, y0=0.2, far_field="periodic", cell_length=long_cell).cycle()
    opened = ChannelBEM(SMOOTH, W=2.0, y0=0.2, far_field="open", channel_length=long_cell).cycle()
    assert opened.U == pytest.approx(ring.U, rel=1e-5)
    assert opened.Q == pytest.approx(ring.Q, rel=1e-4)
    closed = ChannelBEM(SMOOTH, W=2.0, y0=0.2).cycle()
    assert abs(closed.Q) < 1e-14 and ring.Q != 0.0
    # a long open channel tends to the closed one, its flux like 1/ℓ_ch
    q = [ChannelBEM(SMOOTH, W=2.0, y0=0.2, far_field="open", channel_length=L).cycle().Q for L in (100.0, 200.0)]
    assert q[1] / q[0] == pytest.approx(0.5, rel=0.05)


# -- validation against classical results ---------------------------------------
# The scene the cylinder is towed through: ChannelBEM's own walls at their
# defaults (mesh, cell, factorised block with u0 and c_k) for W = 2l = 2,
# built round a small swimmer whose shadow covers the cylinder (|x| ≤ 0.3 <
# L/2): 16 wall elements per λ there, graded beyond (32 per λ moves the drag
# by < 1e-5 relative).
CYLINDER_SCENE = SwimmerParams(A=0.05, L=1.0, mode="free", n_per_wavelength=32, phases=1)


def cylinder_scene(far_field="closed"):
    return ChannelBEM(CYLINDER_SCENE, W=2.0, method="direct", far_field=far_field)


def cylinder_drag(scene, s, n, operator="system"):
    """F/(μU) per depth on a circle of radius a = s·l (l = W/2 = 1) towed at
    U = 1 along the centre line of ``scene`` (a ChannelBEM; walls at rest,
    lab frame), and its y-force.

    Shared with the swimmer's solve: ``scene.system(pos)``, the matrix
    ``solve_state`` factorises (direct method) -- the Schur complement of the
    package's walls (net-force row and u0, the walls' c_k), the Poiseuille
    column g(y) and the far-field row (closed: Q = 0 through the
    ``_flux_weights`` moments) -- built for the cylinder's nodes by putting
    its topology in the scene.  Not shared: the swimmer's geometry and
    clearance-sized wall mesh (the scene's is built round CYLINDER_SCENE), its
    rigid-mode columns and force/torque-free rows (dropped: the cylinder is
    towed, not free), the proxy, and two rows of the test's own: the
    prescribed U = 1 and the closed curve's pressure null mode (a uniform
    normal traction on a closed curve makes no flow; its multiplier π and
    ∫ f·n ds = 0).  operator="single_layer" takes ``scene.single_layer``
    instead (the FSI's operator, Δ eliminated by the same far-field row)."""
    a = s * 0.5 * scene.W
    th = 2 * np.pi * np.arange(n) / n
    pos = a * np.stack([np.cos(th), np.sin(th)], axis=1)  # lab frame, centred at (0, y_c = 0)
    elems = np.stack([np.arange(n), (np.arange(n) + 1) % n], axis=1)
    scene.topo = types.SimpleNamespace(elems=elems, elem_shift=np.zeros((n, 2)), n_nodes=n,
                                       flag_nodes=np.arange(n))
    M = mass_matrix(scene.topo, pos)
    if operator == "system":
        A_sys, R, _, _, _ = scene.system(pos)
        keep = np.r_[0:2 * n, 2 * n + R.shape[1]:A_sys.shape[0]]  # tractions and Δ; no rigid modes
        A_body = A_sys[np.ix_(keep, keep)]
    else:
        A_body = scene.single_layer(pos + np.array([0.5 * CYLINDER_SCENE.L, 0.0]))  # it takes body-frame nodes
    m = A_body.shape[0]
    A = np.zeros((m + 1, m + 1))
    A[:m, :m] = A_body
    nrm = pos / a
    A[0:2 * n:2, m], A[1:2 * n:2, m] = nrm[:, 0], nrm[:, 1]
    A[m, :2 * n] = _interleave_mass(M, v_x=nrm[:, 0], v_y=nrm[:, 1])
    rhs = np.zeros(m + 1)
    rhs[0:2 * n:2] = 1.0  # the body moves at U = 1 along the channel; the walls are at rest
    f = np.linalg.solve(A, rhs)[:2 * n].reshape(-1, 2)
    return float(np.sum(M @ f[:, 0])), float(np.sum(M @ f[:, 1]))


def test_cylinder_between_plates_matches_faxen():
    # Faxén's series (H. Faxén 1946) for a circular cylinder translating
    # midway between two parallel plane walls, the fluid at rest far up and
    # down the channel (closed ends), as tabulated in Happel & Brenner, Low
    # Reynolds Number Hydrodynamics (1965), chapter 7 (wall effects on the
    # motion of a single particle); its coefficients (0.9157, 1.7244,
    # 1.7302, 2.4056, 4.5913) in analytical.faxen_cylinder_drag, run here
    # through ChannelBEM's own assembly (cylinder_drag).  Measured (n = 128):
    # -5.6e-5, -8.1e-5, -1.38e-4, -3.26e-4 at s = 0.05, 0.1, 0.2, 0.3
    # (n = 256: -2.0e-5, -2.9e-5, -5.2e-5, -1.96e-4), converging like h².
    scene = cylinder_scene()
    drag = {}
    for s in (0.05, 0.1, 0.2, 0.3):
        errs = []
        for n in (64, 128):
            F, Fy = drag[s, n] = cylinder_drag(scene, s, n)
            errs.append(abs(F / faxen_cylinder_drag(s) - 1))
            assert abs(Fy) < 1e-9 * F
        # at s = 0.3 the series' own truncation (~1e-4) adds to the BEM's 2e-4
        assert errs[1] < (FAXEN_RTOL if s < 0.3 else 2.5 * FAXEN_RTOL)
        assert errs[1] < 0.6 * errs[0]  # converging to the series
    # the FSI's operator (single_layer: Δ eliminated) gives the same drag
    assert cylinder_drag(scene, 0.2, 64, operator="single_layer")[0] == pytest.approx(drag[0.2, 64][0], rel=1e-12)


def test_faxen_small_gap_limit_and_its_far_field():
    # s → 0: F/(μU) → 4π/(ln(l/a) - 0.9157): BEM at s = 0.02 fixes the constant
    F, _ = cylinder_drag(cylinder_scene(), 0.02, 128)
    const = math.log(1 / 0.02) - 4 * np.pi / F  # BEM's value of the constant (+ O(s²) terms)
    assert const + 1.7244 * 0.02**2 == pytest.approx(0.9157, abs=2e-4)
    # the series is the closed channel's: an open ring gives less drag
    F_ring, _ = cylinder_drag(cylinder_scene("periodic"), 0.2, 64)
    assert F_ring < 0.9 * faxen_cylinder_drag(0.2)


def sheet_with_walls(eps, kh1, kh2=None, n=128, mode="paper"):
    A = eps / (2 * np.pi)
    p = SwimmerParams(A=A, L=1, domain="periodic", mode=mode, n_per_wavelength=n, phases=1)
    ys = (-kh1 / (2 * np.pi),) if kh2 is None else (-kh1 / (2 * np.pi), kh2 / (2 * np.pi))
    return ChannelBEM(p, walls_y=ys, far_field="periodic", wall_n_per_wavelength=n).cycle()


def test_sheet_beside_one_wall_and_midway_matches_the_spectral_solution():
    for eps, kh in ((0.2, 0.8), (0.1, 2.0)):
        ref = sheet_speed_gap_spectral(eps, kh)
        one, two = sheet_with_walls(eps, kh), sheet_with_walls(eps, kh, kh)
        assert one.U == pytest.approx(ref, rel=SHEET_WALL_SPECTRAL_RTOL)
        assert two.U == pytest.approx(ref, rel=SHEET_WALL_SPECTRAL_RTOL)
        assert abs(one.U) > 0.5 * eps**2  # the walls speed the sheet up (Katz)


@pytest.mark.parametrize("kh1, kh2", [(0.8, None), (2.0, None), (0.8, 0.8), (1.0, 2.5)])
def test_sheet_beside_walls_tends_to_small_amplitude_theory(kh1, kh2):
    # BEM / (Katz-type O(ε²) theory) → 1 as ε → 0, the gap falling like ε²
    # (Taylor's -19/16 ε² and the gap's (A/h)² corrections)
    ref = (lambda e: sheet_speed_walls_small_amplitude(e, kh1)) if kh2 is None else (
        lambda e: sheet_speed_walls_small_amplitude(e, kh1, kh2))
    gaps = [abs(sheet_with_walls(e, kh1, kh2, n=64).U / ref(e) - 1) for e in (0.08, 0.04)]
    assert gaps[1] < 0.3 * gaps[0]
    assert gaps[1] < 2 * (0.04**2 + (0.04 / kh1) ** 2)


def test_unequal_gaps_differ_from_one_wall():
    # the mean-shear balance between two unequal gaps matters
    eps, kh1, kh2 = 0.05, 1.0, 2.5
    U = sheet_with_walls(eps, kh1, kh2, n=64).U
    assert abs(U - sheet_speed_walls_small_amplitude(eps, kh1)) > 0.05 * abs(U)


def test_sheet_in_a_thin_gap_tends_to_lubrication():
    beta = 0.5  # A/h: a finite amplitude relative to the gap
    gaps = []
    for kh in (0.4, 0.2):
        h = kh / (2 * np.pi)
        U = sheet_with_walls(2 * np.pi * beta * h, kh, kh, n=256).U
        gaps.append(abs(U / sheet_speed_lubrication(beta) - 1))
    assert gaps[1] < LUBRICATION_RTOL
    assert gaps[1] < 0.4 * gaps[0]  # like (kh)²


# -- limits, symmetry, convergence -------------------------------------------------
def test_far_wall_limit_tends_to_free_space_like_W_minus_2():
    free = RigidBEM(SMOOTH).cycle()
    Ws = np.array([4.0, 8.0, 16.0])
    errs = np.array([abs(ChannelBEM(SMOOTH, W=W, y0=0.1).cycle().U - free.U) for W in Ws])
    slope = np.polyfit(np.log(Ws), np.log(errs), 1)[0]
    assert -2.3 < slope < -1.7
    assert errs[-1] < 0.02 * abs(free.U)


def test_centre_line_symmetric_hairs_no_drift_no_turn():
    r = ChannelBEM(HAIRY, W=2.0).cycle()
    assert abs(r.V) < CHANNEL_SYMMETRY_ATOL and abs(r.Omega) < CHANNEL_SYMMETRY_ATOL
    assert abs(r.U) > 1e-3


def test_mirror_flips_V_and_Omega():
    a = ChannelBEM(HAIRY, W=2.0, y0=0.25, theta=0.15).cycle()
    b = ChannelBEM(HAIRY, W=2.0, y0=-0.25, theta=-0.15).cycle()
    scale = abs(a.U)
    assert abs(b.U - a.U) < 1e-9 * scale
    assert abs(b.V + a.V) < 1e-9 * scale and abs(b.Omega + a.Omega) < 1e-9 * scale
    assert abs(a.V) > 1e-4 and abs(a.Omega) > 1e-4  # something to flip
    # at θ = 0 the beat's fore-aft mirror (x → -x with time reversal) cancels V
    # off the centre line too; the swimmer turns instead
    c = ChannelBEM(HAIRY, W=2.0, y0=0.25).cycle()
    assert abs(c.V) < 1e-10 and abs(c.Omega) > 1e-3


def test_paper_mode_runs_between_walls_without_a_log_length():
    p = HAIRY.replace(mode="paper")
    a = ChannelBEM(p, W=2.0, y0=0.2).cycle()
    b = ChannelBEM(p.replace(log_length=100.0), W=2.0, y0=0.2).cycle()
    assert a.U == b.U  # the walls take the y-force: no Stokes paradox, no ℓ
    assert a.V == 0.0 and a.Omega == 0.0


@pytest.mark.slow
def test_convergence_in_wall_resolution_and_cell_length():
    base = dict(W=2.0, y0=0.3)
    us = [ChannelBEM(HAIRY, wall_n_per_wavelength=n, **base).cycle().U for n in (8, 16, 32, 64)]
    d = np.abs(np.diff(us))
    assert np.all(d[1:] < 0.5 * d[:-1])
    assert d[-1] < 1e-4 * abs(us[-1])
    x_ext = 1.0 + 2 * 0.125 + 0.1  # about the swimmer's x extent
    cells = [x_ext + k * 2.0 for k in (1.0, 2.0, 3.0, 4.0)]
    uc = [ChannelBEM(HAIRY, cell_length=c, **base).cycle().U for c in cells]
    dc = np.abs(np.diff(uc))
    assert dc[1] < 0.1 * dc[0]  # exponential in ℓ_cell/W ...
    assert dc[1:].max() < 1e-4 * abs(uc[-1])  # ... down to the wall mesh's level (default: 3 W of pad)


# -- bad input --------------------------------------------------------------------
def test_refuses_a_swimmer_that_does_not_fit():
    with pytest.raises(ValueError, match="not wider than the swimmer"):
        ChannelBEM(HAIRY, W=0.3)
    with pytest.raises(ValueError, match="crosses the wall"):
        ChannelBEM(HAIRY, W=1.0, y0=0.35)  # hairs reach past the wall during the beat
    with pytest.raises(ValueError, match="crosses the wall"):
        ChannelBEM(SMOOTH.replace(L=2.0), W=1.2, y0=0.15, theta=0.5)  # turned, its end crosses
    with pytest.raises(ValueError, match="keep the gap above"):
        ChannelBEM(SMOOTH, W=0.2, y0=0.0499)  # 1e-4 λ from the wall: refused, not meshed


def test_phase_cache_at_fixed_position_repeats_a_cycle_with_solves_only():
    for method in ("proxy", "direct"):
        s = ChannelBEM(HAIRY, W=2.0, y0=0.2, theta=0.1, method=method)
        first, second = s.cycle(), s.cycle()
        assert second.U == first.U and second.Omega == first.Omega
        assert second.counters["nschur"] == first.counters["nschur"] == HAIRY.phases
        assert second.counters["nsolve"] == 2 * HAIRY.phases


def test_channel_params_and_the_solver_interface():
    from flagenv.fidelity.solve import make_solver

    p = HAIRY.replace(domain="channel", W=2.0, y0=0.2, theta=0.1)
    a = make_solver(p).cycle()
    b = ChannelBEM(HAIRY, W=2.0, y0=0.2, theta=0.1).cycle()
    assert (a.U, a.V, a.Omega) == (b.U, b.V, b.Omega)
    with pytest.raises(ValueError, match="no walls"):
        RigidBEM(p)  # the free-space solver refuses a channel rather than ignore its walls
    with pytest.raises(ValueError, match="no walls"):
        HAIRY.replace(theta=0.1)
    with pytest.raises(ValueError, match="no channel walls"):
        make_solver(p, "rft")
    opened = make_solver(p.replace(channel_length=100.0)).cycle()
    assert opened.Q != 0.0 and abs(a.Q) < 1e-14


def test_auto_fidelity_takes_the_walls():
    from flagenv.fidelity.auto import choose_auto

    p = HAIRY.replace(domain="channel", W=2.0)
    fid, p2, _, choice = choose_auto(p, {})
    assert fid == "bem" and p2 == p and "walls" in choice.reason
    assert choose_auto(p, {"Fm": 1.0})[0] == "fsi"


@pytest.mark.slow
def test_flexible_hairs_run_in_the_channel_and_tend_to_the_rigid_answer():
    # FSI with the walls (ChannelBEM.single_layer in the body frame): as Fm
    # falls it tends to the rigid channel answer, and V, which the beat's
    # mirror symmetry cancels for rigid hairs, falls with it.  The BDF2 step
    # moves rigid hairs exactly, so what is left at Fm = 0.01 is flexibility,
    # not time step: halving Δt changes U by far less than the gap to rigid.
    # (Measured: ΔU = 2.8e-5 and 5.3e-7 at Fm = 0.01 and 0.001, V = 2.8e-5
    # and 3.0e-6 λ/T; Δt 1/32 -> 1/64 moves U by 0.9e-6.)
    from flagenv.physics import FlexibleFSI

    p = HAIRY.replace(domain="channel", W=2.0, y0=0.3, phases=16)
    rigid = ChannelBEM(p).cycle()
    runs = [FlexibleFSI(p, Fm, steps_per_cycle=32).cycle() for Fm in (0.01, 0.001)]
    dU = [abs(r.U - rigid.U) for r in runs]
    assert dU[1] < 0.2 * dU[0] and dU[0] < 0.01 * abs(rigid.U)
    assert abs(runs[1].V) < 0.2 * abs(runs[0].V)
    finer = FlexibleFSI(p, 0.01, steps_per_cycle=64).cycle()
    assert abs(finer.U - runs[0].U) < 0.1 * dU[0]
