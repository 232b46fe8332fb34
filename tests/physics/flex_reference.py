"""Analytic references and the tolerances of the flexible-mastigoneme tests
(tests/physics/test_beam.py, tests/physics/test_fsi.py), kept in one place.

Every tolerance below is a bound the solver must meet, not a fitted value;
the comment beside each says where it comes from.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

# --- beam statics ---------------------------------------------------------
TOL_LINEAR_TIP = 1e-6  # nodal exactness of cubic Hermite elements for a tip load (small-load limit)
LINEAR_LOAD = 1e-5  # P L²/EI of the "small" load: geometric nonlinearity ~ (PL²/EI)² ≪ TOL_LINEAR_TIP
TOL_TANGENT_FD = 1e-6  # relative error of the tangent vs central differences (step 1e-6)
ORDER_MIN_UNIFORM = 1.9  # observed order for uniform load with the paper's load vector (expected 2)
ORDER_MIN_ELASTICA = 1.9  # observed order of the large-deflection tip position (≥ 2 expected)
TOL_ELASTICA_FINE = 1e-5  # finest mesh vs the elastica (relative, tip deflection)
TOL_BISSHOPP_DRUCKER = 2e-5  # published table value has 5 digits
ELASTICA_TOL_IVP = 1e-12  # rtol/atol of the shooting integration

# --- FSI ------------------------------------------------------------------
TOL_RIGID_LIMIT = 0.01  # issue 3: FSI at Fm = 1e-3 within 1 % of the rigid BEM
# backward Euler: Δt order 1 asymptotically; at 64-256 steps per cycle the
# observed order is ~1.5 (a second-order part is still visible), so the band
# admits 0.8-1.8 and rejects both a non-converging (≤ 0.8) and a second-order
# (≥ 1.8, e.g. the hair dynamics frozen out) result
ORDER_DT_MIN, ORDER_DT_MAX = 0.8, 1.8
ISOLATED_RATIO_MAX = 0.25  # isolated hair deforms "far less": below a quarter of the beating-flagellum value


def elastica_tip(load: float, L: float = 1.0, EI: float = 1.0):
    """Tip position (x, y) [λ] of an inextensible cantilever clamped at the
    origin along +x under a dead tip force ``load`` [μλ/T] in +y.

    Euler's elastica: with θ(s) the tangent angle, the bending moment
    EI θ' = P (x_tip - x(s)) gives θ'' = -(P/EI) cos θ, θ(0) = 0 (clamped)
    and θ'(L) = 0 (no tip moment).  Shooting on θ'(0) with scipy's solve_ivp
    and brentq.
    """
    a = load / EI

    def rhs(s, y):
        th, k, x, yy = y
        return [k, -a * math.cos(th), math.cos(th), math.sin(th)]

    def end(k0):
        sol = solve_ivp(rhs, (0.0, L), [0.0, k0, 0.0, 0.0], rtol=ELASTICA_TOL_IVP, atol=ELASTICA_TOL_IVP, method="DOP853")
        return sol.y[:, -1]

    # θ'(0) = moment at the root / EI = a·x_tip ∈ (0, a L]
    k0 = brentq(lambda k: end(k)[1], 1e-12 * a, a * L, xtol=1e-14, rtol=1e-14)
    y = end(k0)
    return float(y[2]), float(y[3])


def observed_orders(hs, errs):
    """log2-ratio orders between successive refinements."""
    hs, errs = np.asarray(hs, float), np.abs(np.asarray(errs, float))
    return np.log(errs[:-1] / errs[1:]) / np.log(hs[:-1] / hs[1:])


def stability_cases():
    """The extreme cases of issues 3 and 10 on the coarse test mesh (32
    elements per wavelength, 3 per hair or as many as the hair spacing
    needs): (label, params, Fm, steps_per_cycle, beats, in_box), in_box
    meaning inside issue 10's box (Fm 1e-4..1e3, H* <= 0.25, Nm <= 16,
    A* <= 0.2), where no contact failure is allowed.  Shared by
    tests/physics/test_fsi.py and scripts/bench_fsi.py --stability."""
    from flagenv.physics import SwimmerParams

    coarse = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=3)
    return [
        ("Fm=1e-4", coarse, 1e-4, 32, 3, True),
        ("Fm=1e3", coarse, 1e3, 32, 3, True),
        ("S=8", coarse, 1.0, 8, 3, True),
        ("S=400", coarse, 1.0, 400, 3, True),
        ("Fm=10 H*=0.25", coarse.replace(H=0.25, n_per_hair=4), 10.0, 32, 3, True),
        ("Fm=1e3 H*=0.25 Nm=16", coarse.replace(H=0.25, Nm=16, n_per_hair=7), 1e3, 32, 1, True),
        ("Fm=1e-4 H*=0.25 Nm=16", coarse.replace(H=0.25, Nm=16, n_per_hair=7), 1e-4, 32, 1, True),
        # (hair elements may not be longer than the hair spacing: params rule)
        ("H*=0.3", coarse.replace(H=0.3, n_per_hair=4), 1.0, 32, 3, False),
        ("Nm=32", coarse.replace(Nm=32, n_per_hair=8), 1.0, 32, 1, False),
        ("A*=0.2", coarse.replace(A=0.2), 1.0, 32, 3, True),
        ("Fm=1e3 A*=0.2 Nm=16", coarse.replace(A=0.2, Nm=16, n_per_hair=3), 1e3, 32, 1, True),
        ("Fm=1e-4 A*=0.2 H*=0.25 Nm=16", coarse.replace(A=0.2, H=0.25, Nm=16, n_per_hair=7), 1e-4, 32, 1, True),
    ]


# Box corners that still fail (issue 10, open): straight hairs perpendicular to
# the flagellum cross each other at every phase when H exceeds the crest's
# radius of curvature 1/(A k²) (0.127 λ at A* = 0.2), so a start from straight
# hairs is not a body there.
KNOWN_BOX_FAILURES = {"Fm=1e-4 A*=0.2 H*=0.25 Nm=16": "straight hairs cross at every phase (H > 1/(A k²))"}


def box_corner_cases():
    """The two corners of the box (Fm <= 1e3, H* <= 0.25, Nm <= 16,
    A* <= 0.2) that `flagenv velocity ... --fidelity fsi` found hardest, at
    the CLI's resolution (64 elements per λ, the default hairs): (label,
    params, Fm, FlexibleFSI options beyond the CLI's, known failure or
    None).  Shared by tests/physics/test_fsi_box_corner.py and
    scripts/bench_fsi.py --stability."""
    from flagenv.physics import SwimmerParams
    from flagenv.physics.params import default_n_per_hair

    def cli(A, H, Nm):
        return SwimmerParams(A=A, L=1.0, H=H, Nm=Nm, n_per_hair=default_n_per_hair(H, Nm))

    return [
        ("A*=0.2 H*=0.125 Nm=8 Fm=100", cli(0.2, 0.125, 8), 100.0, {},
         "the last hair folds round the flagellum's free end, where the discrete drag M G⁻¹ loses positivity "
         "(the smallest eigenvalue of its symmetric part, on the end node and that hair, falls from +0.022 "
         "to −31 at t = 2.38 T and −1450 at 2.58 T): Newton fails in beat 3; with twice the contact range "
         "(contact_delta = 0.0125 λ) it converges"),
        ("A*=0.2 H*=0.125 Nm=8 Fm=100 contact_delta=0.0125", cli(0.2, 0.125, 8), 100.0,
         {"contact_delta": 0.0125}, None),
        ("A*=0.05 H*=0.25 Nm=16 Fm=1e3", cli(0.05, 0.25, 16), 1000.0, {}, None),
    ]


def newton_inputs(f, t_advance: float):
    """The pieces of one Newton matrix of FSI ``f`` after ``f.advance(t_advance)``
    [T]: (t_new, pos, theta, G, R, Lc, Bv, MR) at the next step's predicted
    geometry, as the step builds them (for tests of ``_newton_matrix``)."""
    f.advance(t_advance)
    t_new = f.t + f.dt
    pos, theta = f._predict(t_new)
    G, R, Mb = f._fluid(pos, t_new)
    Lc = f._chain_load(pos)
    _, Bv, _ = f._velocity_operator(t_new, f.dt, pos)
    return t_new, pos, theta, G, R, Lc, Bv, f._mkron(Mb, R)
