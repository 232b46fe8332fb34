"""The paper's trends with rigid mastigonemes (Figs. 3, 4a, 4b), at the
default resolution with 16 phases (the cycle average converges spectrally in
the phase count: 16 vs 32 phases agree to ~1e-9)."""
import functools

import numpy as np
import pytest

from flagenv.physics import RigidBEM, SwimmerParams
from flagenv.physics.params import default_n_per_hair

from .tolerances import NM_SATURATION_RTOL, QUADRATIC_SLOPE_TOL, U_STAR_A_REL_SPREAD


@functools.lru_cache(maxsize=None)
def U(A=0.05, L=1.0, H=0.0, Nm=16, domain="finite"):
    p = SwimmerParams(A=A, L=L, H=H, Nm=Nm if H > 0 else 0, domain=domain, phases=16,
                      n_per_hair=default_n_per_hair(H, Nm))
    return RigidBEM(p).cycle().U


def U_star(H, **kw):
    return U(H=H, **kw) / U(**kw)


def test_smooth_swims_against_the_wave():
    assert U() < 0


def test_direction_reverses_between_1_32_and_3_32():
    assert U(H=1 / 32) < 0 < U(H=3 / 32)


def test_U_star_is_linear_in_H():
    Hs = np.array([1 / 32, 1 / 16, 3 / 32, 1 / 8])
    us = np.array([U_star(h) for h in Hs])
    slope, icpt = np.polyfit(Hs, us, 1)
    resid = us - (slope * Hs + icpt)
    assert slope < 0
    assert np.max(np.abs(resid)) < 0.02 * (us.max() - us.min())


def test_U_star_nearly_independent_of_A():
    us = np.array([U_star(0.125, A=a) for a in (0.025, 0.05, 0.1)])
    assert np.all(us < 0)
    assert (us.max() - us.min()) / abs(us.mean()) < U_STAR_A_REL_SPREAD


@pytest.mark.parametrize("H", [0.0, 0.125])
def test_U_quadratic_in_A_at_small_A(H):
    slope = np.log(U(A=0.025, H=H) / U(A=0.0125, H=H)) / np.log(2.0)
    assert abs(slope - 2.0) < QUADRATIC_SLOPE_TOL


def test_U_saturates_in_Nm():
    u = [U(H=0.125, Nm=n) for n in (4, 8, 16, 32)]
    assert u[0] < u[1] < u[2]
    assert abs(u[2] - u[3]) / abs(u[3]) < NM_SATURATION_RTOL


def test_smooth_flagellum_tends_to_the_periodic_sheet_as_L_grows():
    sheet = U(domain="periodic")
    gaps = [abs(U(L=L) - sheet) / abs(sheet) for L in (1.0, 2.0, 4.0)]
    assert gaps[0] > gaps[1] > gaps[2]
    assert all(U(L=L) < 0 for L in (1.0, 2.0, 4.0))
