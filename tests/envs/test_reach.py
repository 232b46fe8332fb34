import gymnasium as gym
import pytest


def hover_policy(obs):
    """Extend to swim +x, retract to swim -x, hover near the reversal height."""
    d = obs[0]
    if d > 0.01:
        return 4
    if d < -0.01:
        return 0
    return 2


def test_reach_succeeds_with_a_bang_bang_policy():
    env = gym.make("flagenv/Reach-v0")
    obs, info = env.reset(seed=5)
    total = 0.0
    for _ in range(300):
        obs, r, term, trunc, info = env.step(hover_policy(obs))
        total += r
        if term or trunc:
            break
    assert term and info["is_success"]
    assert info["distance"] <= env.unwrapped.config["tolerance"]
    assert total > 1.0


def test_reach_start_and_target_drawn_from_stations():
    env = gym.make("flagenv/Reach-v0").unwrapped
    for s in range(20):
        env.reset(seed=s)
        assert env.target in env.stations
        assert abs(env.x - env.target) >= 2 * env.config["tolerance"]
        assert env.x_lo <= env.x <= env.x_hi


def test_reach_hold_counter_resets_when_leaving():
    env = gym.make("flagenv/Reach-v0", hold_beats=1000).unwrapped
    obs, _ = env.reset(seed=5)
    for _ in range(300):
        obs, *_ = env.step(hover_policy(obs))
    assert env.hold_count > 0 and obs[-1] > 0
    for _ in range(30):
        obs, *_ = env.step(4)
    assert env.hold_count == 0 and obs[-1] == 0


def test_hold_bonus_is_taken_back_on_leaving():
    """Dithering in and out of the zone earns no bonus (potential shaping)."""
    env = gym.make("flagenv/Reach-v0", hold_beats=1000).unwrapped
    obs, _ = env.reset(seed=5)
    bonus = 0.0
    held = False
    for _ in range(300):
        obs, r, term, trunc, info = env.step(hover_policy(obs))
        bonus += info["reward_bonus"]
        held = held or env.hold_count > 0
    assert held and bonus == pytest.approx(env.hold_bonus * env.hold_count, abs=1e-12)
    while env.hold_count > 0:
        obs, r, term, trunc, info = env.step(4)
        bonus += info["reward_bonus"]
    assert bonus == pytest.approx(0.0, abs=1e-12)


def test_reach_docstring_sections():
    from flagenv.envs import ReachEnv, ShuttleEnv

    for cls in (ReachEnv, ShuttleEnv):
        for sec in ("## Description", "## Action Space", "## Observation Space", "## Rewards", "## Starting State",
                    "## Episode End", "## Arguments", "## Version History"):
            assert sec in cls.__doc__, (cls, sec)


@pytest.mark.parametrize("bps", [0.5, 2.0])
def test_hold_time_in_beats(bps):
    env = gym.make("flagenv/Reach-v0", beats_per_step=bps, hold_beats=10).unwrapped
    assert env.hold_steps == round(10 / bps)
