"""The reused factorisation (``flagenv.physics.linsolve``) against dense LU,
and the rigid solver's reuse path against its LU path."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from flagenv.physics.bem import RigidBEM
from flagenv.physics.errors import SolverError
from flagenv.physics.linsolve import RTOL, ReusedLU, fgmres
from flagenv.physics.params import SwimmerParams


def _matrix(n, seed, scale=1.0):
    rng = np.random.default_rng(seed)
    return np.eye(n) * n ** 0.5 + scale * rng.standard_normal((n, n))


def test_fgmres_reaches_rtol_on_the_true_residual():
    A = _matrix(120, 0)
    b = np.random.default_rng(1).standard_normal(120)
    P = sla.lu_factor(A + 0.3 * _matrix(120, 2, 0.2))  # an inexact preconditioner
    x, its, res = fgmres(A, b, lambda v: sla.lu_solve(P, v), rtol=1e-12)
    assert res <= 1e-12
    assert np.linalg.norm(b - A @ x) <= 1e-12 * np.linalg.norm(b)
    assert 2 <= its < 60  # it had to iterate, and converged


def test_reused_lu_matches_lu_within_the_bound_and_refactorises_when_stale():
    n = 150
    rng = np.random.default_rng(3)
    A0 = _matrix(n, 4)
    drift = rng.standard_normal((n, n))
    ls = ReusedLU(stale_iters=12)
    its = []
    for k in range(8):
        A = A0 + 0.6 * k * drift  # each matrix further from the factorised one
        b = rng.standard_normal(n)
        x = ls.factorize(A.copy(), overwrite=True).solve(b)
        its.append(ls.last_iterations)
        exact = np.linalg.solve(A, b)
        bound = ls.row_bound(A, b, 0)
        assert abs(x[0] - exact[0]) <= bound + 1e-15
        assert np.linalg.norm(b - A @ x) <= 1.0001 * RTOL * np.linalg.norm(b)
    assert its[0] == 0  # the first one is a fresh LU
    assert ls.nstale >= 1 and ls.nfactor == 1 + ls.nstale + ls.nfallback
    assert max(its) <= ls.max_iter


def test_relabelled_level_makes_the_preconditioner_exact():
    n = 90
    rng = np.random.default_rng(5)
    A_prev = _matrix(n, 6)
    pi = rng.permutation(n)
    A = A_prev[np.ix_(pi, pi)].copy()
    rows, cols = np.array([3, 40]), np.array([7, 8, 60])
    A[rows, :] += rng.standard_normal((2, n))
    A[:, cols] += rng.standard_normal((n, 3))
    relabel = pi.copy()
    relabel[[10, 11]] = -1  # two indices without counterpart: their rows and columns count as changed
    A[[10, 11], :] += 1.0
    A[:, [10, 11]] -= 1.0
    ls = ReusedLU()
    prev = ls.factorize(A_prev, keep=True)
    b = rng.standard_normal(n)
    x = ls.factorize(A, relabel=relabel, like=prev, changed_rows=rows, changed_cols=cols).solve(b)
    assert ls.nlevel == 1 and ls.nfactor == 1
    assert ls.last_iterations <= 2
    assert np.allclose(x, np.linalg.solve(A, b), rtol=0, atol=1e-10)


def test_a_wrong_relabel_claim_still_gives_the_answer():
    n = 80
    rng = np.random.default_rng(7)
    A_prev = _matrix(n, 8)
    A = A_prev + 0.5 * rng.standard_normal((n, n))  # changed everywhere, claimed nowhere
    ls = ReusedLU()
    prev = ls.factorize(A_prev, keep=True)
    b = rng.standard_normal(n)
    x = ls.factorize(A, relabel=np.arange(n), like=prev).solve(b)
    assert np.linalg.norm(b - A @ x) <= 1.0001 * RTOL * np.linalg.norm(b)


def test_bad_input_is_refused():
    with pytest.raises(ValueError):
        ReusedLU(precision="half")
    with pytest.raises(ValueError):
        ReusedLU(rtol=1e-3)
    ls = ReusedLU()
    with pytest.raises(ValueError):
        ls.factorize(np.zeros((3, 4)))
    prev = ls.factorize(np.eye(4), keep=True)
    with pytest.raises(ValueError, match="one to one"):
        ls.factorize(np.eye(4), relabel=np.array([0, 0, 1, 2]), like=prev)
    with pytest.raises(SolverError):
        ReusedLU().factorize(np.zeros((3, 3)))


# A scene whose phases are translates of each other away from the ends:
# L* = 4, 8 phases, 32 elements per λ (a phase moves the wave 4 elements) and hairs
# λ/8 apart (one hair per phase).
_SCENE = SwimmerParams(A=0.05, L=4.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=2, phases=8)


@pytest.mark.parametrize("changes", [{}, {"H_top": 0.125, "H_bottom": 0.0625, "mode": "free"}])
def test_reuse_path_gives_the_lu_path_answer_over_a_cycle(changes):
    p = _SCENE.replace(**changes)
    lu = RigidBEM(p, reuse=False).cycle()
    solver = RigidBEM(p, reuse=True)
    re = solver.cycle()
    c = re.counters
    assert c["nreuse_assemble"] == p.phases - 1  # every phase after the first copied its predecessor's G
    assert c["nlevel"] >= p.phases - 2 and c["nlu"] <= 2
    np.testing.assert_allclose(re.U_t, lu.U_t, rtol=0, atol=1e-10)  # [λ/T]
    np.testing.assert_allclose(re.Omega_t, lu.Omega_t, rtol=0, atol=1e-10)  # [rad/T]
    np.testing.assert_allclose(re.power_t, lu.power_t, rtol=1e-10)
    again = solver.cycle()  # a repeated cycle costs the cached solutions only
    assert again.counters["nassemble"] == c["nassemble"] and again.U == re.U


def test_reuse_is_off_below_the_threshold_and_with_walls():
    env = SwimmerParams(A=0.05, H=0.125, Nm=16)
    assert not RigidBEM(env).reuse_active
    from flagenv.physics.channel import ChannelBEM

    assert ChannelBEM.supports_walls
    with pytest.raises(ValueError):
        RigidBEM(env, reuse="yes")


@pytest.mark.slow
def test_big_scene_reuse_path_equals_the_lu_path():
    """L* = 4, Nm = 32 (4,099 unknowns), ten phases: U within 1e-10 λ/T."""
    p = SwimmerParams(A=0.05, L=4.0, H=0.125, Nm=32, n_per_hair=7, phases=32)
    lu, re = RigidBEM(p, reuse=False), RigidBEM(p, reuse=True)
    for k in range(10):
        a, b = lu.solve_phase(k / 32), re.solve_phase(k / 32)
        assert abs(a.U - b.U) <= 1e-10
    assert re.nreuse_assemble == 9 and re.linear.nlevel >= 8


def test_reused_lu_plugs_into_the_fsi_newton_solve():
    """``ReusedLU`` as the FSI's linear solver (``fsi_newton.LinearSolver``):
    the same U step by step within 1e-10 λ/T, with fewer factorisations."""
    from flagenv.physics.fsi import FlexibleFSI

    p = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=3)
    ref, new = FlexibleFSI(p, Fm=1.0, steps_per_cycle=32), FlexibleFSI(p, Fm=1.0, steps_per_cycle=32)
    new.newton.linear = ReusedLU()
    for _ in range(8):
        assert abs(ref.step().U - new.step().U) <= 1e-10
    assert new.newton.linear.niter > 0
    assert new.newton.linear.nfactor < ref.newton.linear.nfactor


def test_single_precision_factors_still_reach_rtol():
    n = 120
    rng = np.random.default_rng(11)
    A0 = _matrix(n, 12)
    ls = ReusedLU(precision="single")
    for k in range(3):
        A = A0 + 0.05 * k * rng.standard_normal((n, n))
        b = rng.standard_normal(n)
        x = ls.factorize(A).solve(b)
        assert np.linalg.norm(b - A @ x) <= 1.0001 * RTOL * np.linalg.norm(b)
        assert ls.last_iterations >= 1  # float32 factors are never exact: FGMRES always iterates
    assert ls.nfactor == 1 and ls.nfallback == 0


def test_a_phase_step_without_the_symmetry_is_factorised_afresh():
    p = _SCENE.replace(phases=6)  # the wave travels 32/6 elements per phase: no node maps
    lu = RigidBEM(p, reuse=False).cycle()
    re = RigidBEM(p, reuse=True).cycle()
    assert re.counters["nreuse_assemble"] == 0 and re.counters["nlu"] == p.phases and re.counters["niter"] == 0
    np.testing.assert_allclose(re.U_t, lu.U_t, rtol=0, atol=1e-12)
