"""scripts/main_job.py on a tiny budget: its protocol section (slow)."""
import json

import pytest

from tests.scripts import load_script


@pytest.mark.slow
def test_main_job_reports_the_protocol_table_and_provenance(tmp_path):
    mod = load_script("main_job")
    out = tmp_path / "main"
    assert mod.main(["--out", str(out), "--timesteps", "1024", "--episodes", "3", "--fidelities", "surrogate",
                     "--quiet"]) == 0
    res = json.loads((out / "results.json").read_text())
    rows = res["protocol"]["rows"]
    assert {"ppo", "relay", "oracle", "bang-bang"} <= set(rows) and "p_beats_relay" in rows["ppo"]
    assert len(res["provenance"]["commit"]) == 40 and res["provenance"]["seeds"] == [100_000, 100_002]
    assert "## Under the protocol" in (out / "results.md").read_text()
