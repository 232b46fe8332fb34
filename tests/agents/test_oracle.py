"""The oracle: its model is the env, it matches brute force on small cases,
and no controller beats it on the same seeds."""
import gymnasium as gym
import numpy as np
import pytest

from agents.baselines import default_baselines, BangBang, FixedGait
from agents.evaluate import rollout
from agents.oracle import ReachOracle, SurrogateModel, brute_force_best

from .conftest import return_from


@pytest.mark.parametrize("kw", [{}, {"switch_model": "rate", "switch_time": 2.0},
                                {"action_type": "continuous"}, {"beats_per_step": 2.0}])
def test_model_reproduces_env_steps(kw):
    env = gym.make("flagenv/Reach-v0", **kw)
    m = SurrogateModel(env, n_actions=5)
    u = env.unwrapped
    rng = np.random.default_rng(1)
    for seed in range(3):
        env.reset(seed=seed)
        for _ in range(60):
            s = (u.target, u.x, u.H, u.H_cmd, u.hold_count)
            ia = int(rng.integers(len(m.actions)))
            x1, H1, r, k1, d = m.step(s[0], np.array([s[1]]), np.array([s[2]]), s[3], np.array([s[4]]),
                                      np.array([m.levels[ia]]))
            _, rew, term, trunc, info = env.step(m.actions[ia])
            assert x1[0] == pytest.approx(u.x, abs=1e-13)
            assert H1[0] == pytest.approx(u.H, abs=1e-13)
            assert r[0] == pytest.approx(rew, abs=1e-12)
            assert k1[0] == u.hold_count and bool(d[0]) == term
            if term or trunc:
                break


def test_model_refuses_what_it_cannot_plan():
    with pytest.raises(ValueError, match="drift"):
        SurrogateModel(gym.make("flagenv/Reach-v0", drift_speed=0.01))
    with pytest.raises(ValueError, match="whole number"):
        SurrogateModel(gym.make("flagenv/Reach-v0", beats_per_step=0.5))
    with pytest.raises(ValueError, match="Reach"):
        SurrogateModel(gym.make("flagenv/Shuttle-v0"))


CASES = [  # (target, start x): approach from either side, a start against the end stop
    (0.75, 0.82), (0.75, 0.68), (0.75, 0.5), (2.25, 2.2), (1.5, 1.62)]


@pytest.mark.parametrize("hold_bonus", [0.0, 0.1])
def test_oracle_matches_brute_force_on_short_horizons(hold_bonus):
    H = 6
    env = gym.make("flagenv/Reach-v0", hold_bonus=hold_bonus, hold_beats=2, tolerance=0.02, max_episode_steps=H)
    oracle = ReachOracle(env, nx=201, nh=21, nb=21)
    for target, x0 in CASES:
        R = return_from(env, oracle, target, x0)
        best, _ = brute_force_best(oracle.model, target, x0, 0.0, 0.0, 0, H)
        assert R <= best + 1e-9  # brute force is the exact optimum
        assert R >= best - 0.02, (target, x0, R, best)


def test_brute_force_is_exhaustive():
    env = gym.make("flagenv/Reach-v0", hold_beats=1, tolerance=0.05, max_episode_steps=3)
    m = SurrogateModel(env)
    best, seq = brute_force_best(m, 1.5, 1.4, 0.0, 0.0, 0, 3)
    # every sequence replayed through the model scores at most the best
    for a in range(5):
        for b in range(5):
            for c in range(5):
                x, H, cmd, k, R, done = np.array([1.4]), np.array([0.0]), 0.0, np.array([0]), 0.0, False
                for i in (a, b, c):
                    if done:
                        break
                    x, H, r, k, d = m.step(1.5, x, H, cmd, k, np.array([m.levels[i]]))
                    cmd, R, done = m.levels[i], R + r[0], bool(d[0])
                assert R <= best + 1e-12
    assert len(seq) == 3


def test_no_controller_beats_the_oracle_on_the_same_seeds(reach):
    oracle = ReachOracle(reach)
    ctrls = default_baselines(reach)
    ctrls["bang-bang-relay"] = BangBang(reach, hover=False)
    ctrls["alternate"] = FixedGait(reach, pattern=[0.0, 0.125], name="alternate")
    for seed in range(100, 104):
        R_or = rollout(reach, oracle, seed)["return"]
        for name, c in ctrls.items():
            R = rollout(reach, c, seed)["return"]
            assert R <= R_or + 1e-6, (name, seed, R, R_or)


@pytest.mark.parametrize("hold_bonus, success_bonus", [(0.1, 1.0), (0.05, 1.0), (0.5, 5.0)])
def test_the_hold_bonus_cannot_be_farmed(hold_bonus, success_bonus):
    """The env pays the hold bonus as the shaping gamma Phi(s') - Phi(s) on the
    hold count; the return-optimal policy therefore reaches and holds (an early
    success), instead of dithering at the band's edge until the time limit.
    (Undiscounted, an episode cut by the time limit keeps gamma Phi of its last
    state, up to gamma hold_bonus (hold_steps - 1): the oracle succeeds while
    that stays below success_bonus.)"""
    env = gym.make("flagenv/Reach-v0", hold_bonus=hold_bonus, success_bonus=success_bonus)
    oracle = ReachOracle(env, nx=201, nh=21)
    ep = rollout(env, oracle, 101)
    assert ep["success"] and ep["steps"] < 100
