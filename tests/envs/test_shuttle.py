import gymnasium as gym


def test_shuttle_delivers_with_a_bang_bang_policy():
    env = gym.make("flagenv/Shuttle-v0")
    obs, _ = env.reset(seed=1)
    events, bonus = [], 0.0
    for _ in range(1000):
        a = 4 if obs[0] > 0 else 0
        obs, r, term, trunc, info = env.step(a)
        assert not term
        bonus += info["reward_bonus"]
        if info["event"]:
            events.append(info["event"])
        if trunc:
            break
    assert trunc
    assert info["deliveries"] >= 2
    assert events[:2] == ["pickup", "delivery"]
    assert bonus == info["deliveries"] * env.unwrapped.delivery_bonus


def test_shuttle_target_follows_cargo():
    env = gym.make("flagenv/Shuttle-v0").unwrapped
    obs, _ = env.reset(seed=3)
    assert env.target == env.station_A and obs[-1] == 0.0
    while not env.carrying:
        obs, *_ = env.step(4 if obs[0] > 0 else 0)
    assert env.target == env.station_B and obs[-1] == 1.0
