"""``flagenv velocity --domain channel`` (issue 12): the JSON's channel keys,
and its bad input (one line, exit 2, before any solve)."""
import json
import math
import time

import pytest

from flagenv.cli import main

CH = ["velocity", "--domain", "channel", "--phases", "4", "--n-per-wavelength", "32"]


def test_velocity_json_has_the_channel_keys(capsys):
    assert main(CH + ["--W", "2", "--y0", "0.3", "--theta", "0.1", "--mode", "free", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("U", "V", "Omega", "W", "y0", "theta", "Q", "dp"):
        assert k in out
    assert (out["W"], out["y0"], out["theta"], out["domain"]) == (2.0, 0.3, 0.1, "channel")
    assert out["V"] != 0.0 and out["Omega"] != 0.0  # turned and off the centre line
    assert out["channel_length"] is None and abs(out["Q"]) < 1e-12  # closed ends by default
    assert out["far_field"] == "closed"
    # U, V in the body frame, the lab components beside them: (U_lab, V_lab) = R(θ)(U, V)
    assert out["frame"] == "body"
    c, s = math.cos(out["theta"]), math.sin(out["theta"])
    assert out["U_lab"] == pytest.approx(c * out["U"] - s * out["V"], rel=1e-12)
    assert out["V_lab"] == pytest.approx(s * out["U"] + c * out["V"], rel=1e-12)


def test_velocity_reports_the_two_rows_and_the_turn(capsys):
    """issue 13: --H-top / --H-bottom, free space (text) and the channel (JSON);
    swapping the rows flips Omega and keeps U."""
    free = ["velocity", "--mode", "free", "--phases", "4", "--H-top", "0.125", "--H-bottom", "0"]
    assert main(free) == 0
    text = capsys.readouterr().out
    assert "H_top*=0.125 H_bottom*=0.0" in text
    for name in ("U ", "V ", "Omega ", "U/Omega "):
        assert f"  {name}" in text
    outs = []
    for top, bot in (("0.125", "0"), ("0", "0.125")):
        assert main(CH + ["--W", "1", "--mode", "free", "--H-top", top, "--H-bottom", bot, "--json"]) == 0
        outs.append(json.loads(capsys.readouterr().out))
    a, b = outs
    assert (a["H_top"], a["H_bottom"], a["H"]) == (0.125, 0.0, 0.125)
    assert a["Omega"] < -1e-3 and b["Omega"] == pytest.approx(-a["Omega"], rel=1e-8)
    assert b["U"] == pytest.approx(a["U"], rel=1e-8)
    # a symmetric swimmer's JSON has no row keys (as before the rows existed)
    assert main(CH + ["--W", "1", "--mode", "free", "--H", "0.125", "--json"]) == 0
    sym = json.loads(capsys.readouterr().out)
    assert "H_top" not in sym and abs(sym["Omega"]) < 1e-10


@pytest.mark.parametrize("args, word", [
    (CH + ["--W", "1", "--H-top", "0.125", "--H-bottom", "0", "--Fm", "1"], "FSI"),  # flexible: equal rows only
    (CH + ["--W", "1", "--y0", "0.35", "--H-top", "0.125", "--H-bottom", "0"], "crosses the wall"),  # upper row
    (CH + ["--W", "0.1"], "not wider than the swimmer"),  # W ≤ the swimmer's extent
    (CH + ["--W", "1", "--y0", "0.4", "--H", "0.125"], "crosses the wall"),  # the hairs reach it mid-beat
    (CH + ["--W", "1.2", "--L", "2", "--y0", "0.15", "--theta", "0.5"], "crosses the wall"),  # an end does
    (CH, "needs the channel width W"),
    (["velocity", "--theta", "0.1"], "--theta needs walls"),
    (["velocity", "--y0", "0", "--domain", "periodic"], "--y0 needs walls"),
    (["velocity", "--W", "2"], "no walls"),
    (["velocity", "--channel-length", "50"], "no walls"),
    (CH + ["--W", "nan"], "W"),
    (CH + ["--W", "2", "--y0", "5"], "y0"),
    (CH + ["--W", "2", "--theta", "4"], "theta"),
    (CH + ["--W", "2", "--fidelity", "rft"], "no channel walls"),
    (CH + ["--W", "2", "--channel-length", "3"], "channel_length"),  # shorter than the computational cell
])
def test_channel_bad_input_is_one_line_exit_2(args, word, capsys):
    t0 = time.perf_counter()
    try:
        rc = main(args)
    except SystemExit as exc:
        rc = exc.code
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    assert "Traceback" not in err and len(err.splitlines()) == 1
    assert word in err
    assert time.perf_counter() - t0 < 20
