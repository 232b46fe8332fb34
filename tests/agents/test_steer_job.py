"""scripts/steer_job.py end to end on a tiny budget (slow: ~30 s)."""
import json

import pytest

from tests.scripts import load_script


def _job():
    return load_script("steer_job")


@pytest.mark.slow
def test_steer_job_navigate_end_to_end(tmp_path):
    from PIL import Image

    out = tmp_path / "steer"
    rc = _job().main(["--timesteps", "2048", "--n-envs", "2", "--episodes", "3", "--dp-episodes", "1",
                      "--dp-grid", "25,9,24", "--out", str(out), "--no-progress"])
    assert rc == 0
    res = json.loads((out / "results.json").read_text())
    run = res["runs"][0]
    assert run["train"]["timesteps"] >= 2048
    ctrls = run["surrogate"]["controllers"]
    assert set(ctrls) == {"ppo", "pivot", "pursuit", "random"}
    assert set(run["protocol"]["summary"]["rows"]) == {"ppo", "pivot", "pursuit", "random"}
    assert "p_beats_pivot" in run["protocol"]["summary"]["rows"]["ppo"]
    assert ctrls["random"]["score"]["mean"] == pytest.approx(0.0, abs=1e-12)
    assert run["surrogate"]["episodes"]["ppo"][0]["seed"] == 100_000  # held-out seeds
    assert all(r < b for r, b in zip([e["return"] for e in run["surrogate"]["episodes"]["pursuit"]],
                                     run["surrogate"]["bound_per_seed"]))
    assert run["dp"]["episodes"] == 1 and run["dp"]["bound_minus_dp"]["min"] > 0  # the bound is above the DP
    # evaluated with the discount PPO trained with (the YAML's 0.995, not the env's default 0.99)
    assert run["eval_env_kwargs"]["gamma"] == 0.995
    # the DP row's table has every controller on the DP's seeds
    same = run["dp"]["same_seeds"]
    assert set(same["controllers"]) == {"ppo", "pivot", "pursuit", "random", "dp"} and same["seeds"] == [100_000, 100_000]
    assert all(c["return"]["n"] == 1 for c in same["controllers"].values())
    md = (out / "results.md").read_text()
    assert "| pursuit |" in md and "DP planner" in md and "| pivot | 1 |" in md
    with Image.open(out / "trajectories_navigate.png") as im:
        assert im.size[0] > 400
    with Image.open(out / "navigate.gif") as im:
        assert im.n_frames > 5


@pytest.mark.slow
def test_steer_job_transit_and_bem_options(tmp_path):
    out = tmp_path / "steer"
    rc = _job().main(["--task", "transit", "--flow-speeds", "-0.005", "--timesteps", "1024", "--n-envs", "2",
                      "--episodes", "2", "--dp-episodes", "0", "--bem-episodes", "1", "--bem-max-steps", "2",
                      "--out", str(out), "--no-progress", "--no-gif"])
    assert rc == 0
    run = json.loads((out / "results_transit.json").read_text())["runs"][0]
    assert run["env_kwargs"] == {"flow_speed": -0.005}
    assert run["bem"]["episodes"] == 1 and run["bem"]["max_episode_steps"] == 2
    assert run["bem"]["solver"]["solves"] > 0  # it really ran the boundary-element solver
    assert set(run["bem"]["gap_bem_minus_surrogate"]) == {"ppo", "pursuit"}
    assert run["eval_env_kwargs"] == {"flow_speed": -0.005, "gamma": 0.995}
