"""The transient reduced model of the flexible hairs
(flagenv/fidelity/transient.py): calibration from a step-response table (a
small synthetic file in a tmp dir, in the format the FSI step responses are
written in), the relaxation law, softening vs stiffening, the quasi-static
limit and the batched path."""
import json
import math

import numpy as np
import pytest

from flagenv.fidelity import transient as TR
from flagenv.fidelity.stiffness_map import StiffnessMap


def synthetic_map():
    """TEST DATA ONLY: U rises with H and falls with ln Fm, smoothly."""
    H = np.linspace(0.0, 0.125, 6)
    Fm = np.geomspace(0.01, 10.0, 7)
    ph = np.arange(8) / 8
    U = (0.3 * H[:, None, None] - 0.03) / (1.0 + Fm[None, :, None]) ** 0.5 + 0.001 * np.cos(4 * np.pi * ph)
    P = 1.2 + H[:, None, None] * (1 + 0 * Fm[None, :, None]) + 0.0 * ph
    fixed = dict(A=0.05, L=1.0, Nm=16, mode="paper", domain="finite", n_per_wavelength=64, phases=8, fsi={})
    return StiffnessMap({"H": H, "Fm": Fm}, fixed, 8, {"U_t": U, "power_t": P}, {"source_fidelity": "synthetic"})


def row(Fm_a, Fm_b, tau, *, table=None, H=0.125, n=12, kind="Fm"):
    d = "softening" if Fm_b > Fm_a else "stiffening"
    U_beat = (TR.predict_U_beat(table, H, math.log(Fm_a), math.log(Fm_b), tau, n).tolist()
              if table is not None else [0.0] * n)
    return {"kind": kind, "H_a": H, "H_b": H, "Fm_a": Fm_a, "Fm_b": Fm_b, "direction": d, "U_a": 0.0, "U_b": 0.0,
            "U_beat": U_beat, "beats_to_90": tau * math.log(10), "rate": math.exp(-1 / tau), "tau_beats": tau}


def write(tmp_path, rows):
    p = tmp_path / "step_response.json"
    p.write_text(json.dumps({"format": TR.STEP_RESPONSE_FORMAT, "provenance": {"source": "synthetic"},
                             "swimmer": {}, "steps_per_cycle": 64, "rows": rows}))
    return p


def test_rates_from_rows_per_direction_and_target(tmp_path):
    rows = [row(0.01, 10.0, 8.0), row(0.01, 1.0, 4.0), row(10.0, 0.01, 1.5), row(1.0, 0.01, 2.5),
            row(0.1, 0.01, 2.0)]
    rates = TR.fit_rates(TR.load_step_response(write(tmp_path, rows)))
    assert rates.tau_at("softening", math.log(10.0)) == pytest.approx(8.0)
    assert rates.tau_at("softening", math.log(1.0)) == pytest.approx(4.0)
    assert rates.tau_at("softening", 0.5 * (math.log(1.0) + math.log(10.0))) == pytest.approx(6.0)  # linear in ln Fm*
    # three stiffening rows to the same Fm_b: averaged in ln tau
    assert rates.tau_at("stiffening", math.log(0.01)) == pytest.approx((1.5 * 2.5 * 2.0) ** (1 / 3))
    assert rates.tau_at("softening", math.log(100.0)) == pytest.approx(8.0)  # held at the end value
    assert rates.calibrated_range()["softening"] == pytest.approx((1.0, 10.0))


def test_rate_only_rows_and_undecayed_rows(tmp_path):
    r1 = {**row(0.01, 10.0, 5.0), "tau_beats": float("nan")}  # tau from the rate
    r2 = {**row(10.0, 0.01, 2.0), "tau_beats": None, "rate": 1.0, "beats_to_90": None}  # no decay: skipped
    r3 = row(1.0, 0.1, 2.0)
    # settled within two beats: too short for a rate fit, tau from beats_to_90 = tau ln 10
    r4 = {**row(0.1, 0.01, 9.0), "tau_beats": float("nan"), "rate": float("nan"), "beats_to_90": 2.0}
    rates = TR.fit_rates([r1, r2, r3, r4])
    assert rates.tau_at("softening", 0.0) == pytest.approx(5.0)
    assert len(rates.skipped) == 1 and rates.skipped[0]["row"] == 1
    assert rates.tau_at("stiffening", math.log(0.01)) == pytest.approx(2.0 / math.log(10.0))
    assert [r["from"] for r in rates.rows] == ["rate", "tau_beats", "beats_to_90"]
    with pytest.raises(ValueError, match="stiffening"):
        TR.fit_rates([r1])


def test_fit_through_the_table_recovers_tau():
    """Rows whose U_beat this model made with tau = 6 (softening) and 1.5
    (stiffening): the least-squares fit through the table gives them back,
    even though the rows' own tau_beats say otherwise."""
    table = synthetic_map()
    rows = [{**row(0.01, 10.0, 6.0, table=table), "tau_beats": 99.0},
            {**row(10.0, 0.01, 1.5, table=table), "tau_beats": 99.0}]
    outside = {**row(0.01, 100.0, 7.0), "U_beat": [0.0] * 3}  # beyond the table's Fm: its own tau
    rates = TR.fit_rates(rows + [outside], table=table)
    assert rates.tau_at("softening", math.log(100.0)) == pytest.approx(7.0)
    assert rates.tau_at("softening", math.log(10.0)) == pytest.approx(6.0, rel=1e-4)
    assert rates.tau_at("stiffening", math.log(0.01)) == pytest.approx(1.5, rel=1e-4)
    assert "least squares" in rates.method


def test_prediction_reaches_the_table_end_without_leaving_it():
    """A softening into the table's last Fm (10): after many beats the
    hidden state is ln 10 to rounding, and exp(ln 10) > 10 in floating
    point.  The prediction must still answer (it once raised OutOfGridError
    while fitting the shipped step responses) and equal the table's gait."""
    table = synthetic_map()
    k = np.arange(80.0)
    phi = math.log(10.0) + (math.log(1.0) - math.log(10.0)) * np.exp(-(k + 0.5) / 2.0)
    assert np.exp(phi).max() > 10.0  # the rounding this test is about
    U = TR.predict_U_beat(table, 0.125, math.log(1.0), math.log(10.0), 2.0, 80)
    assert np.all(np.isfinite(U))
    assert U[-1] == pytest.approx(table.interpolate("U_t", H=0.125, Fm=10.0).mean(), rel=1e-12)
    rates = TR.fit_rates([row(1.0, 10.0, 2.0, table=table, n=80), row(10.0, 1.0, 1.0, table=table)], table=table)
    assert rates.tau_at("softening", math.log(10.0)) == pytest.approx(2.0, rel=1e-3)


def test_relaxation_law_scalar_and_batched():
    table = synthetic_map()
    rates = TR.fit_rates([row(0.01, 10.0, 4.0), row(10.0, 0.01, 1.0)])
    m = TR.HairModel(table, "transient", rates)
    a, b = math.log(0.01), math.log(10.0)
    phi = a
    for _ in range(8):  # eight quarter beats toward the floppy end
        mid, phi = m.relax(phi, b, 0.25)
    assert phi == pytest.approx(b + (a - b) * math.exp(-2.0 / 4.0), rel=1e-12)
    # stiffening is faster here, and takes the stiffening rate
    _, back = m.relax(b, a, 1.0)
    assert back == pytest.approx(a + (b - a) * math.exp(-1.0), rel=1e-12)
    # batched: each env its own direction
    ph = np.array([a, b, 0.0])
    tg = np.array([b, a, 0.0])
    mid, end = m.relax(ph, tg, 1.0)
    np.testing.assert_allclose(end, [b + (a - b) * math.exp(-0.25), a + (b - a) * math.exp(-1.0), 0.0], rtol=1e-12)
    np.testing.assert_allclose(mid[:2], [b + (a - b) * math.exp(-0.125), a + (b - a) * math.exp(-0.5)], rtol=1e-12)
    # the quasi-static model answers at once; the target is floored at the table's stiffest Fm
    q = TR.HairModel(table, "quasistatic")
    assert q.relax(a, b, 0.25) == (b, b)
    assert q.target(-math.inf) == pytest.approx(math.log(0.01))
    np.testing.assert_allclose(q.target(np.array([-50.0, 0.0])), [math.log(0.01), 0.0])
    with pytest.raises(ValueError, match="rates"):
        TR.HairModel(table, "transient")


def test_bad_or_missing_step_response(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"step_response\.py"):
        TR.load_step_response(tmp_path / "nope.json")
    p = tmp_path / "bad.json"
    p.write_text(json.dumps({"format": "other"}))
    with pytest.raises(ValueError, match="format"):
        TR.load_step_response(p)
    p.write_text(json.dumps({"format": TR.STEP_RESPONSE_FORMAT, "rows": [{"kind": "Fm"}]}))
    with pytest.raises(ValueError, match="lacks"):
        TR.load_step_response(p)
