"""The FSI between channel walls at any pose (y₀, θ), with rows of different
rigidity: ``FlexibleFSI`` on ``ChannelBEM.single_layer`` (the walls
eliminated, body frame; ``fsi_problem.fluid_operator``).

Every velocity here is in the body frame (``bem.VELOCITY_FRAME``): U along
the body's axis, V across it [λ/T], Ω [rad/T].  Fm → 0 is the rigid end of
the flexibility number (Fm = μ k A ω H³ / EI).

References, each independent of the FSI's path:
* the rigid solver ``ChannelBEM`` (lab-frame rigid modes, the far-field
  unknown Δ kept in the system, results turned to the body frame once);
* the mirror y → −y: the swimmer with its rows swapped at (−y₀, −θ) is the
  mirror image of the first half a beat later, so U is the same and V, Ω
  change sign, step by step;
* the periodic state: one beat from the settled state returns to it.
The heavier versions (periodic gaits, two Fm for the rigid limit's rate) are
marked slow; ``scripts/channel_fsi.py`` prints the numbers and the
convergence table.
"""
import math

import numpy as np
import pytest

from flagenv.physics import FlexibleFSI, SwimmerParams
from flagenv.physics.bem import rigid_modes
from flagenv.physics import channel
from flagenv.physics.channel import ChannelBEM
from flagenv.physics.errors import NearContactError
from flagenv.physics.geometry import body_state, mass_matrix

# coarse: 16 elements per λ (A = 0.05 needs ≥ 8), Nm = 8, 3 elements per hair
COARSE = SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=8, n_per_wavelength=16, n_per_hair=3, mode="free",
                       domain="channel", W=2.0, y0=0.3, theta=0.4, phases=16)
S = 16  # FSI steps per beat in the default suite
FRAME = COARSE.replace(y0=0.15)  # the operator's tests: nearer the centre line, a smaller proxy table (~1 s)


@pytest.fixture(scope="module")
def proxy_op():
    """The FSI's default operator on FRAME: the proxy at FLEXIBLE_PROXY_TOL."""
    return ChannelBEM(FRAME, flexible=True)


@pytest.fixture
def direct_fsi(monkeypatch):
    """FlexibleFSI builds its channel operator with the exact Schur
    complement (no proxy set-up per solver: the FSI tests below build
    several; the proxy's agreement with it is tested on the operator)."""
    monkeypatch.setattr(channel, "FLEXIBLE_METHOD", "direct")


def _rigid_solve_with(op, params, t):
    """A rigid swimmer's phase solved on the FSI's fluid operator: body-frame
    G from ``op.single_layer``, body-frame rigid modes about the centroid,
    force- and torque-free.  Returns (U, V, Ω) [λ/T, λ/T, rad/T], body frame."""
    pos, vel = body_state(params, op.topo, t)
    G = op.single_layer(pos)
    R = rigid_modes(pos, "free", False, op.center(pos))
    Ms = mass_matrix(op.topo, pos)
    MR = np.empty_like(R)
    MR[0::2], MR[1::2] = Ms @ R[0::2], Ms @ R[1::2]
    n, nr = G.shape[0], R.shape[1]
    A = np.zeros((n + nr, n + nr))
    A[:n, :n], A[:n, n:], A[n:, :n] = G, -R, MR.T
    rhs = np.zeros(n + nr)
    rhs[:n] = vel.ravel()
    return np.linalg.solve(A, rhs)[n:]


@pytest.mark.parametrize("method", ["direct", "proxy"])
def test_fluid_operator_is_the_channel_in_the_body_frame(method, proxy_op):
    # the FSI's operator (walls and Δ eliminated, turned to the body frame)
    # against the rigid solver's own system (lab-frame modes, Δ kept, the
    # direct Schur complement) on the same walls (``flexible=True`` sizes the
    # wall mesh for the hairs' reach): one phase at θ = 0.4, y0 = 0.15.  A frame error (a lab-frame G or the wrong sense of turn) misses
    # by O(θ) of U.
    rig = ChannelBEM(FRAME, flexible=True, method="direct")
    op = rig if method == "direct" else proxy_op
    assert op.method == method
    for t in (0.1, 0.35):
        ph = rig.solve_phase(t)
        got = _rigid_solve_with(op, FRAME, t)
        ref = np.array([ph.U, ph.V, ph.Omega])
        # direct: the same equations eliminated in another order (round-off); proxy: its 1e-11 kernel tolerance
        assert np.abs(got - ref).max() < 1e-9 * abs(ph.U), (got, ref)
    # the same swimmer turned the other way is not the same answer (the test sees θ's sign)
    other = ChannelBEM(FRAME.replace(theta=-0.4), flexible=True, method="direct")
    assert abs(_rigid_solve_with(other, FRAME, 0.1)[2] - _rigid_solve_with(op, FRAME, 0.1)[2]) > 1e-4


def test_flexible_operator_defaults_to_the_proxy_where_it_meets_its_tolerance(proxy_op):
    op = proxy_op
    assert op.method == "proxy" and op.proxy_error <= op.proxy_tol == channel.FLEXIBLE_PROXY_TOL
    pos, _ = body_state(FRAME, op.topo, 0.2)
    n0, out0 = op.nproxy, op.nproxy_outside
    op.single_layer(pos)
    assert op.nproxy == n0 + 1 and op.nproxy_outside == out0
    # a node outside the proxy's box (here the last hair tip pulled 0.3 λ along the body's axis, past
    # the box's end) takes the exact Schur complement
    far = pos.copy()
    far[-1, 0] += 0.3
    S_far = op.single_layer(far)
    assert op.nproxy_outside == out0 + 1
    assert np.allclose(S_far, ChannelBEM(FRAME, flexible=True, method="direct").single_layer(far), rtol=0, atol=1e-14)


def test_near_a_wall_the_proxy_at_the_looser_tier_gives_the_exact_operators_beat(monkeypatch):
    # 0.23 λ from a wall the proxy cannot meet FLEXIBLE_PROXY_TOL (the walls' images lie within 0.5 λ of its
    # box): method="auto" takes it at FLEXIBLE_NEAR_TOL on a larger grid.  U, V, Ω of a beat (every step)
    # against the same FSI on the exact Schur complement: within 1e-10 λ/T, rad/T (measured ~1e-12 here and
    # 2e-12 to 6e-12 on the environments' swimmer, ``scripts/channel_fsi.py --near``).
    p = COARSE.replace(y0=0.6, theta=0.0)
    near = FlexibleFSI(p, 1.0, steps_per_cycle=S)
    op = near.bem
    assert op.method == "proxy" and op.proxy_tier == "near"
    assert op.proxy_tol == channel.FLEXIBLE_NEAR_TOL and op.proxy_error <= op.proxy_tol
    assert max(op.proxy_shape[:2]) > channel.PROXY_MAX  # the larger grid
    monkeypatch.setattr(channel, "FLEXIBLE_METHOD", "direct")
    exact = FlexibleFSI(p, 1.0, steps_per_cycle=S)
    assert exact.bem.method == "direct"
    rn, re = near.advance(1.0), exact.advance(1.0)
    assert op.nproxy >= S and op.nproxy_outside == 0
    for k in ("U_t", "V_t", "Omega_t"):
        d = np.abs(getattr(rn, k) - getattr(re, k)).max()
        assert d < 1e-10, (k, d)
    assert abs(re.Omega) > 1e-3  # the wall turns it: the comparison sees the walls
    # set_method("auto") chooses afresh, from FLEXIBLE_PROXY_TOL
    op.set_method("auto")
    assert op.proxy_tier == "near" and op.proxy_tol == channel.FLEXIBLE_NEAR_TOL
    with pytest.raises(ValueError, match="misses its tolerance"):
        op.set_method("proxy")  # "proxy" alone holds FLEXIBLE_PROXY_TOL


def test_exact_flexible_operator_is_the_schur_complement():
    # the exact path of the FSI's operator (free space + the images' table + the walls' term with B⁻¹)
    # against the Schur complement of the periodic kernel's assembly (``ChannelWalls.schur``, the rigid
    # solver's route), turned to the body frame: round-off apart, inside the box and with a node outside it
    op = ChannelBEM(FRAME, flexible=True, method="direct")
    pos_b, _ = body_state(FRAME, op.topo, 0.2)
    far = pos_b.copy()
    far[-1, 0] += 0.3  # the last hair tip past the box's end: the periodic assembly of the swimmer's block
    for p_b in (pos_b, far):
        pos, _ = op.to_lab(p_b, np.zeros_like(p_b))
        S_ref, _ = op.scene.schur(pos, op.topo, mass_matrix(op.topo, pos))
        S_ref = channel._rotate_to_body(S_ref, op.theta)
        q = op._flux_weights(pos)  # Δ eliminated as in single_layer (closed ends): S - g qᵀ / q_G
        yy = pos[:, 1] - op.y_c
        g = np.zeros(2 * pos.shape[0])
        g[0::2] = 0.5 * (0.25 * op.W**2 - yy * yy) / op.cell_length
        S_ref -= channel._rotate_to_body(np.outer(g, q), op.theta) * (12.0 * op.cell_length / op.W**3)
        S = op.single_layer(p_b)
        assert np.abs(S - S_ref).max() < 1e-13 * np.abs(S_ref).max()
    assert op.image_shape is not None and op.image_error <= channel.IMAGE_TOL
    # the images' table is what the periodic kernel adds: without it the operator misses
    assert np.abs(op.scene.image_kernel(pos[:3], pos[3:6])).max() > 1e-3


def test_a_pose_that_does_not_fit_is_refused():
    with pytest.raises(ValueError, match="crosses the wall"):
        FlexibleFSI(COARSE.replace(y0=0.85), 1.0)  # hairs (reach H) and the beat cross y = 1
    with pytest.raises(ValueError, match="not wider"):
        FlexibleFSI(COARSE.replace(W=0.4, y0=0.0, theta=math.pi / 2), 1.0)
    # a node that leaves the channel during the FSI (beyond the reach the clearance allowed) is refused
    op = ChannelBEM(COARSE.replace(y0=0.55), flexible=True)
    pos, _ = body_state(COARSE, op.topo, 0.0)
    pos[-1, 1] += 1.0
    with pytest.raises(NearContactError, match="reaches the wall"):
        op.single_layer(pos)


@pytest.mark.parametrize("heights", [None, (0.125, 0.0625)], ids=["one-height", "two-heights"])
def test_mirror_swaps_the_rows_and_flips_v_and_omega_step_by_step(direct_fsi, heights):
    # rows of different rigidity (and height) at (y0, θ) from straight hairs
    # at t = 0, and the swapped rows at (−y0, −θ) from straight hairs at
    # t = 1/2: the second is the mirror image of the first, so per step
    # U_B = U_A, V_B = −V_A, Ω_B = −Ω_A (to the Newton tolerance).
    pa = COARSE if heights is None else COARSE.replace(H_top=heights[0], H_bottom=heights[1])
    pb = pa.replace(y0=-pa.y0, theta=-pa.theta)
    if heights is not None:
        pb = pb.replace(H_top=heights[1], H_bottom=heights[0])
    a = FlexibleFSI(pa, 0.1, steps_per_cycle=S, Fm_bottom=3.0)
    b = FlexibleFSI(pb, 3.0, steps_per_cycle=S, Fm_bottom=0.1)
    b.reset(0.5)
    ra, rb = a.advance(0.75), b.advance(0.75)
    scale = np.abs(ra.U_t).max()
    assert np.abs(ra.V_t).max() > 0.05 * scale and np.abs(ra.Omega_t).max() > 0.01 * scale  # not trivially 0
    assert np.abs(rb.U_t - ra.U_t).max() < 1e-7 * scale
    assert np.abs(rb.V_t + ra.V_t).max() < 1e-7 * scale
    assert np.abs(rb.Omega_t + ra.Omega_t).max() < 1e-7 * scale
    # not symmetric without the swap: the same rows at the mirrored pose turn the other way by a different amount
    c = FlexibleFSI(pa.replace(y0=-pa.y0, theta=-pa.theta), 0.1, steps_per_cycle=S, Fm_bottom=3.0)
    c.reset(0.5)
    rc = c.advance(0.75)
    assert np.abs(rc.Omega_t + ra.Omega_t).max() > 1e3 * np.abs(rb.Omega_t + ra.Omega_t).max()


def test_stiff_hairs_match_the_rigid_channel_solver(direct_fsi):
    # Fm = 0.01 (stiff) at θ = 0.4, y0 = 0.3: the second beat from straight
    # hairs (the first carries the start's transient) against ChannelBEM with
    # rigid hairs at the same S phases, beat means in the body frame.
    # Measured: |ΔU| = 6.3e-5 λ/T of U = 0.0287 (0.2 %); flexibility, O(Fm):
    # the slow test checks the rate.
    p = COARSE.replace(phases=S)
    rig = ChannelBEM(p, flexible=True, method="direct").cycle()  # rigid hairs, on the FSI's wall mesh
    fsi = FlexibleFSI(p, 0.01, steps_per_cycle=S)
    fsi.advance(1.0)
    f = fsi.advance(1.0)
    for a, b in ((f.U, rig.U), (f.V, rig.V), (f.Omega, rig.Omega)):
        assert abs(a - b) < 0.005 * abs(rig.U), (f.U, f.V, f.Omega, rig.U, rig.V, rig.Omega)


def _second_beat_error(p, Fm, rig):
    """max |Δ(U, V, Ω)| [λ/T, rad/T] of the FSI's second beat from straight
    hairs at Fm against the rigid solver's cycle ``rig`` (body frame)."""
    fsi = FlexibleFSI(p, Fm, steps_per_cycle=S)
    fsi.advance(1.0)
    f = fsi.advance(1.0)
    return max(abs(f.U - rig.U), abs(f.V - rig.V), abs(f.Omega - rig.Omega))


def test_rows_of_different_height_tend_to_the_rigid_channel_solver(direct_fsi):
    # H_top = 1/8, H_bottom = 1/16 (each row graded over its own height, its
    # Fm of its own H) at θ = 0.4, y0 = 0.3: the second beat's means against
    # the rigid solver fall with Fm.  Measured: max |Δ(U, V, Ω)| = 4.0e-5 and
    # 3.9e-6 at Fm = 0.01 and 0.001 (U = 0.0157 λ/T).  A row meshed with the
    # other row's rest lengths would be stretched at rest and miss by O(U).
    p = COARSE.replace(H_top=0.125, H_bottom=0.0625, phases=S)
    rig = ChannelBEM(p, flexible=True, method="direct").cycle()
    err = [_second_beat_error(p, Fm, rig) for Fm in (0.01, 0.001)]
    assert err[0] < 0.005 * abs(rig.U) and err[1] < 0.2 * err[0], err


def test_fsi_refuses_a_row_without_hairs_and_a_height_change_of_unequal_rows(direct_fsi):
    with pytest.raises(ValueError, match="H_top=0.125, H_bottom=0.0: the FSI needs hairs in both rows"):
        FlexibleFSI(COARSE.replace(H_top=0.125, H_bottom=0.0), 1.0)
    f = FlexibleFSI(COARSE.replace(H_top=0.125, H_bottom=0.0625), 1.0, steps_per_cycle=S)
    with pytest.raises(ValueError, match="rows of different height"):
        f.with_height(0.1)


# -- slow: periodic gaits ------------------------------------------------------
MEDIUM = SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=4, mode="free",
                       domain="channel", W=2.0, y0=0.3, theta=0.4, phases=32)


@pytest.mark.slow
def test_rigid_limit_of_the_periodic_gait_shrinks_with_fm():
    # the periodic gait at Fm = 0.01 and 0.001 against the rigid channel
    # solver (32 phases, the FSI's 32 steps): |Δ(U, V, Ω)| < 0.005 |U| at
    # Fm = 0.01, and falls by ≥ 5× at Fm = 0.001 (it is O(Fm)).
    # Measured (this mesh): 5.0e-5, 1.6e-5, 2.0e-5 and 2.7e-6, 2.0e-6, 2.6e-6 (U, V, Ω).
    rig = ChannelBEM(MEDIUM, flexible=True, method="direct").cycle()  # rigid hairs, on the FSI's wall mesh
    ref = np.array([rig.U, rig.V, rig.Omega])
    err = []
    for Fm in (0.01, 0.001):
        r = FlexibleFSI(MEDIUM, Fm, steps_per_cycle=32).cycle()
        assert r.converged
        err.append(np.abs(np.array([r.U, r.V, r.Omega]) - ref))
    assert err[0].max() < 0.005 * abs(rig.U)
    assert err[1].max() < 0.2 * err[0].max()


@pytest.mark.slow
def test_rows_of_different_height_in_free_space_tend_to_the_rigid_solver():
    # the same rows in free space against RigidBEM (measured 2.6e-5, 2.4e-6)
    from flagenv.physics import RigidBEM

    p = SwimmerParams(A=0.05, L=1.0, H_top=0.125, H_bottom=0.0625, Nm=8, n_per_wavelength=16, n_per_hair=3,
                      mode="free", phases=S)
    rig = RigidBEM(p).cycle()
    err = [_second_beat_error(p, Fm, rig) for Fm in (0.01, 0.001)]
    assert err[0] < 0.005 * abs(rig.U) and err[1] < 0.2 * err[0], err


@pytest.mark.slow
def test_mirror_of_the_periodic_gait():
    a = FlexibleFSI(MEDIUM, 0.1, steps_per_cycle=32, Fm_bottom=3.0).cycle()
    b = FlexibleFSI(MEDIUM.replace(y0=-MEDIUM.y0, theta=-MEDIUM.theta), 3.0, steps_per_cycle=32,
                    Fm_bottom=0.1).cycle()
    assert a.converged and b.converged
    tol = 1e-6 * abs(a.U)  # the periodic state's tolerance (1e-7 H) carried to the means
    assert abs(b.U - a.U) < tol and abs(b.V + a.V) < tol and abs(b.Omega + a.Omega) < tol
    assert abs(a.Omega) > 1e-3 * abs(a.U)


@pytest.mark.slow
def test_periodic_state_between_walls_returns_to_itself_after_a_beat():
    from flagenv.physics.periodic import state_vector

    res = FlexibleFSI(MEDIUM, 1.0, steps_per_cycle=32, Fm_bottom=0.1).cycle()
    assert res.converged and res.method == "periodic" and res.state_residual < 1e-7
    g = FlexibleFSI(MEDIUM, 1.0, steps_per_cycle=32, Fm_bottom=0.1)
    g.set_state(res.state)
    x0 = state_vector(g)
    beat = g.advance(1.0)
    assert np.abs(state_vector(g) - x0).max() < 1e-6
    assert (beat.U, beat.V, beat.Omega) == pytest.approx((res.U, res.V, res.Omega), abs=1e-9)
    # and the settled hairs are bent: the state is not the rigid one
    assert res.tip_deflection_max > 1e-3 * MEDIUM.H
