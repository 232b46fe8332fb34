"""``flagenv velocity --fidelity fsi --domain channel`` with rows of different
height at a turned, off-centre pose: the FSI takes unequal rows through
``make_solver`` and the CLI, reports body-frame (U, V, Ω) with the lab
components beside them, and obeys the mirror y → −y (rows swapped at
(−y₀, −θ): U the same, V and Ω opposite)."""
import json

import pytest

from flagenv.cli import main
from flagenv.physics.bem import body_to_lab

# coarse: 16 elements per λ, Nm = 4, 2 elements per hair, 16 FSI steps per beat (~2 s a solve)
BASE = ["velocity", "--domain", "channel", "--W", "2", "--mode", "free", "--Nm", "4", "--n-per-wavelength", "16",
        "--n-per-hair", "2", "--phases", "4", "--steps-per-cycle", "16", "--fidelity", "fsi", "--Fm", "0.5",
        "--json"]


def _run(capsys, top, bottom, y0, theta):
    assert main(BASE + ["--H-top", str(top), "--H-bottom", str(bottom), "--y0", str(y0), "--theta", str(theta)]) == 0
    return json.loads(capsys.readouterr().out)


def test_fsi_unequal_rows_in_the_channel_body_frame_and_mirror(capsys):
    a = _run(capsys, 0.125, 0.0625, 0.3, 0.4)
    assert a["fidelity"] == "fsi" and a["frame"] == "body" and a["converged"]
    assert (a["H_top"], a["H_bottom"], a["theta"], a["y0"]) == (0.125, 0.0625, 0.4, 0.3)
    # body frame, the lab components (along and across the channel) beside them
    U_lab, V_lab = body_to_lab(a["U"], a["V"], 0.4)
    assert a["U_lab"] == pytest.approx(U_lab, rel=1e-12, abs=1e-15)
    assert a["V_lab"] == pytest.approx(V_lab, rel=1e-12, abs=1e-15)
    assert abs(a["Omega"]) > 1e-3 and abs(a["V"]) > 1e-5  # unequal rows, turned: it turns and drifts
    # the mirror image: rows swapped at (−y0, −θ)
    b = _run(capsys, 0.0625, 0.125, -0.3, -0.4)
    scale = abs(a["Omega"])
    assert b["U"] == pytest.approx(a["U"], abs=1e-6 * scale)
    assert b["V"] == pytest.approx(-a["V"], abs=1e-6 * scale)
    assert b["Omega"] == pytest.approx(-a["Omega"], abs=1e-6 * scale)
