"""Corotational Euler–Bernoulli beam (flagenv.physics.beam): statics.

References: PL³/(3EI) and qL⁴/(8EI) (linear cantilever), Euler's elastica
(shooting, flex_reference.elastica_tip) and Bisshopp & Drucker's table
(Q. Appl. Math. 3, 272 (1945): PL²/EI = 1 gives δ_v/L = 0.30172,
δ_h/L = 0.05643).
"""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import flex_reference as ref  # noqa: E402

from flagenv.physics.beam import BeamChain, cantilever_static, element_state, wrap_angle  # noqa: E402

L, EI = 1.0, 1.0
EA_STIFF = 1e10  # effectively inextensible: axial strain P/EA ~ 1e-10


def _fd_tangent(p1, p2, th1, th2, l0, EA, EI, h=1e-6):
    z = np.zeros_like(l0)
    d = np.concatenate([p1, th1[:, None], p2, th2[:, None]], axis=1)
    K = np.zeros((d.shape[0], 6, 6))
    for j in range(6):
        dp, dm = d.copy(), d.copy()
        dp[:, j] += h
        dm[:, j] -= h
        fp = element_state(dp[:, :2], dp[:, 3:5], dp[:, 2], dp[:, 5], l0, z, z, z, EA, EI)[0]
        fm = element_state(dm[:, :2], dm[:, 3:5], dm[:, 2], dm[:, 5], l0, z, z, z, EA, EI)[0]
        K[:, :, j] = (fp - fm) / (2 * h)
    return K


def test_tangent_matches_finite_differences():
    rng = np.random.default_rng(1)
    m = 20
    p1 = rng.normal(size=(m, 2))
    p2 = p1 + rng.normal(size=(m, 2))
    beta = np.arctan2(p2[:, 1] - p1[:, 1], p2[:, 0] - p1[:, 0])
    th1 = beta + 0.6 * rng.normal(size=m)
    th2 = beta + 0.6 * rng.normal(size=m)
    l0 = np.hypot(*(p2 - p1).T) * (1 + 0.05 * rng.normal(size=m))
    z = np.zeros(m)
    f, K, *_ = element_state(p1, p2, th1, th2, l0, z, z, z, 30.0, 2.0)
    Kfd = _fd_tangent(p1, p2, th1, th2, l0, 30.0, 2.0)
    assert np.abs(K - Kfd).max() <= ref.TOL_TANGENT_FD * np.abs(K).max()
    # conservative element: symmetric tangent; self-equilibrated forces
    assert np.allclose(K, np.swapaxes(K, 1, 2), atol=1e-12 * np.abs(K).max())
    assert np.allclose(f[:, 0] + f[:, 3], 0, atol=1e-12) and np.allclose(f[:, 1] + f[:, 4], 0, atol=1e-12)


def test_compiled_element_matches_numpy_reference():
    """The FSI's compiled element kernel (_beam_numba) is the numpy
    element_state to round-off: forces, tangent and axial force, over random
    shapes, reference angles and per-element rigidities, and angles that
    wrap past ±π; the force-only call skips the tangent."""
    from flagenv.physics._beam_numba import element_state_compiled

    rng = np.random.default_rng(7)
    m = 40
    p1 = rng.normal(size=(m, 2))
    p2 = p1 + 0.3 * rng.normal(size=(m, 2))
    th1, th2 = 4.0 * rng.normal(size=m), 4.0 * rng.normal(size=m)
    l0 = rng.uniform(0.05, 0.4, m)
    b0, t10, t20 = rng.normal(size=m), rng.normal(size=m), rng.normal(size=m)
    EA, EI = rng.uniform(1.0, 1e4, m), rng.uniform(1e-3, 1.0, m)
    f, K, P, _, _ = element_state(p1, p2, th1, th2, l0, b0, t10, t20, EA, EI)
    fc, Kc, Pc = element_state_compiled(p1, p2, th1, th2, l0, b0, t10, t20, EA, EI)
    assert np.abs(fc - f).max() <= 1e-12 * np.abs(f).max()
    assert np.abs(Kc - K).max() <= 1e-12 * np.abs(K).max()
    assert np.abs(Pc - P).max() <= 1e-12 * np.abs(P).max()
    f0, K0, _ = element_state_compiled(p1, p2, th1, th2, l0, b0, t10, t20, 30.0, 2.0, tangent=False)
    assert K0 is None and np.abs(f0 - element_state(p1, p2, th1, th2, l0, b0, t10, t20, 30.0, 2.0)[0]).max() < 1e-10
    p_bad = p1.copy()
    p_bad[3] = p2[3]
    with pytest.raises(ValueError, match="zero length"):
        element_state_compiled(p_bad, p2, th1, th2, l0, b0, t10, t20, EA, EI)


def test_rigid_rotation_is_stress_free():
    """A rigidly rotated element carries no force (corotational exactness)."""
    z = np.zeros(4)
    for rot in (0.3, 1.7, -2.9, 3.1):
        c, s = np.cos(rot), np.sin(rot)
        p1 = np.array([[0.2, -0.1]] * 4)
        p2 = p1 + 0.25 * np.array([[c, s]] * 4)
        f, *_ = element_state(p1, p2, np.full(4, rot), np.full(4, rot), np.full(4, 0.25), z, z, z, 1e4, 1.0)
        assert np.abs(f).max() < 1e-10


def test_wrap_angle():
    a = np.array([0.0, np.pi, -np.pi, 3 * np.pi, 0.1 - 2 * np.pi])
    w = wrap_angle(a)
    assert np.all(w > -np.pi - 1e-15) and np.all(w <= np.pi + 1e-15)
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))


@pytest.mark.parametrize("n_el", [1, 2, 4, 8])
def test_small_tip_load_gives_PL3_over_3EI(n_el):
    """Cubic Hermite elements are nodally exact for a tip load, so every
    mesh must give PL³/(3EI) up to the (tiny) geometric nonlinearity."""
    P = ref.LINEAR_LOAD * EI / L**2
    xy, th, _ = cantilever_static(L, EI, EA_STIFF, n_el, tip_force=(0.0, P), load_steps=1)
    delta = xy[-1, 1]
    assert abs(delta / (P * L**3 / (3 * EI)) - 1) < ref.TOL_LINEAR_TIP
    assert abs(th[-1] / (P * L**2 / (2 * EI)) - 1) < ref.TOL_LINEAR_TIP


def test_small_uniform_load_converges_second_order():
    """With the pre-§7 load vector (linear traction weighted by M, no nodal
    moments, ``load="linear"``) the tip deflection under a uniform load q
    tends to qL⁴/(8EI) at second order in the element length."""
    q = ref.LINEAR_LOAD * EI / L**3
    ns = [2, 4, 8, 16, 32]
    errs = []
    for n in ns:
        xy, _, _ = cantilever_static(L, EI, EA_STIFF, n, line_load=(0.0, q), load_steps=1, load="linear")
        errs.append(xy[-1, 1] / (q * L**4 / (8 * EI)) - 1)
    errs = np.array(errs)
    assert np.all(np.abs(errs[1:]) < np.abs(errs[:-1])), errs
    orders = ref.observed_orders(1.0 / np.array(ns), errs)
    assert orders.min() > ref.ORDER_MIN_UNIFORM, orders
    assert abs(errs[-1]) < 1e-3


# the consistent (Hermite) load reproduces the linear cantilever's nodal
# deflection and slope exactly; what is left is the geometric nonlinearity
# of the small load, ~ (qL³/EI)² ~ 1e-10, and the axial compliance
# qL/EA ~ 1e-15 (test_beam's EA_STIFF)
TOL_CONSISTENT_LOAD = 1e-8


def _graded_uniform_load_errors(ns, load):
    from flagenv.physics.geometry import hair_node_distances

    q = ref.LINEAR_LOAD * EI / L**3
    out = []
    for n in ns:
        xy, th, _ = cantilever_static(L, EI, EA_STIFF, n, line_load=(0.0, q), load_steps=1,
                                      nodes=hair_node_distances(L, n), load=load)
        # against qL⁴/(8EI) (tip deflection) and qL³/(6EI) (tip slope)
        out.append((xy[-1, 1] / (q * L**4 / (8 * EI)) - 1, th[-1] / (q * L**3 / (6 * EI)) - 1))
    return np.array(out)


def test_uniform_load_on_the_tip_graded_hair_mesh():
    """Issue 10 §7: the FSI's hair mesh is graded towards the tip (s_i = H
    sin(πi/2n)), so its longest element sits at the root, where the bending
    moment of a uniform load is largest.  With the load integrated against
    the beam's own shape functions (the FSI's default, moments included) the
    tip deflection and slope are the analytic qL⁴/(8EI), qL³/(6EI) at every
    element count, where the old load vector (no nodal moments) was too
    compliant by +7.3 %, +4.2 %, +1.9 %, +1.1 % at 3, 4, 6, 8 elements."""
    ns = [1, 2, 3, 4, 6, 8]
    errs = _graded_uniform_load_errors(ns, "hermite")
    assert np.all(np.abs(errs) < TOL_CONSISTENT_LOAD), errs
    # the same solve with the old load: the error the review measured, which
    # falls at second order, so the test above can tell the two apart
    old = _graded_uniform_load_errors([3, 4, 6, 8, 16], "linear")[:, 0]
    assert np.all(old > 0) and np.all(np.diff(old) < 0), old
    assert 0.06 < old[0] < 0.085 and 0.03 < old[1] < 0.05 and old[3] < 0.015, old
    orders = ref.observed_orders(1.0 / np.array([3, 4, 6, 8, 16]), old)
    assert orders[-1] > 1.8, orders
    q = ref.LINEAR_LOAD * EI / L**3
    with pytest.raises(ValueError, match="nodes"):
        cantilever_static(L, EI, EA_STIFF, 4, line_load=(0.0, q), nodes=[0, 0.5, 0.4, 0.9, 1.0])
    with pytest.raises(ValueError, match="load"):
        cantilever_static(L, EI, EA_STIFF, 4, line_load=(0.0, q), load="cubic")


def test_element_load_matrix_against_quadrature():
    """The consistent load of a linearly varying traction on a tilted
    element, against Gauss quadrature of ∫ t(s)·φ(s) ds with the element's
    linear (axial) and Hermite (transverse) shape functions written out
    independently here; and the total force, ∫ t ds, whichever load."""
    from flagenv.physics.beam import element_load_matrix

    rng = np.random.default_rng(3)
    p1, p2 = np.array([[0.3, -0.2]]), np.array([[0.55, 0.1]])
    d = (p2 - p1)[0]
    l = np.hypot(*d)
    e = d / l
    n = np.array([-e[1], e[0]])
    t1, t2 = rng.normal(size=2), rng.normal(size=2)
    xg, wg = np.polynomial.legendre.leggauss(8)
    xi, w = 0.5 * (xg + 1), 0.5 * wg
    t = np.outer(1 - xi, t1) + np.outer(xi, t2)
    qa, qn = t @ e, t @ n
    H1, H2 = 1 - 3 * xi**2 + 2 * xi**3, l * (xi - 2 * xi**2 + xi**3)
    H3, H4 = 3 * xi**2 - 2 * xi**3, l * (xi**3 - xi**2)
    ref_f = np.zeros(6)
    for k, (Na, Hv, Hm) in enumerate(((1 - xi, H1, H2), (xi, H3, H4))):
        ref_f[3 * k:3 * k + 2] = l * (w @ (qa * Na)) * e + l * (w @ (qn * Hv)) * n
        ref_f[3 * k + 2] = l * (w @ (qn * Hm))
    Le = element_load_matrix(p1, p2, "hermite")[0]
    assert np.allclose(Le @ np.concatenate([t1, t2]), ref_f, rtol=1e-13, atol=1e-15)
    # the total force is the integral of the traction whichever load is used
    for load in ("hermite", "linear"):
        f = element_load_matrix(p1, p2, load)[0] @ np.concatenate([t1, t2])
        assert np.allclose(f[[0, 1]] + f[[3, 4]], 0.5 * l * (t1 + t2), rtol=1e-13)


def test_bisshopp_drucker_table_value():
    """The elastica reference itself, against the published table."""
    x, y = ref.elastica_tip(1.0, L, EI)
    assert abs(y - 0.30172) < ref.TOL_BISSHOPP_DRUCKER
    assert abs((L - x) - 0.05643) < ref.TOL_BISSHOPP_DRUCKER


@pytest.mark.parametrize("load", [1.0, 3.0])
def test_large_tip_load_converges_to_elastica(load):
    """Large deflection (tip rotation ≈ 0.46 and 0.95 rad): the tip position
    converges to the elastica under mesh refinement, at order ≥ 2."""
    P = load * EI / L**2
    x_ref, y_ref = ref.elastica_tip(P, L, EI)
    ns = [2, 4, 8, 16]
    errs = []
    for n in ns:
        xy, _, _ = cantilever_static(L, EI, EA_STIFF, n, tip_force=(0.0, P), load_steps=8)
        errs.append(np.hypot(xy[-1, 0] - x_ref, xy[-1, 1] - y_ref))
    errs = np.array(errs)
    assert np.all(errs[1:] < errs[:-1]), errs
    orders = ref.observed_orders(1.0 / np.array(ns), errs)
    assert orders.min() > ref.ORDER_MIN_ELASTICA, orders
    assert errs[-1] / y_ref < ref.TOL_ELASTICA_FINE
    # and it is far from the linear answer: the test can tell them apart
    assert abs(y_ref - P * L**3 / (3 * EI)) / y_ref > 0.05


def test_newton_is_quadratic():
    """Consistent tangent: once in the basin, each Newton update is of the
    order of the square of the previous one."""
    n = 8
    chain = BeamChain(np.full(n, L / n), 1e3, EI)
    xy = np.stack([np.linspace(L / n, L, n), np.zeros(n)], axis=1)
    th = np.zeros(n)
    Fext = np.zeros(3 * n)
    Fext[-2] = 0.5  # one Newton solve from the straight state (no load stepping)
    upd = []
    for _ in range(12):
        F, K = chain.forces((0, 0), 0.0, xy, th)
        dd = np.linalg.solve(K, Fext - F).reshape(-1, 3)
        upd.append(np.abs(dd).max())
        xy, th = xy + dd[:, :2], th + dd[:, 2]
        if upd[-1] < 1e-13:
            break
    upd = np.array(upd)
    assert upd[-1] < 1e-13, upd
    basin = (upd[:-1] < 1e-2) & (upd[1:] > 1e-14)
    assert basin.any(), upd
    # C in u_{k+1} <= C u_k² mixes units (λ and rad) and EA/EI = 1e3, so it
    # is not O(1); a linearly convergent (inexact-tangent) Newton would give
    # u_{k+1}/u_k² → ∞ instead.
    assert np.all(upd[1:][basin] < 1e3 * upd[:-1][basin] ** 2), upd
    assert upd.size <= 8, upd


@pytest.mark.parametrize(
    "kw",
    [dict(EA=0.0), dict(EA=np.nan), dict(EI=-1.0), dict(EI=np.inf)],
)
def test_bad_section_rejected(kw):
    args = dict(l0=np.full(3, 0.1), EA=1.0, EI=1.0)
    args.update(kw)
    with pytest.raises(ValueError):
        BeamChain(**args)


def test_bad_lengths_rejected():
    with pytest.raises(ValueError):
        BeamChain(np.array([0.1, 0.0]), 1.0, 1.0)
    with pytest.raises(ValueError):
        element_state(np.zeros((1, 2)), np.zeros((1, 2)), [0.0], [0.0], np.ones(1), np.zeros(1), np.zeros(1), np.zeros(1), 1.0, 1.0)
