"""The FSI step's compiled twins and shortcuts give their numpy forms'
numbers bit for bit (the shipped FSI numbers depend on it: the regression
record holds them to 1e-12 and the leading eigenvalue of the beat map
amplifies any round-off): ``_fsi_numba``, the contact kernels of
``_contact_numba``, ``DenseLU``'s direct LAPACK calls, the Hermite load's
blocks and the kept rigid modes."""
import numpy as np
import pytest
import scipy.linalg as sla

from flagenv.physics import SwimmerParams
from flagenv.physics._fsi_numba import all_finite, max_abs, merit_norm, trial_iterate, update_size
from flagenv.physics.beam import element_load_matrix
from flagenv.physics.bem import rigid_modes
from flagenv.physics.errors import SolverError
from flagenv.physics.fsi import FlexibleFSI
from flagenv.physics.fsi_newton import DenseLU
from tests.physics.flex_reference import newton_inputs

COARSE = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=3)


def _deformed(f, rng, scale):
    """Node positions with the hair nodes moved by up to ``scale`` H."""
    pos = f.pos.copy()
    pos[f.topo.n_flag:] += scale * COARSE.H * rng.uniform(-1, 1, size=(pos.shape[0] - f.topo.n_flag, 2))
    return pos


def test_small_kernels_equal_their_numpy_forms():
    rng = np.random.default_rng(0)
    for n in (3, 30, 300):
        x = rng.standard_normal(n) * 10.0 ** rng.integers(-9, 3, n)
        assert max_abs(x) == np.abs(x).max()
        assert all_finite(x)
        H = 0.125
        dd = x.reshape(-1, 3)
        assert update_size(x, x.size, H) == max(np.abs(dd[:, :2]).max() / H, np.abs(dd[:, 2]).max())
        for bad in (np.nan, np.inf, -np.inf):
            y = x.copy()
            y[n // 2] = bad
            assert not all_finite(y)
        y = x.copy()
        y[1] = np.nan
        assert np.isnan(max_abs(y))
    assert max_abs(np.zeros(0)) == 0.0  # np.abs(x).max(initial=0.0) of an empty residual block
    for n in (6, 60, 603):
        res = rng.standard_normal(n) * 10.0 ** rng.integers(-9, 3, n)
        rot = np.arange(2, n - 3, 3)
        r = res.copy()
        r[rot] /= 0.125
        assert merit_norm(res, rot, 0.125) == float(np.linalg.norm(r))
        nd, nr = n - 3, 3
        dw, dtr = rng.standard_normal(n), rng.standard_normal(40)
        dxh, theta, xi, trac = rng.standard_normal(2 * nd // 3), rng.standard_normal(nd // 3), rng.standard_normal(nr), rng.standard_normal(40)
        dpos = (3 * np.arange(nd // 3)[:, None] + np.arange(2)).ravel()
        for alpha in (1.0, 0.5 ** 3, 0.3):
            got = trial_iterate(dxh, theta, xi, trac, dw, dtr, alpha, dpos, rot[:nd // 3], nd)
            ref = (dxh + alpha * dw[dpos], theta + alpha * dw[rot[:nd // 3]], xi + alpha * dw[nd:], trac + alpha * dtr)
            assert all(np.array_equal(a, b) for a, b in zip(got, ref))


def test_contact_kernels_equal_the_numpy_forms():
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16)
    c = f.contact
    rng = np.random.default_rng(1)
    for scale in (0.05, 0.3, 1.0):
        pos = _deformed(f, rng, scale)
        idx = np.sort(rng.choice(c.n_pairs, size=c.n_pairs // 3, replace=False))
        assert np.array_equal(c._distances(pos, idx), c._distances(pos, idx, compiled=False))
        assert np.array_equal(c._distances(pos, None), c._distances(pos, None, compiled=False))
        # the continuous collision test along an update that reaches some pairs
        dpos = np.zeros_like(pos)
        dpos[f.topo.n_flag:] = 0.5 * COARSE.H * rng.uniform(-1, 1, size=(pos.shape[0] - f.topo.n_flag, 2))
        a_c, a_np = c.first_contact(pos, dpos), c.first_contact(pos, dpos, compiled=False)
        assert a_c == a_np
        assert np.isfinite(a_c) or scale < 1.0
        # the neighbour list's bound: the largest displacement from the reference, and the filter
        c.near(pos)
        ref = c._ref_pos
        moved = pos + 0.01 * rng.uniform(-1, 1, size=pos.shape)
        m = c._displacement(moved)
        assert m == float(np.sqrt(np.max(np.einsum("ij,ij->i", moved - ref, moved - ref))))
        from flagenv.physics._contact_numba import pairs_below_numba

        bound = np.median(c._ref_d)
        assert np.array_equal(pairs_below_numba(c._ref_d, 2.0 * m, bound), np.nonzero(c._ref_d - 2.0 * m < bound)[0])


def test_dense_lu_solves_as_scipy_does():
    rng = np.random.default_rng(2)
    A = rng.standard_normal((40, 40)) + 8.0 * np.eye(40)
    b = rng.standard_normal(40)
    B = rng.standard_normal((40, 3))
    lu = DenseLU()
    keep = A.copy()
    f_copy = lu.factorize(A)  # A kept
    assert np.array_equal(A, keep)
    assert np.array_equal(f_copy.solve(b), sla.lu_solve(sla.lu_factor(keep), b))
    assert np.array_equal(f_copy.solve(B), sla.lu_solve(sla.lu_factor(keep), B))
    f_in = lu.factorize(A.copy(), overwrite=True)  # factorised in place as Aᵀ, solved transposed
    ref = sla.lu_solve(sla.lu_factor(keep.T), b, trans=1)
    assert np.array_equal(f_in.solve(b), ref)
    assert np.allclose(keep @ ref, b, rtol=0, atol=1e-12)
    assert lu.nfactor == 2
    S = keep.copy()
    S[:, 5] = 0.0
    with pytest.raises(SolverError, match="singular"):
        lu.factorize(S, context="test")


def test_hermite_load_blocks_and_kept_modes_are_the_reference_numbers():
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16)
    p = f.problem
    pos = _deformed(f, np.random.default_rng(3), 0.3)
    p1, p2 = pos[p.he_a], pos[p.he_b]
    assert np.array_equal(p.element_loads(p1, p2), element_load_matrix(p1, p2, "hermite"))
    # paper mode: U alone, a mode that does not depend on the shape, built once and read-only
    R = p.modes(pos)
    assert np.array_equal(R, rigid_modes(pos, "paper", False, pos[p.topo.flag_nodes].mean(axis=0)))
    assert p.modes(f.pos) is R and not R.flags.writeable
    g = FlexibleFSI(COARSE.replace(mode="free"), 1.0, steps_per_cycle=16).problem
    Rf = g.modes(pos)  # the rotation mode turns about the flagellum's centroid: rebuilt per shape
    assert np.array_equal(Rf, rigid_modes(pos, "free", False, pos[g.topo.flag_nodes].mean(axis=0)))
    assert not np.array_equal(Rf, g.modes(f.pos))


def test_newton_matrix_buffer_is_reused_and_stale_factors_refuse():
    """The Newton matrix is built in one kept buffer (its LU overwrites it):
    the factors of the last matrix solve; an older one's solve raises
    instead of using overwritten factors."""
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16)
    t_new, pos, theta, G, R, Lc, Bv, MR = newton_inputs(f, 0.25)
    Kb = f._beam(pos, theta, f._clamp_angles(t_new), tangent=False)[1]()
    res = np.random.default_rng(4).normal(size=f.ndof + R.shape[1])
    first = f._newton_matrix(Kb, G, Lc, Bv, R, MR, t_new)
    dw1, _ = first(res)
    buf = f.problem._buf
    second = f._newton_matrix(Kb, G, Lc, Bv, R, MR, t_new)
    assert f.problem._buf is buf  # the same memory, factorised again
    dw2, _ = second(res)
    assert np.array_equal(dw1, dw2)  # the same matrix gives the same update
    with pytest.raises(RuntimeError, match="overwritten"):
        first(res)


def test_compiled_chain_load_equals_element_loads_and_bincount():
    """``FSIProblem.chain_load`` (compiled for the Hermite load) is
    ``element_load_matrix`` scattered by ``np.bincount``, bit for bit."""
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16)
    p = f.problem
    pos = _deformed(f, np.random.default_rng(5), 0.3)
    Le = element_load_matrix(pos[p.he_a], pos[p.he_b], "hermite")
    nc, m, q = p.n_chain, 3 * COARSE.n_per_hair, p._chain_cols.shape[1]
    ref = np.bincount(p._chain_load_idx, weights=Le.ravel(), minlength=nc * (m + 1) * q).reshape(nc, m + 1, q)[:, :m, :]
    assert np.array_equal(p.chain_load(pos), ref)


def test_compiled_residual_and_newton_solve_equal_their_numpy_forms():
    """A step's residual (``StepSystem.evaluate``: the beams' compiled pass
    ``_fsi_numba.beam_iterate`` and ``step_residual``) and the Newton
    matrix's blocks and solve (``add_newton_blocks``, ``newton_rhs``,
    ``newton_update``) give the numpy
    forms' numbers bit for bit, at iterates away from the predictor."""
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16)
    f.advance(0.25)
    t_new = f.t + f.dt
    pos, theta = f._predict(t_new)
    u0, Bv, _ = f._velocity_operator(t_new, f.dt, pos)
    sys = f.problem.step_system(t_new, pos, f.pos, pos, u0, Bv)
    rng = np.random.default_rng(6)
    nf = f.topo.n_flag
    for scale in (0.0, 0.02, 0.2):
        dxh = pos[nf:].ravel() - sys.xh_old + scale * COARSE.H * rng.uniform(-1, 1, 2 * f.problem.n_hn)
        th = theta + scale * rng.uniform(-1, 1, theta.size)
        xi, trac = rng.normal(size=sys.nr), rng.normal(size=sys.N)
        new, ref = sys.evaluate(dxh, th, xi, trac), sys.evaluate(dxh, th, xi, trac, compiled=False)
        for a, b in zip((new[0], new[1], new[3]), (ref[0], ref[1], ref[3])):
            assert np.array_equal(a, b)
        Kb_new, Kb_ref = new[2](), ref[2]()
        assert np.array_equal(Kb_new, Kb_ref)
        newton = sys.tangent(Kb_new, DenseLU())
        for rf in (None, rng.normal(size=sys.N)):
            (dw, dt), (dw_ref, dt_ref) = newton(new[1], rf), newton(new[1], rf, compiled=False)
            assert np.array_equal(dw, dw_ref) and np.array_equal(dt, dt_ref)
            assert np.all(np.isfinite(dw)) and np.abs(dw).max() > 0.0
        # the Newton matrix's chain blocks added compiled (``add_newton_blocks``) or by numpy
        dw_c = sys.tangent(Kb_new, DenseLU())(new[1])[0]
        dw_np = sys.tangent(Kb_new, DenseLU(), compiled=False)(new[1], compiled=False)[0]
        assert np.array_equal(dw_c, dw_np)
    with pytest.raises(ValueError, match="collapsed"):
        bad = sys.xh_old.copy().reshape(-1, 2)
        hn = f.topo.hair_nodes[0, 0]
        bad[hn[2] - nf] = bad[hn[1] - nf]  # two nodes of one element at one point
        sys.evaluate(bad.ravel() - sys.xh_old, theta, np.zeros(sys.nr), np.zeros(sys.N))
