"""Envelope theory, paper Eqs. (7)-(9): the reversal root, the algebra from
Eq. (7) to Eq. (9), the smooth (Taylor) limit, power, and input checks."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from flagenv.physics import SwimmerParams
from flagenv.physics.bem import CycleResult
from flagenv.fidelity.envelope import (
    REVERSAL_H_STAR,
    EnvelopeModel,
    envelope_beta,
    envelope_u_star_eq8,
    envelope_velocity,
    power_per_length,
    smooth_velocity,
    u_star,
)
from flagenv.fidelity.rft import RFTSolver

K = OMEGA = 2.0 * math.pi


def test_reversal_root_is_exact():
    assert REVERSAL_H_STAR == (math.sqrt(2.0) - 1.0) / (2.0 * math.pi)
    assert REVERSAL_H_STAR == pytest.approx(0.0659241, abs=1e-7)
    assert abs(u_star(REVERSAL_H_STAR)) < 1e-15
    # the only positive root, and a sign change across it
    assert brentq(u_star, 0.0, 0.5, xtol=1e-15) == pytest.approx(REVERSAL_H_STAR, abs=1e-14)
    assert u_star(REVERSAL_H_STAR - 1e-6) > 0 > u_star(REVERSAL_H_STAR + 1e-6)
    # the other root of 4π²H² + 4πH - 1 is negative
    other = -(math.sqrt(2.0) + 1.0) / (2.0 * math.pi)
    assert abs(1 - 4 * math.pi * other - 4 * math.pi**2 * other**2) < 1e-14


def test_eq9_values():
    assert u_star(0.0) == 1.0
    assert u_star(1 / 8) == pytest.approx(1 - math.pi / 2 - math.pi**2 / 16, rel=1e-15)
    assert u_star(1 / 8) < 0 < u_star(1 / 16)


@pytest.mark.parametrize("An", [0.01, 0.05, 0.2])
@pytest.mark.parametrize("H", [0.0, 0.03, REVERSAL_H_STAR, 0.125, 0.3])
def test_eq7_to_eq9_chain(An, H):
    """Eq. (7) in the paper's form ½kω(At² + An²){√(1-β²) + β} equals the
    expanded form; Eq. (8) divided out and At = 2πAnH* gives Eq. (9),
    independent of An."""
    At = 2.0 * math.pi * An * H
    beta = envelope_beta(At, An)
    paper_form = 0.5 * K * OMEGA * (At**2 + An**2) * (math.sqrt(1 - beta**2) + beta)
    assert envelope_velocity(At, An) == pytest.approx(paper_form, rel=1e-12, abs=1e-14)
    assert envelope_velocity(At, An) / smooth_velocity(An) == pytest.approx(envelope_u_star_eq8(At, An), rel=1e-12, abs=1e-14)
    assert envelope_u_star_eq8(At, An) == pytest.approx(u_star(H), rel=1e-12, abs=1e-14)


def test_smooth_envelope_is_taylor_sheet():
    assert envelope_beta(0.0, 0.05) == -1.0
    for A in (0.01, 0.05, 0.1):
        assert envelope_velocity(0.0, A) == pytest.approx(-0.5 * K * OMEGA * A**2)
        assert smooth_velocity(A) == pytest.approx(-2.0 * math.pi**2 * A**2)


# -- the model ---------------------------------------------------------------
def test_model_cycle_smooth_and_hairy():
    p = SwimmerParams(A=0.05, L=2.0, phases=12)
    res = EnvelopeModel(p).cycle()
    assert isinstance(res, CycleResult)
    assert res.U == pytest.approx(-2.0 * math.pi**2 * 0.05**2) and res.U < 0
    assert res.V == 0.0 and res.Omega == 0.0
    assert res.U_t.shape == (12,) and np.all(res.U_t == res.U)
    assert res.power == pytest.approx(16 * math.pi**3 * 0.05**2 * 2.0)  # 2μω²kA² · L
    assert np.all(res.power_t > 0)
    hairy = EnvelopeModel(p.replace(H=1 / 8, Nm=16)).cycle()
    assert hairy.U > 0  # reversed
    assert hairy.U / res.U == pytest.approx(u_star(1 / 8))
    below = EnvelopeModel(p.replace(H=0.06, Nm=16)).cycle()
    assert below.U < 0


def test_model_U_star_independent_of_A_L_Nm_and_U_quadratic_in_A():
    ref = None
    for A in (0.02, 0.05, 0.1):
        for L in (1.0, 3.0):
            for Nm in (8, 16, 32):
                p = SwimmerParams(A=A, L=L, H=0.1, Nm=Nm)
                Us = EnvelopeModel(p).cycle().U / EnvelopeModel(p.smooth()).cycle().U
                ref = Us if ref is None else ref
                assert Us == pytest.approx(ref, rel=1e-14)
    U1 = EnvelopeModel(SwimmerParams(A=0.02, H=0.1, Nm=16)).cycle().U
    U2 = EnvelopeModel(SwimmerParams(A=0.04, H=0.1, Nm=16)).cycle().U
    assert U2 / U1 == pytest.approx(4.0, rel=1e-14)


def test_power_smooth_matches_taylor_and_rft_calibration():
    """P/L = 2μω²kA² (twice Taylor's per-face rate).  The RFT's default
    Cn = 4μk is calibrated on the same result; check they agree at small A."""
    A = 0.004
    assert power_per_length(A) == pytest.approx(2.0 * OMEGA**2 * K * A**2)
    rft = RFTSolver(SwimmerParams(A=A, L=1.0, n_per_wavelength=128, phases=8)).cycle()
    assert rft.power == pytest.approx(power_per_length(A), rel=2e-3)
    # with hairs the envelope moves more: P grows by (1 + (kH*)²)
    assert power_per_length(A, 0.1) / power_per_length(A) == pytest.approx(1 + (K * 0.1) ** 2)


def test_model_matches_the_paper_sign_convention_through_make_solver():
    from flagenv.fidelity.solve import make_solver

    s = make_solver(SwimmerParams(A=0.05, H=0.125, Nm=16), "envelope")
    assert isinstance(s, EnvelopeModel)
    assert s.cycle(progress=False).U > 0


# -- bad input ---------------------------------------------------------------
def test_flexible_hairs_raise():
    p = SwimmerParams(A=0.05, H=0.125, Nm=16)
    with pytest.raises(ValueError, match="Fm"):
        EnvelopeModel(p, Fm=2.0)

    @dataclasses.dataclass(frozen=True)
    class FlexParams(SwimmerParams):
        Fm: float = 2.0

    with pytest.raises(ValueError, match="Fm"):
        EnvelopeModel(FlexParams(A=0.05, H=0.125, Nm=16))
    # a smooth flagellum has nothing to bend: allowed
    EnvelopeModel(FlexParams(A=0.05, H=0.0, Nm=0)).cycle()
    EnvelopeModel(p, Fm=0.0).cycle()


def test_strict_mode_rejects_sparse_hairs_and_large_amplitude():
    with pytest.raises(ValueError, match="Nm"):
        EnvelopeModel(SwimmerParams(A=0.05, H=0.1, Nm=4), strict=True)
    with pytest.raises(ValueError, match="A="):
        EnvelopeModel(SwimmerParams(A=0.1, H=0.1, Nm=16), strict=True)
    EnvelopeModel(SwimmerParams(A=0.05, H=0.1, Nm=16), strict=True).cycle()


@pytest.mark.parametrize(
    "fn,args,name",
    [
        (u_star, (-0.1,), "H_star"),
        (u_star, (float("nan"),), "H_star"),
        (u_star, ("0.1",), "H_star"),
        (smooth_velocity, (0.0,), "A"),
        (envelope_velocity, (-1.0, 0.1), "At"),
        (envelope_velocity, (0.1, float("inf")), "An"),
        (envelope_u_star_eq8, (0.1, 0.0), "An"),
        (envelope_beta, (0.0, 0.0), "At and An"),
        (power_per_length, (0.05, -0.1), "H_star"),
    ],
)
def test_bad_input_raises_naming_the_parameter(fn, args, name):
    with pytest.raises(ValueError, match=name):
        fn(*args)


def test_bad_params_type_raises():
    with pytest.raises(ValueError, match="params"):
        EnvelopeModel(0.05)
