"""The step-response analysis (flagenv/fidelity/step_response.py): the
settle-time and rate fits against closed-form decays, and one real switch
on a coarse swimmer."""
import math

import numpy as np
import pytest

from flagenv.fidelity import step_response as sr


@pytest.mark.parametrize("rho", [0.3, 0.8, 0.95])
def test_fit_rate_recovers_a_geometric_decay(rho):
    n = np.arange(1, 41)
    d = 2.0 * rho**n
    got, used = sr.fit_rate(d, lo=1e-12)
    assert used >= 3
    assert got == pytest.approx(rho, rel=1e-10)


def test_fit_rate_reads_the_slow_mode_of_a_two_mode_decay():
    # a fast mode on top of a slow one: the tail fit must return the slow rate
    n = np.arange(1, 61)
    d = 1.0 * 0.2**n + 0.05 * 0.9**n
    got, _ = sr.fit_rate(d, lo=1e-12)
    assert got == pytest.approx(0.9, rel=1e-6)


def test_fit_rate_needs_three_beats_above_the_floor():
    got, used = sr.fit_rate([1.0, 1e-9, 1e-10], lo=1e-6)
    assert math.isnan(got) and used < 3


def test_beats_to_90_of_an_exponential_approach():
    # U_n = U_b + (U_a - U_b) rho^n: within 10 % from the first n with rho^n <= 0.1
    rho, U_a, U_b = 0.8, 0.02, -0.05
    n = np.arange(1, 60)
    U = U_b + (U_a - U_b) * rho**n
    want = math.ceil(math.log(0.1) / math.log(rho))
    assert sr.beats_to_fraction(U, U_a, U_b, 0.9) == want


def test_beats_to_90_counts_an_overshoot_that_leaves_the_band():
    U_a, U_b = 0.0, 1.0
    U = [0.95, 1.3, 1.05, 1.0, 1.0]  # inside, out (overshoot by 30 %), then inside
    assert sr.beats_to_fraction(U, U_a, U_b, 0.9) == 3
    assert math.isnan(sr.beats_to_fraction([0.2, 0.5], U_a, U_b, 0.9))


def test_an_H_step_must_keep_the_material():
    row = {"kind": "H", "H_a": 0.125, "H_b": 0.0625, "Fm_a": 1.0, "Fm_b": 1.0}
    with pytest.raises(ValueError, match="keeps the material"):
        sr.run_step(dict(sr.ENV_SWIMMER), row)


def test_the_default_table_covers_every_level_both_ways():
    rows = sr.default_rows()
    fm = [r for r in rows if r["kind"] == "Fm"]
    assert {r["Fm_a"] for r in fm} | {r["Fm_b"] for r in fm} == set(sr.FM_LEVELS) | set(sr.ENV_FM_LEVELS)
    pairs = {(r["Fm_a"], r["Fm_b"]) for r in fm}
    assert len(pairs) == len(fm)  # no switch twice
    assert all((b, a) in pairs for a, b in pairs)
    # every ordered pair of the environments' levels, which run from 0.01 to 10 ln-uniformly
    assert sr.ENV_FM_LEVELS[0] == pytest.approx(0.01) and sr.ENV_FM_LEVELS[-1] == pytest.approx(10.0)
    assert all((a, b) in pairs for a in sr.ENV_FM_LEVELS for b in sr.ENV_FM_LEVELS if a != b)
    for r in rows:
        if r["kind"] == "H":
            assert r["Fm_b"] == pytest.approx(r["Fm_a"] * (r["H_b"] / r["H_a"]) ** 3)


@pytest.mark.slow
def test_a_real_switch_relaxes_toward_the_settled_gait(tmp_path):
    """Coarse swimmer, Fm 0.1 -> 2: the hair state approaches the settled
    state at Fm = 2 (its distance falls by an order of magnitude), and U per
    beat ends closer to the settled U_b than it started."""
    sw = dict(A=0.1, L=1.0, Nm=8, H=0.125, n_per_wavelength=24, n_per_hair=3)
    row = {"kind": "Fm", "H_a": 0.125, "H_b": 0.125, "Fm_a": 0.1, "Fm_b": 2.0}
    out = sr.run_step(sw, row, steps_per_cycle=32, max_beats=25, cache_dir=tmp_path)
    d = np.asarray(out["state_dist"])
    assert np.all(np.isfinite(d)) and np.all(np.isfinite(out["U_beat"]))
    assert d[-1] < 0.1 * d[0]
    U = np.asarray(out["U_beat"])
    assert abs(U[-1] - out["U_b"]) < 0.2 * abs(out["U_b"] - out["U_a"])
    assert out["direction"] == "softening"
    assert len(out["U_step"]) == 2 * 32
