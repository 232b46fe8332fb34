import gymnasium as gym
import pytest


def hover_policy(obs):
    """Extend to swim +x, retract to swim -x, hover near the reversal height."""
    d = obs[0] * 0.25  # target − x [λ] (D_REF = 0.25 λ)
    if d > 0.03:
        return 4
    if d < -0.03:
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
    """At gamma = 1, dithering in and out of the zone earns no bonus (potential shaping)."""
    env = gym.make("flagenv/Reach-v0", hold_beats=1000, gamma=1.0).unwrapped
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


def scripted_bonus(env, inside):
    """Step ``env`` (unwrapped) once per entry of ``inside``, placing the
    swimmer, hovering, on the target (True) or 3 tolerances away (False)
    before each step; returns the reward_bonus of each step."""
    tol = env.config["tolerance"]
    hover = env._levels[2]
    out = []
    for i in inside:
        env.x = env.target + (0.0 if i else 3 * tol)
        env.H = env.H_cmd = hover
        *_, info = env.step(2)
        assert (info["hold_steps"] > 0) == i
        out.append(info["reward_bonus"])
    return out


def discounted(rewards, gamma):
    return sum(gamma ** t * r for t, r in enumerate(rewards))


@pytest.mark.parametrize("gamma", [0.9, 0.99, 0.995, 1.0])
def test_an_enter_hold_leave_loop_cannot_be_farmed(gamma):
    """The hold bonus is gamma Phi(s') - Phi(s) with the learner's gamma: from
    outside the band, entering, holding k steps and leaving has a discounted
    return of zero for every k short of success.  (The old Phi(s') - Phi(s)
    gave +0.043 at gamma = 0.99, k = 9.)"""
    env = gym.make("flagenv/Reach-v0", gamma=gamma).unwrapped
    env.reset(seed=0)
    assert env.gamma == gamma
    for k in range(1, env.hold_steps):
        loop = scripted_bonus(env, [True] * k + [False])
        assert discounted(loop, gamma) <= 1e-12, (k, discounted(loop, gamma))
        assert discounted(loop, gamma) == pytest.approx(0.0, abs=1e-12)
        assert loop[0] == pytest.approx(gamma * env.hold_bonus)  # a gain now, given back later


def test_hold_bonus_at_success_and_truncation():
    """Phi = 0 at the terminal state, so that the shaping adds nothing to an
    episode that ends in success (discounted); a state short of success keeps
    its potential."""
    gamma = 0.99
    env = gym.make("flagenv/Reach-v0", gamma=gamma).unwrapped
    env.reset(seed=0)
    K = env.hold_steps
    bonus = scripted_bonus(env, [False] * 3 + [True] * K)
    assert env.success
    assert bonus[-1] == pytest.approx(env.success_bonus - env.hold_bonus * (K - 1))
    assert discounted(bonus, gamma) == pytest.approx(gamma ** (len(bonus) - 1) * env.success_bonus, abs=1e-12)
    # the env does not know of a time limit: a step that ends held, short of success, pays
    # gamma Phi(s') - Phi(s) whether or not TimeLimit truncates there (the learner bootstraps V(s'))
    env.reset(seed=0)
    bonus = scripted_bonus(env, [False, True, True, True, True])
    assert env.hold_count == 4 and not env.success
    assert bonus[-1] == pytest.approx(env.hold_bonus * (gamma * 4 - 3))


def test_gamma_is_validated_and_pickled():
    import pickle

    for bad in (0.0, 1.5, float("nan"), "0.99"):
        with pytest.raises(ValueError, match="gamma"):
            gym.make("flagenv/Reach-v0", gamma=bad)
    env = gym.make("flagenv/Shuttle-v0", gamma=0.995).unwrapped  # accepted by every task
    assert pickle.loads(pickle.dumps(env)).gamma == 0.995
