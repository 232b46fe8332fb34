"""``flagenv velocity`` with the FSI: the beat budget (``--max-beats``), the
one line it stops with, the one line of a solve whose discrete drag loses
positivity (exit code 4), and the progress of the periodic-state solve on
stderr (never on stdout)."""
import json
import re

import pytest

from flagenv.cli import DEFAULT_MAX_BEATS, EXIT_BUDGET, EXIT_RESOLUTION, _prepare, build_parser, main

# the coarse test swimmer: its periodic gait takes about 9 beats
COARSE_FSI = ["velocity", "--A", "0.1", "--H", "0.125", "--Nm", "8", "--Fm", "1", "--n-per-wavelength", "32",
              "--n-per-hair", "3", "--steps-per-cycle", "16"]
BEAT_LINE_100 = re.compile(r"^flagenv: FSI Fm=100 beat \d+/\d+ \(anderson\): U = (\S+) λ/T, state residual (\S+) ")
BEAT_LINE = re.compile(r"^flagenv: FSI Fm=1 beat (\d+)(?:/(\d+))? \(anderson\): U = (\S+) λ/T, state residual (\S+) .*\|λ\| ≈ ")


def test_budget_stop_is_one_line_with_the_last_U_and_residual_and_exit_3(capsys):
    rc = main(COARSE_FSI + ["--max-beats", "2", "--json"])
    cap = capsys.readouterr()
    assert rc == EXIT_BUDGET != 0
    assert cap.out == ""  # no JSON passed off for a solve that did not finish
    lines = cap.err.strip().splitlines()
    beats = [BEAT_LINE.match(line) for line in lines[:-1]]
    assert len(lines) == 3 and all(beats), cap.err  # one progress line per beat, then the stop
    assert [(int(m.group(1)), int(m.group(2))) for m in beats] == [(1, 2), (2, 2)]
    stop = lines[-1]
    m = re.search(r"last U = (\S+) λ/T \(body frame\), state residual (\S+) \(tol", stop)
    assert stop.startswith("flagenv: stopped at the beat budget of 2 beats") and m, stop
    # the stop line's U and residual are those of the last beat reported
    assert float(m.group(1)) == pytest.approx(float(beats[-1].group(3)), rel=1e-5)
    assert float(m.group(2)) == pytest.approx(float(beats[-1].group(4)), rel=1e-2)


def test_progress_goes_to_stderr_and_json_stays_one_object_on_stdout(capsys):
    rc = main(COARSE_FSI + ["--max-beats", "0", "--json"])  # 0: no limit
    cap = capsys.readouterr()
    assert rc == 0
    out = json.loads(cap.out)  # stdout is exactly the JSON object
    assert out["converged"] is True and out["max_beats"] is None and out["stopped_at_budget"] is False
    beats = [BEAT_LINE.match(line) for line in cap.err.strip().splitlines()]
    assert all(beats) and [int(m.group(1)) for m in beats] == list(range(1, out["cycles"] + 1)), cap.err
    assert float(beats[-1].group(4)) < out["state_tol"] and float(beats[-1].group(3)) == pytest.approx(out["U"], rel=1e-5)
    assert main(COARSE_FSI + ["--max-beats", "1", "--quiet"]) == EXIT_BUDGET
    assert capsys.readouterr().err.count("\n") == 1  # --quiet: the stop line only


@pytest.mark.parametrize("value,budget", [(None, DEFAULT_MAX_BEATS), ("0", None), ("7", 7)])
def test_max_beats_default_and_zero_reach_the_solver(value, budget):
    argv = COARSE_FSI + ([] if value is None else ["--max-beats", value])
    _, fid, opts = _prepare(vars(build_parser().parse_args(argv)))
    assert opts["max_beats"] == budget


@pytest.mark.parametrize("args,word", [
    (["--max-beats", "-1"], "--max-beats=-1"),
    (["--max-beats", "ten"], "--max-beats"),
    (["--max-beats", "2.5"], "--max-beats"),
])
def test_bad_max_beats_is_refused_in_one_line(args, word, capsys):
    try:
        rc = main(COARSE_FSI + args)
    except SystemExit as exc:  # argparse's own refusal (not an int)
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert word in err and err.count("\n") == 1 and "Traceback" not in err


def test_max_beats_without_the_fsi_is_refused(capsys):
    # the rigid solver has no beats to bound: refused, not ignored
    assert main(["velocity", "--H", "0.125", "--Nm", "8", "--max-beats", "5"]) == 2
    err = capsys.readouterr().err
    assert "--max-beats" in err and "fsi" in err and err.count("\n") == 1


@pytest.mark.parametrize("args", [["--contact-delta", "0"], ["--contact-delta", "-0.01"], ["--contact-delta", "nan"]])
def test_bad_contact_delta_is_refused_in_one_line(args, capsys):
    assert main(COARSE_FSI + args) == 2
    err = capsys.readouterr().err
    assert "--contact-delta" in err and err.count("\n") == 1


def test_contact_delta_reaches_the_fsi_and_only_the_fsi(capsys):
    _, _, opts = _prepare(vars(build_parser().parse_args(COARSE_FSI + ["--contact-delta", "0.0125"])))
    assert opts["contact_delta"] == 0.0125
    assert main(["velocity", "--H", "0.125", "--Nm", "8", "--contact-delta", "0.01"]) == 2
    assert "needs --fidelity fsi" in capsys.readouterr().err


# the box corner that loses the drag's positivity (A* = 0.2, H* = 1/8, Nm = 8, Fm = 100), at 32 steps a beat:
# its fifth beat (the third failed one) fails in about 4 s
DRAG_LOSS = ["velocity", "--A", "0.2", "--H", "0.125", "--Nm", "8", "--Fm", "100", "--fidelity", "fsi",
             "--steps-per-cycle", "32"]


@pytest.mark.slow
def test_lost_drag_positivity_stops_in_one_line_with_the_last_beat_the_remedy_and_exit_4(capsys):
    rc = main(DRAG_LOSS + ["--json"])
    cap = capsys.readouterr()
    assert rc == EXIT_RESOLUTION not in (0, 2, EXIT_BUDGET)
    assert cap.out == ""  # nothing passed off as a result
    lines = cap.err.strip().splitlines()
    stop = lines[-1]
    assert "Traceback" not in cap.err and stop.startswith("flagenv: error: the discrete drag is no longer positive at t=")
    # the last completed beat's U and residual are those of the last beat reported
    done = [m for m in map(BEAT_LINE_100.match, lines[:-1]) if m]
    m = re.search(r"the last completed beat: U = (\S+) λ/T, state residual (\S+?);", stop)
    assert done and m, stop
    assert float(m.group(1)) == pytest.approx(float(done[-1].group(1)), rel=1e-5)
    assert float(m.group(2)) == pytest.approx(float(done[-1].group(2)), rel=1e-2)
    # the cause and the remedy, as flags that the parser takes
    assert "folds round the flagellum's end" in stop
    assert stop.endswith("on the command line: --contact-delta 0.0125 or --n-per-wavelength 128")
    _, _, opts = _prepare(vars(build_parser().parse_args(DRAG_LOSS + ["--contact-delta", "0.0125"])))
    assert opts["contact_delta"] == 0.0125
