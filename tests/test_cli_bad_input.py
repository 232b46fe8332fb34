"""Every subcommand's bad input: one line on stderr, exit code 2, no
traceback, and refused before any work (issue 9, section 2).

Each row runs ``flagenv.cli.main`` in-process; ``{tmp}`` stands for a fresh
temporary folder.  The sweep rows also check that no CSV was written (nothing
was computed).  Two rows run as real processes.
"""
import subprocess
import sys
import time

import pytest

from flagenv.cli import main

SWEEP = ["sweep", "--vary", "H=0:0.125:3", "--csv", "{tmp}/s.csv"]
RENDER = ["render", "--steps", "1", "--out", "{tmp}/r.gif"]
TRAIN = ["train", "--out", "{tmp}/run", "--quiet"]

ROWS = [
    # velocity
    (["velocity", "--Nm", "-3"], "Nm=-3"),  # H = 0: the density was ignored
    (["velocity", "--H", "0.125", "--Nm", "0"], "Nm=0"),  # was silently the smooth swimmer
    (["velocity", "--A", "-1"], "A"),
    (["velocity", "--A", "nan"], "A"),
    (["velocity", "--H", "inf"], "H"),
    (["velocity", "--mode", "swim"], "mode"),
    (["velocity", "--domain", "box"], "domain"),
    (["velocity", "--phases", "0"], "phases"),
    (["velocity", "--n-per-wavelength", "0"], "n_per_wavelength"),
    (["velocity", "--H", "0.1", "--n-per-hair", "0"], "n_per_hair"),
    (["velocity", "--Fm", "nan"], "Fm"),
    (["velocity", "--Fm", "-1"], "Fm"),
    (["velocity", "--fidelity", "warp"], "fidelity"),
    (["velocity", "--tolerance", "0.1"], "--tolerance"),
    (["velocity", "--steps-per-cycle", "8"], "--steps-per-cycle"),
    (["velocity", "--Nm", "many"], "--Nm"),  # argparse's own errors are one line too
    # two rows of hairs (issue 13): each height checked, ambiguous H refused, and rungs without rows refuse
    (["velocity", "--mode", "free", "--H-top", "-0.1"], "H_top"),
    (["velocity", "--mode", "free", "--H-bottom", "nan"], "H_bottom"),
    (["velocity", "--mode", "free", "--H-top", "1e-7"], "H_top"),
    (["velocity", "--mode", "free", "--H-top", "0.1", "--H-bottom", "0.05", "--H", "0.3"], "H=0.3 is ambiguous"),
    (["velocity", "--mode", "free", "--H-top", "0.1", "--Nm", "0"], "Nm=0"),
    (["velocity", "--mode", "free", "--H-top", "0.3", "--H-bottom", "0", "--n-per-hair", "4"], "H_top=0.3"),
    (["velocity", "--mode", "free", "--H-top", "0.1", "--fidelity", "envelope"], "envelope"),
    (["velocity", "--mode", "free", "--H-top", "0.1", "--fidelity", "surrogate"], "surrogate"),
    (["velocity", "--mode", "free", "--H-top", "0.1", "--Fm", "1"], "FSI"),
    (["velocity", "--mode", "free", "--H-top", "0.1", "--fidelity", "auto"], "auto"),
    (["velocity", "--H-top", "high"], "--H-top"),
    # two rows of different rigidity (FSI only; one height)
    (["velocity", "--H", "0.125", "--Nm", "8", "--Fm-bottom", "10"], "--Fm-top and --Fm-bottom"),
    (["velocity", "--H", "0.125", "--Nm", "8", "--Fm", "1", "--Fm-top", "2", "--Fm-bottom", "10"], "not both"),
    (["velocity", "--H", "0.125", "--Nm", "8", "--Fm-top", "-1", "--Fm-bottom", "10"], "Fm_top"),
    (["velocity", "--H", "0.125", "--Nm", "8", "--Fm-top", "1", "--Fm-bottom", "0"], "Fm_bottom"),
    (["velocity", "--H", "0.125", "--Nm", "8", "--Fm-top", "1", "--Fm-bottom", "10", "--fidelity", "bem"], "fsi"),
    (["sweep", "--vary", "H_top=0,0.1", "--fidelity", "envelope", "--csv", "{tmp}/s.csv"], "envelope"),
    # sweep: every point, and the outputs, are checked before the first is solved
    (SWEEP[:-2] + ["--csv", "/no/such/dir/s.csv"], "--csv"),
    (SWEEP[:-2] + ["--csv", "{tmp}"], "--csv"),
    (SWEEP + ["--plot", "/no/such/dir/s.png"], "--plot"),
    (SWEEP + ["--plot", "{tmp}/s.xyz"], "--plot"),
    (SWEEP + ["--y", "speed"], "--y"),
    (["sweep", "--csv", "{tmp}/s.csv"], "--vary"),
    (["sweep", "--vary", "Q=1,2", "--csv", "{tmp}/s.csv"], "--vary"),
    (["sweep", "--vary", "H", "--csv", "{tmp}/s.csv"], "--vary"),
    (["sweep", "--vary", "H=0:1", "--csv", "{tmp}/s.csv"], "--vary"),
    (["sweep", "--vary", "H=0:1:0", "--csv", "{tmp}/s.csv"], "--vary"),
    (["sweep", "--vary", "H=nan,0.1", "--csv", "{tmp}/s.csv"], "--vary"),
    (["sweep", "--vary", "Nm=1.5", "--csv", "{tmp}/s.csv"], "--vary"),
    (["sweep", "--vary", "H=0,0.1", "--vary", "H=0.2", "--csv", "{tmp}/s.csv"], "--vary"),
    (["sweep", "--vary", "A=0.05,0.3", "--csv", "{tmp}/s.csv"], "A=0.3"),  # the last point is out of range
    (["sweep", "--vary", "H=0,0.1", "--Nm", "0", "--csv", "{tmp}/s.csv"], "Nm=0"),
    (["sweep", "--vary", "Fm=1,-1", "--H", "0.1", "--csv", "{tmp}/s.csv"], "Fm"),
    (SWEEP + ["--fidelity", "warp"], "fidelity"),
    # bench
    (["bench", "--workers", "0", "--out", "{tmp}/b"], "--workers"),
    (["bench", "--out", "{tmp}/file/b"], "--out"),  # under a file
    (["bench", "--dask", "no-port", "--out", "{tmp}/b"], "--dask"),
    (["bench", "--dask", "tcp://127.0.0.1:8786", "--workers", "2", "--out", "{tmp}/b"], "--workers"),
    # render
    (RENDER[:-2] + ["--out", "{tmp}/y.webm"], "--out"),  # was a BrokenPipeError from ffmpeg
    (RENDER[:-2] + ["--out", "/no/such/dir/y.gif"], "--out"),
    (RENDER + ["--id", "flagenv/Nope-v0"], "--id"),
    (RENDER + ["--steps", "0"], "--steps"),
    (RENDER + ["--fps", "nan"], "--fps"),
    (RENDER + ["--seed", "-1"], "--seed"),
    (RENDER + ["--fidelity", "warp"], "fidelity"),
    (RENDER + ["--beats-per-step", "-1"], "beats_per_step"),
    (RENDER + ["--policy", "smart"], "--policy"),
    # train: refused before torch is imported
    (TRAIN + ["--env", "flagenv/Nope-v0"], "--env"),
    (TRAIN + ["--timesteps", "0"], "--timesteps"),
    (TRAIN + ["--n-envs", "0"], "--n-envs"),
    (TRAIN + ["--eval-freq", "-5"], "--eval-freq"),
    (TRAIN + ["--seed", "-1"], "--seed"),
    (TRAIN + ["--env-kwarg", "fidelity"], "--env-kwarg"),
    (TRAIN + ["--env-kwarg", "nope=1"], "nope"),
    (TRAIN + ["--env-kwarg", "fidelity=warp"], "fidelity"),
    (TRAIN + ["--hyperparams", "{tmp}/none.yml"], "--hyperparams"),
    (["train", "--resume", "--out", "{tmp}/none", "--quiet"], "--resume"),
    (TRAIN[:1] + ["--out", "{tmp}/file/run"], "--out"),
    (TRAIN + ["--tensorboard", "{tmp}/file/tb"], "--tensorboard"),
    (TRAIN + ["--algo", "dqn"], "--algo"),
    # the 2-D ids switch heights or rigidities, not both: refused in one line, not a TypeError's text
    (TRAIN + ["--env", "flagenv/Navigate-v0", "--mode", "both"], "H = 1/8"),
    # evaluate
    (["evaluate", "--model", "no-such-run"], "--model"),
    (["evaluate", "--model", "{tmp}"], "--model"),  # a folder without model.zip
    (["evaluate", "--model", "{tmp}", "--fidelity", "warp"], "--fidelity"),  # was ~5 s of evaluation first
    (["evaluate", "--model", "{tmp}", "--fidelity", "surrogate,warp"], "--fidelity"),
    (["evaluate", "--model", "{tmp}", "--episodes", "0"], "--episodes"),
    (["evaluate", "--model", "{tmp}", "--fsi-Fm", "nan"], "--fsi-Fm"),
    (["evaluate", "--model", "{tmp}", "--fsi-hair-quantum", "0"], "--fsi-hair-quantum"),
    (["evaluate"], "--model"),
]


def _argv(args, tmp_path):
    (tmp_path / "file").write_text("not a folder")
    return [a.replace("{tmp}", str(tmp_path)) for a in args]


def _one_line(err: str) -> str:
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].strip(), err
    return lines[0]


@pytest.mark.parametrize("args, word", ROWS, ids=[" ".join(a) for a, _ in ROWS])
def test_bad_input_is_one_line_exit_2_before_any_work(args, word, tmp_path, capsys):
    argv = _argv(args, tmp_path)
    t0 = time.perf_counter()
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    elapsed = time.perf_counter() - t0
    out, err = capsys.readouterr()
    assert rc == 2
    assert word in _one_line(err)
    assert out == ""
    assert elapsed < 20  # refused, not computed (a loose bound: the machine may be loaded)
    assert not (tmp_path / "s.csv").exists() and not (tmp_path / "run").exists()


@pytest.mark.parametrize("args, word", [
    (["velocity", "--Nm", "-3"], "Nm"),
    (TRAIN + ["--env", "flagenv/Nope-v0"], "--env"),
])
def test_bad_input_has_no_traceback_at_the_process_level(args, word, tmp_path):
    r = subprocess.run([sys.executable, "-m", "flagenv.cli", *_argv(args, tmp_path)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert word in _one_line(r.stderr)


def test_mp4_without_imageio_ffmpeg_says_so(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails
    assert main(["render", "--steps", "1", "--out", str(tmp_path / "r.mp4")]) == 2
    assert "imageio-ffmpeg" in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "r.mp4").exists()
