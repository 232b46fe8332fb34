"""Two rows of hairs switched apart (issue 13, section 1): separate heights
H_top (upper row, s > 0) and H_bottom (lower row, s < 0).

Symmetries used (units λ, T; k = ω = 2π):

* Mirror y -> -y maps the wave A sin(ωt - kx) onto itself half a beat later
  and the upper row onto the lower: swapping the rows gives, at phase
  t + 1/2, the same U and the opposite V and Ω (per phase, so also in the
  cycle means).  Symmetric rows are their own mirror image, so their V and Ω
  are odd under the half-beat shift and their cycle means vanish.
* Reflection x -> L - x with time reversal t -> -t maps the beat onto itself
  at t' = (kL + π)/ω - t = L + 1/2 - t: V(t) = -V(L + 1/2 - t), so the cycle
  mean of V vanishes even for unequal rows (bem.py docstring).  Ω has no
  such constraint.
"""
import dataclasses
import math

import numpy as np
import pytest

from flagenv.fidelity.solve import make_solver
from flagenv.physics import RigidBEM, SwimmerParams
from flagenv.physics.geometry import body_state, build_topology

SWIMMER = dict(A=0.05, L=1.0, Nm=16, mode="free")  # the environments' swimmer, free space
ROUND_OFF = 1e-12  # [λ/T] or [rad/T]: |U| ~ 1e-2, |Ω| ~ 3e-2 here


def _cycle(phases=8, fidelity="bem", **kw):
    return make_solver(SwimmerParams(**{**SWIMMER, "phases": phases, **kw}), fidelity).cycle()


# -- parameters ---------------------------------------------------------------

def test_symmetric_swimmer_keys_caches_as_before():
    p = SwimmerParams(H=0.125, Nm=16)
    # the spelling before the rows existed: no H_top / H_bottom anywhere
    assert repr(p) == ("SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=16, mode='paper', domain='finite', "
                       "n_per_wavelength=64, n_per_hair=4, phases=32, log_length=10.0, W=None, y0=0.0, "
                       "theta=0.0, channel_length=None)")
    assert "H_top" not in p.as_dict() and "H_bottom" not in p.as_dict()
    assert SwimmerParams(**p.as_dict()) == p
    # equal rows are the symmetric swimmer, whichever way they are spelt
    for q in (SwimmerParams(H_top=0.125, H_bottom=0.125, Nm=16), SwimmerParams(H=0.125, H_top=0.125, Nm=16),
              SwimmerParams(H=0.125, Nm=16, H_bottom=0.125)):
        assert q == p and hash(q) == hash(p) and repr(q) == repr(p) and q.rows_symmetric
    assert p.row_heights == (0.125, 0.125)


def test_unequal_rows_are_stored_with_both_heights_and_H_the_taller():
    p = SwimmerParams(H=0.125, Nm=16, H_bottom=0.0)  # one row given: the other is H
    assert p.row_heights == (0.125, 0.0) and p.H == 0.125 and not p.rows_symmetric
    assert SwimmerParams(H_top=0.05, H_bottom=0.1, Nm=16).H == 0.1
    assert p != SwimmerParams(H=0.125, Nm=16) and p != SwimmerParams(H_top=0.0, H_bottom=0.125, Nm=16)
    assert "H_top=0.125, H_bottom=0.0" in repr(p)
    assert SwimmerParams(**p.as_dict()) == p  # JSON round trip
    assert p.has_hairs and p.n_hairs == 16
    assert not p.smooth().has_hairs and p.smooth().rows_symmetric


def test_replace_H_sets_both_rows_and_one_row_keeps_the_other():
    p = SwimmerParams(H=0.125, Nm=16)
    assert p.replace(H=0.05).row_heights == (0.05, 0.05)  # as today (the FSI's with_height)
    q = p.replace(H_bottom=0.0)
    assert q.row_heights == (0.125, 0.0)
    assert q.replace(H=0.05) == SwimmerParams(H=0.05, Nm=16)  # H alone: both rows
    assert q.replace(H_top=0.02).row_heights == (0.02, 0.0) and q.replace(H_top=0.02).H == 0.02
    assert q.replace(H_bottom=0.125) == p  # rows equal again: the symmetric swimmer
    assert q.replace(A=0.04).row_heights == (0.125, 0.0)


@pytest.mark.parametrize("kwargs, match", [
    ({"H_top": -0.1, "Nm": 16}, "H_top"),
    ({"H_bottom": math.nan, "Nm": 16}, "H_bottom"),
    ({"H_top": 1.5, "Nm": 16}, "H_top"),
    ({"H_top": 1e-6, "Nm": 16}, "H_top=1e-06 must be 0"),
    ({"H_bottom": 1e-6, "H": 0.1, "Nm": 16}, "H_bottom"),
    ({"H": 0.3, "H_top": 0.1, "H_bottom": 0.05, "Nm": 16}, "H=0.3 is ambiguous"),
    ({"H_top": 0.1}, "H_top=0.1, H_bottom=0.0 with Nm=0"),
    ({"H_top": 0.9, "H_bottom": 0.9, "L": 1.0, "log_length": 1.0}, "log_length"),
])
def test_bad_rows_are_one_line_errors_naming_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match) as exc:
        SwimmerParams(**kwargs)
    assert "\n" not in str(exc.value)


def test_hair_resolution_is_checked_per_row():
    # the upper row is tall enough to need 8 elements, the lower does not
    p = SwimmerParams(H_top=0.3, H_bottom=0.05, Nm=16, n_per_hair=4)
    with pytest.raises(ValueError, match=r"n_per_hair=4 is too coarse for H_top=0\.3.*>= 8"):
        p.check_hair_resolution()
    SwimmerParams(H_top=0.3, H_bottom=0.05, Nm=16, n_per_hair=8).check_hair_resolution()
    with pytest.raises(ValueError, match=r"H_bottom=0\.3"):
        SwimmerParams(H_top=0.0, H_bottom=0.3, Nm=16, n_per_hair=4).check_hair_resolution()


def test_require_symmetric_rows():
    SwimmerParams(H=0.1, Nm=16).require_symmetric_rows("the FSI")
    with pytest.raises(ValueError, match=r"^H_top=0\.1, H_bottom=0\.0: the FSI needs equal rows"):
        SwimmerParams(H_top=0.1, Nm=16).require_symmetric_rows("the FSI")


# -- geometry -----------------------------------------------------------------

def test_each_row_has_its_own_tip_graded_hairs():
    p = SwimmerParams(**SWIMMER, H_top=0.125, H_bottom=0.05)
    topo = build_topology(p)
    assert topo.hair_nodes.shape == (16, 2, p.n_per_hair + 1)
    pos, _ = body_state(p, topo, 0.3)
    roots = pos[topo.hair_nodes[:, :, 0]]
    for side, H in ((0, 0.125), (1, 0.05)):
        d = np.linalg.norm(pos[topo.hair_nodes[:, side, :]] - roots[:, side, None, :], axis=-1)
        assert np.allclose(d, H * np.sin(0.5 * np.pi * np.arange(p.n_per_hair + 1) / p.n_per_hair))
    # the upper row points along the body's +y side of the normal
    assert np.all(pos[topo.hair_nodes[:, 0, -1], 1] > roots[:, 0, 1])
    assert np.all(pos[topo.hair_nodes[:, 1, -1], 1] < roots[:, 1, 1])


def test_symmetric_topology_is_unchanged():
    p = SwimmerParams(**SWIMMER, H=0.125)
    topo = build_topology(p)
    assert topo.hair_s_rows is None and topo.row_present(0) and topo.row_present(1)
    assert np.array_equal(topo.row_s(1), topo.hair_s)
    assert topo.n_nodes == topo.n_flag + 16 * 2 * p.n_per_hair


def test_a_zero_height_row_has_no_nodes_and_no_elements():
    p = SwimmerParams(**SWIMMER, H_top=0.0, H_bottom=0.125)
    topo = build_topology(p)
    nh = p.n_per_hair
    assert not topo.row_present(0) and topo.row_present(1)
    assert topo.n_nodes == topo.n_flag + 16 * nh
    assert topo.elems.shape[0] == topo.n_flag - 1 + 16 * nh
    assert np.array_equal(topo.hair_nodes[:, 0, :], np.repeat(topo.hair_roots[:, None], nh + 1, axis=1))
    pos, vel = body_state(p, topo, 0.2)
    assert np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))
    assert np.all(pos[topo.n_flag:, 1] < pos[topo.hair_roots, 1].max())  # lower side only (A = 0.05 small)


def _one_sided_by_hand(side: int, t: float):
    """The symmetric swimmer's mesh at phase t with row ``1 - side`` deleted by
    hand: nodes and elements removed, ids renumbered.  An independent build
    of "hairs on one side only"."""
    p = SwimmerParams(**SWIMMER, H=0.125, phases=1)
    topo = build_topology(p)
    pos, vel = body_state(p, topo, t)
    drop = topo.hair_nodes[:, 1 - side, 1:].ravel()
    keep = np.setdiff1d(np.arange(topo.n_nodes), drop)
    new_id = -np.ones(topo.n_nodes, dtype=int)
    new_id[keep] = np.arange(keep.size)
    e = topo.elems[np.all(new_id[topo.elems] >= 0, axis=1)]
    hn = new_id[topo.hair_nodes]
    hn[:, 1 - side, :] = hn[:, 1 - side, :1]
    topo2 = dataclasses.replace(topo, elems=new_id[e], elem_shift=np.zeros((e.shape[0], 2)), hair_nodes=hn,
                                n_nodes=keep.size)
    solver = RigidBEM(p)
    solver.topo = topo2
    return solver.solve_state(t, pos[keep], vel[keep])


@pytest.mark.parametrize("side", [0, 1])
def test_zero_height_row_equals_hairs_on_one_side_only(side):
    rows = {"H_top": 0.125, "H_bottom": 0.0} if side == 0 else {"H_top": 0.0, "H_bottom": 0.125}
    solver = RigidBEM(SwimmerParams(**SWIMMER, phases=1, **rows))
    for t in (0.0, 0.37):
        a, b = solver.solve_phase(t), _one_sided_by_hand(side, t)
        for k in ("U", "V", "Omega", "power"):
            assert getattr(a, k) == pytest.approx(getattr(b, k), rel=1e-12, abs=ROUND_OFF), k
        assert abs(a.Omega) > 1e-3  # and it does turn


def test_a_vanishing_row_tends_to_the_absent_row():
    """H_bottom -> 0 is continuous to the discretisation error: Ω at
    H_bottom = 0.02, 0.01, 0.005, 0.0025, 0.00125 differs from H_bottom = 0 by
    +1.6e-3, +3.0e-4, -4.2e-5, -1.21e-4, -1.26e-4 rad/T (measured, 4 phases):
    the limit is off by 0.4 % of Ω, the size of the mesh error (a stub of
    hair adds traction nodes at the root, where the flagellum's elements are
    1/64 λ long)."""
    one = _cycle(phases=4, H_top=0.125, H_bottom=0.0)
    tiny = _cycle(phases=4, H_top=0.125, H_bottom=0.0025)
    assert tiny.Omega == pytest.approx(one.Omega, rel=1e-2)
    assert tiny.U == pytest.approx(one.U, rel=1e-2)


# -- free space: turning ------------------------------------------------------

def _half_beat(a: np.ndarray) -> np.ndarray:
    """a(t + 1/2) on the phase grid t_k = k/phases (phases even)."""
    return np.roll(a, -a.size // 2)


@pytest.mark.parametrize("fidelity", ["bem", "rft"])
@pytest.mark.parametrize("rows", [(0.125, 0.0), (0.1, 0.03)])
def test_swapping_the_rows_flips_V_and_Omega_and_keeps_U(fidelity, rows):
    a = _cycle(fidelity=fidelity, H_top=rows[0], H_bottom=rows[1])
    b = _cycle(fidelity=fidelity, H_top=rows[1], H_bottom=rows[0])
    scale = np.abs(a.Omega_t).max()
    assert scale > 1e-3
    # per phase, with the half-beat shift of the mirror image
    np.testing.assert_allclose(_half_beat(b.U_t), a.U_t, atol=1e-10 * scale)
    np.testing.assert_allclose(_half_beat(b.V_t), -a.V_t, atol=1e-10 * scale)
    np.testing.assert_allclose(_half_beat(b.Omega_t), -a.Omega_t, atol=1e-10 * scale)
    # and so in the cycle means
    assert b.U == pytest.approx(a.U, rel=1e-9)
    assert b.Omega == pytest.approx(-a.Omega, rel=1e-9)
    assert abs(a.Omega) > 1e-3  # unequal rows turn
    # the upper row taller: clockwise (it drags more on its own side)
    assert (a.Omega < 0) == (rows[0] > rows[1])


@pytest.mark.parametrize("fidelity", ["bem", "rft"])
def test_symmetric_rows_do_not_turn(fidelity):
    r = _cycle(fidelity=fidelity, H=0.125)
    assert abs(r.Omega) < ROUND_OFF and abs(r.V) < ROUND_OFF
    # per phase they do move sideways and rock, oddly under the half-beat shift
    assert np.abs(r.Omega_t).max() > 1e-3
    np.testing.assert_allclose(_half_beat(r.Omega_t), -r.Omega_t, atol=1e-11)
    np.testing.assert_allclose(_half_beat(r.V_t), -r.V_t, atol=1e-11)


def test_the_mean_sideways_velocity_vanishes_by_fore_aft_symmetry():
    r = _cycle(phases=8, H_top=0.125, H_bottom=0.0)
    assert np.abs(r.V_t).max() > 1e-2  # V(t) is not small ...
    assert abs(r.V) < ROUND_OFF  # ... but V(t) = -V(L + 1/2 - t), here L = 1: t_k -> t_(4-k)
    np.testing.assert_allclose(r.V_t[(4 - np.arange(8)) % 8], -r.V_t, atol=1e-11)
    # Ω has no such symmetry: it is even under the same map, and its mean is not zero
    np.testing.assert_allclose(r.Omega_t[(4 - np.arange(8)) % 8], r.Omega_t, atol=1e-11)


def test_one_sided_swimmer_numbers():
    """Regression of the reported numbers (A*=0.05, L*=1, Nm=16, H_top=1/8,
    H_bottom=0, free, default mesh, 16 phases)."""
    r = _cycle(phases=16, H_top=0.125, H_bottom=0.0)
    assert r.U == pytest.approx(0.0113788, rel=1e-4)
    assert r.Omega == pytest.approx(-0.0336512, rel=1e-4)


def _successive(values):
    d = np.abs(np.diff(values))
    return d, np.log2(d[:-1] / d[1:])


def test_Omega_converges_in_phases():
    """The trapezoid rule on the periodic Ω(t) converges spectrally: each
    doubling of the phases from 8 on cuts the change by > 100x."""
    om = [_cycle(phases=P, H_top=0.125, H_bottom=0.0).Omega for P in (4, 8, 16, 32)]
    d, _ = _successive(om)
    assert d[1] < 1e-2 * d[0] and d[2] < 1e-2 * d[1]
    assert d[2] < 1e-9  # [rad/T]


def _omega_mesh(n, phases):
    return _cycle(phases=phases, n_per_wavelength=n, n_per_hair=max(3, n // 16), H_top=0.125, H_bottom=0.0).Omega


def test_Omega_converges_in_the_mesh():
    """Flagellum and hair mesh refined together (as scripts/validation.py):
    the change in Ω falls from 128 to 256 elements per λ."""
    d, order = _successive([_omega_mesh(n, 4) for n in (64, 128, 256)])
    assert d[1] < 0.5 * d[0]


@pytest.mark.slow
def test_Omega_converges_in_the_mesh_with_an_order():
    """n/λ = 64 -> 512 at 8 phases: successive changes in Ω of 5.3e-4,
    7.1e-5, 1.9e-5 rad/T, observed orders 2.9 and 1.9 (measured)."""
    d, order = _successive([_omega_mesh(n, 8) for n in (64, 128, 256, 512)])
    assert np.all(np.diff(d) < 0)
    assert np.all(order > 1.0)


# -- channel and refusals -----------------------------------------------------

def test_channel_mirror_swaps_rows_offset_and_angle():
    """Mirror y -> -y of the channel scene: (rows, y0, θ) -> (swapped, -y0, -θ),
    U kept, V and Ω flipped at the half-beat."""
    kw = dict(domain="channel", W=1.5, phases=4)
    a = _cycle(**kw, H_top=0.125, H_bottom=0.0, y0=0.1, theta=0.2)
    b = _cycle(**kw, H_top=0.0, H_bottom=0.125, y0=-0.1, theta=-0.2)
    scale = np.abs(a.Omega_t).max()
    np.testing.assert_allclose(_half_beat(b.U_t), a.U_t, atol=1e-8 * scale)
    np.testing.assert_allclose(_half_beat(b.V_t), -a.V_t, atol=1e-8 * scale)
    np.testing.assert_allclose(_half_beat(b.Omega_t), -a.Omega_t, atol=1e-8 * scale)
    assert abs(a.Omega) > 1e-3


def test_channel_one_sided_swimmer_turns_on_the_centre_line():
    r = _cycle(domain="channel", W=1.0, phases=4, H_top=0.125, H_bottom=0.0)
    s = _cycle(domain="channel", W=1.0, phases=4, H=0.125)
    assert abs(s.Omega) < 1e-10 and r.Omega < -1e-3


@pytest.mark.parametrize("fidelity, match", [
    ("envelope", "envelope theory"),
    ("surrogate", "surrogate"),
    ("fsi", "FSI"),
])
def test_rungs_without_rows_refuse_them(fidelity, match):
    p = SwimmerParams(**{**SWIMMER, "mode": "paper"}, H_top=0.125, H_bottom=0.0)  # the surrogate's table: paper
    opts = {"Fm": 1.0} if fidelity == "fsi" else {}
    with pytest.raises(ValueError, match=f"H_top=0.125, H_bottom=0.0: .*{match}"):
        make_solver(p, fidelity, **opts)
    if fidelity != "fsi":  # (the FSI's set-up is not cheap)
        make_solver(p.replace(H=0.125), fidelity, **opts)  # symmetric: fine


def test_the_fsi_itself_refuses_rows():
    """Built directly, not through the registry: the refusal is FlexibleFSI's own."""
    from flagenv.physics.fsi import FlexibleFSI

    p = SwimmerParams(**SWIMMER, H_top=0.125, H_bottom=0.0)
    with pytest.raises(ValueError, match="H_top=0.125, H_bottom=0.0: the FSI"):
        FlexibleFSI(p, 1.0)


def test_flexible_hairs_in_the_channel_refuse_rows():
    """The channel's operator takes unequal rows (its clearance pads every
    root by the taller row's reach); the refusal is the FSI's own."""
    from flagenv.physics.fsi import FlexibleFSI

    p = SwimmerParams(**SWIMMER, H_top=0.125, H_bottom=0.0, domain="channel", W=1.0)
    with pytest.raises(ValueError, match="H_top=0.125, H_bottom=0.0: the FSI"):
        FlexibleFSI(p, 1.0)


def test_channel_fit_sees_each_row():
    """The clearance check takes each row's own reach: near the upper wall a
    swimmer with only a lower row fits where one with only an upper row does not."""
    from flagenv.physics.channel import check_fit

    kw = dict(**SWIMMER, domain="channel", W=1.0, y0=0.35, phases=4)
    assert check_fit(SwimmerParams(**kw, H_top=0.0, H_bottom=0.125)) > 0.0
    with pytest.raises(ValueError, match="crosses the wall"):
        check_fit(SwimmerParams(**kw, H_top=0.125, H_bottom=0.0))
