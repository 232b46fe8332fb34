"""scripts/benchmark.py under the protocol on a tiny budget (slow)."""
import json

import pytest

from tests.scripts import load_script


def _job():
    return load_script("benchmark")


@pytest.mark.slow
def test_benchmark_trains_disjoint_runs_and_writes_the_protocol_table(tmp_path):
    out = tmp_path / "bench"
    rc = _job().main(["--tasks", "navigate", "--episodes", "3", "--train-runs", "2", "--timesteps", "1024",
                      "--n-envs", "2", "--reps", "100", "--out", str(out)])
    assert rc == 0
    res = json.loads((out / "benchmark.json").read_text())
    assert len(res["provenance"]["commit"]) == 40 and res["provenance"]["seeds"] == [100_000, 100_002]
    nav = res["tasks"]["navigate"]
    assert nav["env_kwargs"]["gamma"] == 0.995
    assert [r["seed"] for r in nav["train"]] == [0, 1]
    assert nav["train"][0]["env_seeds"] == [0, 1] and nav["train"][1]["env_seeds"] == [1000, 1001]
    rows = nav["summary"]["rows"]
    ref = nav["reference"]
    assert ref in ("pivot", "pursuit") and rows[ref]["iqm"] == max(rows[k]["iqm"] for k in ("pivot", "pursuit"))
    assert rows["ppo"]["runs"] == 2 and rows["pivot"]["runs"] == 1 and "p_beats_" + ref in rows["ppo"]
    best = [max(v[j] for m in nav["summary"]["normalised"].values() for v in m) for j in range(3)]
    assert best == pytest.approx([1.0, 1.0, 1.0])  # per seed, the best controller scores 1
    assert "| pivot | 1 |" in (out / "benchmark.md").read_text() and (out / "profiles.png").exists()


def _job_1d():
    return load_script("benchmark_1d")


@pytest.mark.slow
def test_benchmark_1d_stiffness_mode_under_the_protocol(tmp_path):
    """--action-mode stiffness: the mode's YAML entry, the transient model,
    the stiffness relay and the quasi-static bang-bang, the idle reference of
    the stiffness mode, disjoint run seeds."""
    import gymnasium as gym

    from agents import protocol

    out = tmp_path / "b1d"
    rc = _job_1d().main(["--action-mode", "stiffness", "--episodes", "2", "--train-runs", "2", "--timesteps", "512",
                         "--reps", "50", "--out", str(out)])
    assert rc == 0
    res = json.loads((out / "benchmark.json").read_text())
    assert [r["seed"] for r in res["train"]["ppo"]] == [0, 1] and res["train"]["ppo"][1]["env_seeds"] == [1000, 1007]
    rows = res["summary"]["rows"]
    assert set(rows) == {"ppo", "oracle", "relay", "qs-bang-bang", "random"} and rows["ppo"]["runs"] == 2
    ref = "relay" if rows["relay"]["iqm"] >= rows["qs-bang-bang"]["iqm"] else "qs-bang-bang"
    assert "p_beats_" + ref in rows["ppo"]
    env = gym.make("flagenv/Reach-v0", action_mode="stiffness", fidelity="transient")
    assert res["summary"]["idle_return"] == pytest.approx(protocol.idle_return(env))
    md = (out / "benchmark.md").read_text()
    assert (out / "profiles.png").exists()
    assert "fidelity `transient`" in md and "'action_mode': 'stiffness'" in md and f"P(run beats {ref})" in md


@pytest.mark.slow
def test_benchmark_1d_recurrent_ppo_runs_and_a_cut_transfer(tmp_path):
    """--algos ppo,recurrent_ppo: N runs of each under the protocol's seeds,
    a row each; --runs-from takes them again (and refuses another budget);
    --transfer with cut episodes: the gap table against the same cut episodes
    at the table's fidelity."""
    out = tmp_path / "b1d"
    args = ["--action-mode", "stiffness", "--algos", "ppo,recurrent_ppo", "--episodes", "2", "--train-runs", "2",
            "--timesteps", "ppo=512,recurrent_ppo=1024", "--reps", "50"]
    assert _job_1d().main(args + ["--out", str(out)]) == 0
    res = json.loads((out / "benchmark.json").read_text())
    assert set(res["train"]) == {"ppo", "recurrent_ppo"}
    assert [r["env_seeds"] for r in res["train"]["recurrent_ppo"]] == [[0, 7], [1000, 1007]]
    rows = res["summary"]["rows"]
    assert rows["recurrent_ppo"]["runs"] == 2 and "p_beats_" + res["reference"] in rows["recurrent_ppo"]
    again = tmp_path / "again"
    assert _job_1d().main(args + ["--out", str(again), "--runs-from", f"recurrent_ppo={out}",
                                  "--runs-from", f"ppo={out}", "--transfer", "quasistatic",
                                  "--transfer-episodes", "2", "--transfer-max-steps", "5"]) == 0
    res2 = json.loads((again / "benchmark.json").read_text())
    assert all(r["reused"] for r in res2["train"]["recurrent_ppo"])
    assert res2["summary"]["rows"]["recurrent_ppo"]["unshaped"] == rows["recurrent_ppo"]["unshaped"]
    gap = res2["transfer"]["gap"]
    assert set(gap["rows"]) == {"ppo", "recurrent_ppo", "relay"} and res2["transfer"]["steps"] <= 5 * 2 * 5
    assert gap["fidelity_other"] == "quasistatic" and gap["rows"]["ppo"]["runs"] == 2
    with pytest.raises(ValueError, match="steps"):
        _job_1d().main(["--action-mode", "stiffness", "--algos", "recurrent_ppo", "--episodes", "2",
                        "--train-runs", "2", "--timesteps", "4096", "--out", str(tmp_path / "x"),
                        "--runs-from", f"recurrent_ppo={out}"])
