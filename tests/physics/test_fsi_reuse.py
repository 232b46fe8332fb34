"""The FSI's reuse path (``FlexibleFSI(linear="reuse")``: the Newton matrix
solved by ``linsolve.ReusedLU``) against its LU path (``linear="lu"``)."""
from __future__ import annotations

import numpy as np
import pytest

from flagenv.physics.fsi import FlexibleFSI
from flagenv.physics.fsi_newton import DenseLU
from flagenv.physics.linsolve import FSI_REUSE_MIN_UNKNOWNS, RTOL, ReusedLU, fsi_linear_solver
from flagenv.physics.params import SwimmerParams

U_TOL = 1e-10  # [λ/T] the reuse path's U against the LU path's


def _beat(p, Fm, steps_per_cycle, steps=None):
    """Step both paths in alternation; max |U_reuse − U_LU| [λ/T] (body-frame
    swimming velocity) and the two solvers."""
    lu = FlexibleFSI(p, Fm, steps_per_cycle, linear="lu")
    re = FlexibleFSI(p, Fm, steps_per_cycle, linear="reuse")
    dU = 0.0
    for _ in range(steps_per_cycle if steps is None else steps):
        a, b = lu.step(), re.step()
        assert np.isfinite(b.U)
        dU = max(dU, abs(a.U - b.U))
    return dU, lu, re


def test_reuse_path_gives_the_lu_path_U_over_a_beat():
    """Reference-scene swimmer (A* = 0.1, Nm = 8), flexible (Fm = 1), one beat
    of 32 steps: the same U at every step to 1e-10 λ/T, with the Newton
    matrices solved iteratively on kept factors."""
    p = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=3)
    dU, lu, re = _beat(p, 1.0, 32)
    assert dU <= U_TOL
    ls = re.newton.linear
    assert isinstance(ls, ReusedLU) and isinstance(lu.newton.linear, DenseLU)
    assert ls.niter > ls.nsolve  # the solves iterated on stale factors ...
    assert ls.nfactor < lu.newton.linear.nfactor  # ... in place of most factorisations
    assert ls.nfallback == 0


def test_auto_picks_the_path_by_size_and_bad_choices_are_refused():
    assert isinstance(fsi_linear_solver("auto", FSI_REUSE_MIN_UNKNOWNS - 1), DenseLU)
    assert isinstance(fsi_linear_solver("auto", FSI_REUSE_MIN_UNKNOWNS), ReusedLU)
    assert isinstance(fsi_linear_solver("lu", 10 ** 6), DenseLU)
    assert isinstance(fsi_linear_solver("reuse", 10), ReusedLU)
    p = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=3)
    assert isinstance(FlexibleFSI(p, 1.0).newton.linear, DenseLU)  # shipped scenes keep the LU path
    assert FlexibleFSI(p, 1.0, linear="reuse").solver_options()["linear"] == "reuse"
    with pytest.raises(ValueError, match="linear="):
        FlexibleFSI(p, 1.0, linear="gmres")


def test_kept_factors_survive_a_refilled_buffer():
    """The FSI hands its Newton matrix over with ``overwrite`` and refills the
    same buffer with the next one: the kept factors must not live in it.  A
    nearby matrix in the same buffer is then solved in a few iterations (a
    factorisation left in the buffer would be the new matrix itself, and the
    solve would need tens of iterations or a fallback)."""
    n = 200
    rng = np.random.default_rng(21)
    A0 = np.eye(n) * n ** 0.5 + rng.standard_normal((n, n))
    buf = A0.copy()
    ls = ReusedLU()
    ls.factorize(buf, overwrite=True).solve(rng.standard_normal(n))
    A1 = A0 + 1e-3 * rng.standard_normal((n, n))
    buf[:] = A1
    b = rng.standard_normal(n)
    x = ls.factorize(buf, overwrite=True).solve(b)
    assert np.linalg.norm(b - A1 @ x) <= 1.0001 * RTOL * np.linalg.norm(b)
    assert 1 <= ls.last_iterations <= 6 and ls.nfallback == 0 and ls.nfactor == 1


@pytest.mark.slow
def test_big_scene_reuse_path_gives_the_lu_path_U_over_a_beat():
    """Big scene (L* = 2, Nm = 32, 7 elements per hair: N = 2,051 unknowns),
    32 steps per beat: U within 1e-10 λ/T at every step."""
    p = SwimmerParams(A=0.05, L=2.0, H=0.125, Nm=32, n_per_hair=7, phases=32)
    dU, lu, re = _beat(p, 1.0, 32)
    assert dU <= U_TOL
    assert re.newton.linear.nfactor < lu.newton.linear.nfactor
