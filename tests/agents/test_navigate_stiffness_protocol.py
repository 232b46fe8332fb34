"""Navigate in the stiffness mode under the protocol: its idle reference,
its YAML entry, scripts/benchmark.py's ``navigate-stiffness`` task and
scripts/steer_stiffness_job.py (the last two slow)."""
import itertools
import json

import gymnasium as gym
import numpy as np
import pytest

import flagenv  # noqa: F401
from agents import protocol
from tests.scripts import load_script

NAV = "flagenv/Navigate-v0"


@pytest.fixture(scope="module")
def nav_stiff():
    env = gym.make(NAV, action_mode="stiffness", gamma=0.995)
    yield env
    env.close()


def test_least_power_is_a_lower_bound_of_the_model_and_exact_in_the_rows(nav_stiff):
    """``row_stiffness_P_min`` against the model itself: no (ln Fm_top,
    ln Fm_bottom, y, θ) drawn at random gives less power; its excess factor
    (the minimum over the model's ln Fm node pairs) equals the minimum over
    a fine grid of the rows' material (the excess is piecewise linear
    between the nodes, so a minimum off the nodes would show here)."""
    m = nav_stiff.unwrapped.model
    P_min = protocol.row_stiffness_P_min(m)
    lo, hi = m.lnFm_range
    rng = np.random.default_rng(0)
    P = [m.velocity_ln(*rng.uniform(lo, hi, 2), rng.uniform(-0.8, 0.8), rng.uniform(-np.pi, np.pi))[3]
         for _ in range(2000)]
    assert 0.0 < P_min <= min(P)
    g = np.linspace(lo, hi, 97)
    fine = min(m.rows_at(a, b)[2] for a in g for b in g)
    nodes = min(m.rows_at(a, b)[2] for a in m.csm.lnFm_nodes for b in m.csm.lnFm_nodes)
    assert fine == pytest.approx(nodes, abs=1e-12)


def test_idle_return_bounds_every_steps_power_cost(nav_stiff):
    """The idle reference −c_min·N (N the step limit) against the env's own
    power accounting: holding each of the 25 commands from a reset, no
    step's power cost is below c_min, and the least of them lies within a
    factor 2 of it (the bound is a product of two minima, not loose by
    orders of magnitude)."""
    from agents.steer_oracle import time_limit

    env = nav_stiff
    low = protocol.idle_return(env)
    N = time_limit(env)
    c_min = -low / N
    per_step = []
    for a in itertools.product(range(5), range(5)):
        env.reset(seed=3)
        while True:
            _, _, term, trunc, info = env.step(np.array(a))
            per_step.append(-info["reward_power"])
            if term or trunc:
                break
    assert low < 0 and N > 0
    assert min(per_step) >= c_min * (1 - 1e-12)
    assert min(per_step) < 2 * c_min
    assert protocol.idle_fidelity({"action_mode": "stiffness"}, NAV) == "quasistatic"
    assert protocol.idle_fidelity({"action_mode": "stiffness"}) == "transient"  # the 1-D stiffness modes
    assert protocol.idle_fidelity({}, NAV) == "surrogate"


def test_the_stiffness_entry_of_the_ppo_yaml():
    """``flagenv/Navigate-v0:stiffness``: the env is built in the stiffness
    mode with the learner's discount (the hold bonus is shaping with it),
    and the zoo's conf module exposes it under the env id."""
    from agents.hyperparams import read_mode
    from agents.train import load_hyperparams

    hp = load_hyperparams("ppo", NAV, mode="stiffness")
    assert hp["env_kwargs"]["action_mode"] == "stiffness"
    assert hp["env_kwargs"]["gamma"] == hp["gamma"] == load_hyperparams("ppo", NAV)["gamma"]
    assert NAV in read_mode("ppo", "stiffness")
    env = gym.make(NAV, **hp["env_kwargs"])
    assert env.unwrapped.fidelity == "quasistatic" and list(env.action_space.nvec) == [5, 5]


@pytest.mark.slow
def test_benchmark_navigate_stiffness_task(tmp_path):
    """--tasks navigate-stiffness: the mode's YAML entry and fidelity, the
    stiffness steerers as the heuristics (height-mode rules are not in the
    table), the 2-D stiffness idle reference, disjoint run seeds."""
    out = tmp_path / "bs"
    rc = load_script("benchmark").main(["--tasks", "navigate-stiffness", "--episodes", "2", "--train-runs", "2",
                                        "--timesteps", "512", "--n-envs", "2", "--reps", "50", "--out", str(out)])
    assert rc == 0
    res = json.loads((out / "benchmark.json").read_text())["tasks"]["navigate-stiffness"]
    assert res["env_kwargs"] == {"action_mode": "stiffness", "gamma": 0.995}
    assert [r["seed"] for r in res["train"]] == [0, 1] and res["train"][1]["env_seeds"] == [1000, 1001]
    assert set(res["summary"]["rows"]) == {"ppo", "stiffness", "stiffpivot", "random"}
    assert res["reference"] in ("stiffness", "stiffpivot")  # the stiffness rule with the higher IQM
    assert res["summary"]["idle_return"] == pytest.approx(
        protocol.idle_return(gym.make(NAV, action_mode="stiffness", gamma=0.995)))
    cfg = json.loads((out / "ppo_navigate-stiffness_seed0" / "config.json").read_text())
    assert cfg["env_kwargs"]["action_mode"] == "stiffness"
    md = (out / "benchmark.md").read_text()
    assert "fidelity `quasistatic`" in md and f"P(run beats {res['reference']})" in md


@pytest.mark.slow
def test_steer_stiffness_job_trains_evaluates_and_draws(tmp_path):
    out = tmp_path / "ss"
    rc = load_script("steer_stiffness_job").main(["--timesteps", "512", "--n-envs", "2", "--episodes", "3",
                                                  "--reps", "50", "--out", str(out)])
    assert rc == 0
    res = json.loads((out / "results.json").read_text())
    assert set(res["summary"]["rows"]) == {"ppo", "stiffness", "random"} and res["reference"] == "stiffness"
    assert res["provenance"]["seeds"] == [100_000, 100_002]
    assert (out / "trajectories_stiffness.png").stat().st_size > 10_000
    assert "fidelity `quasistatic`" in (out / "results.md").read_text()
