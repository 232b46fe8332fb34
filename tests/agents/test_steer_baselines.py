"""The 2-D tasks' baselines and evaluation (agents/steer_baselines.py, steer_eval.py)."""
import gymnasium as gym
import numpy as np
import pytest

import flagenv  # noqa: F401
from agents.steer_baselines import PursuitSteerer, RandomPolicy, steer_baselines
from agents.steer_eval import compare_2d, markdown_table_2d, paired_difference, rollout_2d


def test_pursuit_is_the_render_commands_steerer():
    """One piece of code: the agent's action is flagenv render's pursuit action."""
    from flagenv.envs.scripted import scripted_action as _policy_action

    env = gym.make("flagenv/Navigate-v0")
    obs, _ = env.reset(seed=4)
    p = PursuitSteerer(env)
    for _ in range(30):
        a = p.act(env, obs)
        assert np.array_equal(a, _policy_action("bang-bang", env, obs))
        obs, *_ = env.step(a)


@pytest.mark.parametrize("env_id", ["flagenv/Navigate-v0", "flagenv/NavigateContinuous-v0"])
def test_pursuit_beats_random_on_navigate(env_id):
    """On 4 held-out seeds pursuit returns more than random on every seed and succeeds on most."""
    res = compare_2d(env_id, steer_baselines(gym.make(env_id)), episodes=4, progress=False, record=0)
    d = [e["return"] - r["return"] for e, r in zip(res["episodes_raw"]["pursuit"], res["episodes_raw"]["random"])]
    assert min(d) > 0, d
    assert res["controllers"]["pursuit"]["success"]["mean"] >= 0.5
    assert res["controllers"]["random"]["success"]["mean"] == 0.0
    # the score is normalised by random and the strict bound: random scores 0, pursuit in (0, 1)
    assert res["controllers"]["random"]["score"]["mean"] == pytest.approx(0.0, abs=1e-12)
    assert 0.0 < res["controllers"]["pursuit"]["score"]["mean"] < 1.0
    assert all(e["return"] < b["return"] for e, b in zip(res["episodes_raw"]["pursuit"], res["bound_raw"]))
    assert "| pursuit |" in markdown_table_2d(res)
    assert paired_difference(res["episodes_raw"]["pursuit"], res["episodes_raw"]["random"])["mean"] == \
        pytest.approx(np.mean(d))


def test_pursuit_crosses_transit_when_it_starts_aligned():
    """Started on the axis facing the goal, pursuit goes straight and
    crosses in about (x_goal − x0)/U_tall; random does not."""
    env = gym.make("flagenv/Transit-v0", flow_speed=0.0, start_pose=(1.0, 0.0, 0.0))
    ep_p = rollout_2d(env, PursuitSteerer(env), 100_000)
    ep_r = rollout_2d(env, RandomPolicy(env), 100_000)
    assert ep_p["success"] and not ep_p["failed"] and not ep_r["success"]
    assert ep_p["return"] > ep_r["return"]
    u = env.unwrapped
    U_tall = u.model.velocity(u.H_max, u.H_max, 0.0, 0.0)[0]  # [λ/T] both rows tall, on the axis
    assert ep_p["time_to_target"] == pytest.approx((u.x_goal - 1.0) / U_tall, rel=0.15)


def test_evaluate_model_dispatches_a_2d_run(tmp_path):
    """flagenv evaluate (agents.cli.evaluator_for) hands a run on a 2-D id to steer_eval."""
    import json

    from agents.cli import evaluator_for
    from agents.steer_eval import evaluate_model_2d
    from agents.train import train

    run = tmp_path / "run"
    train("flagenv/Navigate-v0", "ppo", 512, run, n_envs=2, eval_freq=10**9, save_freq=10**9, progress=False,
          overrides={"n_steps": 256, "batch_size": 256})
    evaluate_model = evaluator_for(run)
    assert evaluate_model is evaluate_model_2d
    r = evaluate_model(run, episodes=2, progress=False)
    assert "| ppo |" in r["markdown"] and "| pursuit |" in r["markdown"]
    ev = json.loads((run / "evaluation.json").read_text())
    assert ev["surrogate"]["episodes"]["ppo"][0]["seed"] == 100_000
    assert len(ev["surrogate"]["bound_per_seed"]) == 2


def test_sac_trains_on_the_continuous_2d_ids_with_their_yaml_entries(tmp_path):
    """train() resolves the SAC entries of the continuous ids (default algo: SAC) and takes steps."""
    from agents.train import load_hyperparams, train

    for env_id in ("flagenv/NavigateContinuous-v0", "flagenv/TransitContinuous-v0"):
        cfg = train(env_id, None, 300, tmp_path / env_id.split("/")[1], eval_freq=10**9, save_freq=10**9,
                    progress=False, overrides={"learning_starts": 100})
        hp = load_hyperparams("sac", env_id)
        assert cfg["algo"] == "sac" and cfg["num_timesteps"] == 300
        assert cfg["hyperparams"]["gamma"] == hp["gamma"] == cfg["env_kwargs"]["gamma"]


@pytest.mark.parametrize("env_id,kw", [("flagenv/Navigate-v0", {}), ("flagenv/Transit-v0", {"flow_speed": -0.02}),
                                       ("flagenv/NavigateContinuous-v0", {})])
def test_pivot_steerer_beats_pursuit_from_the_observation_only(env_id, kw):
    """The strong heuristic reads only the observation (its act ignores the
    env) and beats pursuit's mean return on the same held-out seeds."""
    from agents.steer_baselines import PivotSteerer, PursuitSteerer
    from agents.steer_eval import rollout_2d

    env = gym.make(env_id, **kw)
    piv = PivotSteerer(env)

    class Blind:  # the same controller, handed no env at all
        def reset(self, seed=None):
            piv.reset(seed)

        def act(self, env, obs):
            return piv.act(None, obs)

    seeds = range(100_000, 100_006)
    R_piv = [rollout_2d(env, Blind(), s)["return"] for s in seeds]
    R_pur = [rollout_2d(env, PursuitSteerer(env), s)["return"] for s in seeds]
    assert np.mean(R_piv) > np.mean(R_pur), (R_piv, R_pur)


def test_lane_steerer_aims_at_its_lane_on_the_starts_side():
    """On its lane and heading along the channel it swims straight (both rows
    tall); below the lane it turns counter-clockwise (toward +y), above it
    clockwise; the side is the start's and stays for the episode."""
    import gymnasium as gym
    import numpy as np
    import pytest

    from agents.steer_baselines import LaneSteerer

    env = gym.make("flagenv/Transit-v0")
    lane = LaneSteerer(env, frac=0.5)
    obs = np.zeros(env.observation_space.shape, dtype=np.float32)
    obs[2], obs[3] = 1.0, 0.0  # heading +x (cos θ, sin θ)
    obs[4] = 0.5  # on the upper lane
    lane.reset(0)
    assert list(lane.act(env, obs)) == [2, 2] and lane.side == 1.0
    obs[4] = 0.0  # below it (the side stays +1): aim up-left of the body's axis -> counter-clockwise
    along, across = lane.aim(obs)
    assert along == pytest.approx(lane.lookahead) and across == pytest.approx(0.5 * lane.half_w)
    a = lane.act(env, obs)
    assert list(a) in ([1, 2], [0, 2], [0, 1])  # the lower row leads: counter-clockwise
    lane.reset(1)
    obs[4] = -0.2  # a start below the axis: the lower lane y = -0.5 W/2, below the swimmer -> clockwise
    lane.act(env, obs)
    assert lane.side == -1.0 and lane.aim(obs)[1] == pytest.approx(-0.3 * lane.half_w)
    with pytest.raises(ValueError, match="frac"):
        LaneSteerer(env, frac=1.0)
    with pytest.raises(ValueError, match="Transit"):
        LaneSteerer(gym.make("flagenv/Navigate-v0"))
