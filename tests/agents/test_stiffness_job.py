"""scripts/stiffness_job.py: it stops at once, with one line naming the
missing data file, and (slow) runs end to end on the synthetic tables of
tests/envs/conftest.py (test data, not physics)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.envs.conftest import write_synthetic_flex_data
from tests.scripts import load_script

ROOT = Path(__file__).resolve().parents[2]
JOB = ROOT / "scripts" / "stiffness_job.py"


def _load_job():
    return load_script("stiffness_job")  # registered: the parallel training pickles its worker by module name


def test_job_fails_clearly_without_the_data(tmp_path, capsys):
    job = _load_job()
    missing = tmp_path / "nope" / "stiffness_map.json"
    rc = job.main(["--out", str(tmp_path / "out"), "--stiffness-map", str(missing), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert str(missing) in err[0] and "build_stiffness_map.py" in err[0]
    (tmp_path / "syn").mkdir()
    data = write_synthetic_flex_data(tmp_path / "syn")
    missing_tm = tmp_path / "no_transient_model.json"
    rc = job.main(["--out", str(tmp_path / "out"), "--stiffness-map", data["stiffness_map"], "--transient-model",
                   str(missing_tm), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and str(missing_tm) in err[0] and "fit_transient.py" in err[0]
    assert not (tmp_path / "out" / "results.md").exists()  # nothing ran
    assert job.main(["--modes", "hairs", "--quiet"]) == 2


def test_job_runs_from_the_command_line_and_refuses_missing_data(tmp_path):
    r = subprocess.run([sys.executable, str(JOB), "--out", str(tmp_path / "out"), "--stiffness-map",
                        str(tmp_path / "missing.json"), "--quiet"], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and "missing.json" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_job_end_to_end_on_synthetic_data(tmp_path):
    (tmp_path / "syn").mkdir()
    data = write_synthetic_flex_data(tmp_path / "syn")
    job = _load_job()
    out = tmp_path / "out"
    rc = job.main(["--out", str(out), "--stiffness-map", data["stiffness_map"], "--transient-model",
                   data["transient_model"], "--timesteps", "512", "--episodes", "3", "--quiet"])
    assert rc == 0
    md = (out / "results.md").read_text()
    for s in ("| ppo |", "| recurrent_ppo |", "| oracle |", "| qs-bang-bang |", "| random |",
              "Gap between the quasi-static bang-bang and the oracle", "solver failures"):
        assert s in md, s
    res = json.loads((out / "results.json").read_text())
    assert res["results"]["stiffness"]["transient"]["seeds"] == [100_000, 100_002]
    assert len(res["results"]["stiffness"]["transient"]["episodes"]["oracle"]) == 3
    assert "Under the protocol" in md and "IQM score [95 % CI]" in md  # the same episodes, agents.protocol's table
    pt = res["protocol"]["stiffness"]
    assert pt["reference"] in ("relay", "qs-bang-bang") and "p_beats_" + pt["reference"] in pt["summary"]["rows"]["ppo"]
    assert pt["idle_return"] < 0 and len(res["provenance"]["commit"]) == 40
    for png in ("learning_curve_ppo_stiffness.png", "trajectories_stiffness.png", "returns.png"):
        assert (out / png).exists(), png
