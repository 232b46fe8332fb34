"""``flagenv velocity --domain channel`` (issue 12): the JSON's channel keys,
and its bad input (one line, exit 2, before any solve)."""
import json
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


@pytest.mark.parametrize("args, word", [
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
    (CH + ["--W", "2", "--theta", "0.1", "--Fm", "1", "--H", "0.1"], "theta = 0 only"),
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
