"""The stiffness modes' oracle (agents/flex_oracle.py): its model is the
env (hidden state included), its interpolated plan matches brute force on
small cases, and no controller beats it on the same seeds.  Runs on the
synthetic tables of tests/envs/conftest.py (test data, not physics)."""
import itertools
import math

import gymnasium as gym
import numpy as np
import pytest

import flagenv  # noqa: F401
from agents.baselines import QuasiStaticBangBang, RandomPolicy
from agents.evaluate import rollout
from agents.flex_oracle import FlexModel, FlexReachOracle, _Grid, brute_force_best
from tests.envs.conftest import write_synthetic_flex_data


@pytest.fixture(scope="module")
def flex_data(tmp_path_factory):
    return write_synthetic_flex_data(tmp_path_factory.mktemp("flex_agents"))


def _state(m, u):
    return (u.target, u.x, u.H, u.S, u.backend.get_hidden(), m.command_index(u.H_cmd, u.S_cmd), u.hold_count)


@pytest.mark.parametrize("mode, action_type, fidelity, extra", [
    ("stiffness", "discrete", "transient", {}),
    ("stiffness", "continuous", "transient", {}),
    ("stiffness", "discrete", "quasistatic", {}),
    ("stiffness", "discrete", "transient", {"stiffness_time": 2.5, "beats_per_step": 2.0}),
    ("both", "discrete", "transient", {}),
    ("both", "continuous", "transient", {"switch_model": "rate", "H_min": 0.03}),
])
def test_model_reproduces_env_steps(flex_data, mode, action_type, fidelity, extra):
    env = gym.make("flagenv/Reach-v0", action_mode=mode, action_type=action_type, fidelity=fidelity,
                   **flex_data, **extra)
    m = FlexModel(env)
    u = env.unwrapped
    rng = np.random.default_rng(1)
    for seed in range(3):
        env.reset(seed=seed)
        for _ in range(50):
            s = _state(m, u)
            ia = int(rng.integers(len(m.actions)))
            x1, H1, S1, phi1, r, k1, d = m.step(*[np.array([v]) for v in s], np.array([ia]))
            _, rew, term, trunc, _ = env.step(m.actions[ia])
            assert x1[0] == pytest.approx(u.x, abs=1e-12)
            assert H1[0] == pytest.approx(u.H, abs=1e-13) and S1[0] == pytest.approx(u.S, abs=1e-12)
            assert phi1[0] == pytest.approx(u.backend.get_hidden(), abs=1e-12)  # the hidden state
            assert r[0] == pytest.approx(rew, abs=1e-11)
            assert k1[0] == u.hold_count and bool(d[0]) == term
            if term or trunc:
                break


def test_model_refuses_what_it_cannot_plan(flex_data):
    with pytest.raises(ValueError, match="stiffness"):
        FlexModel(gym.make("flagenv/Reach-v0"))
    with pytest.raises(ValueError, match="drift"):
        FlexModel(gym.make("flagenv/Reach-v0", action_mode="stiffness", drift_speed=0.01, **flex_data))
    with pytest.raises(ValueError, match="Reach"):
        FlexModel(gym.make("flagenv/Shuttle-v0", action_mode="stiffness", **flex_data))


def test_grid_interpolation_is_exact_for_multilinear_functions():
    rng = np.random.default_rng(0)
    g = _Grid([np.linspace(0, 1, 4), np.array([-2.0, 0.5, 3.0]), np.linspace(1, 2, 5)])
    P = g.points()
    f = lambda a, b, c: 1.0 + 2 * a - b + 0.5 * c + a * b - 3 * b * c + a * b * c  # noqa: E731
    V = f(*P)
    q = [rng.uniform(0, 1, 200), rng.uniform(-2, 3, 200), rng.uniform(1, 2, 200)]
    flat, w = g.weights(q)
    np.testing.assert_allclose(np.sum(V[flat] * w, axis=0), f(*q), atol=1e-12)
    np.testing.assert_allclose(w.sum(axis=0), 1.0)


def _short_env(flex_data, H, **kw):
    kw = {"hold_beats": 2, "tolerance": 0.02, **kw}
    return gym.make("flagenv/Reach-v0", action_mode="stiffness", max_episode_steps=H, **flex_data, **kw)


CASES = [(0.75, 0.82), (0.75, 0.68), (0.75, 0.5), (2.25, 2.2), (1.5, 1.62)]


@pytest.mark.parametrize("kw", [{}, {"hold_bonus": 0.0, "stiffness_time": 0.5}])
def test_oracle_matches_brute_force_on_short_horizons(flex_data, kw):
    """The oracle acting on the env (its interpolated plan plus a short exact
    lookahead, from the true hidden state) against the exhaustive optimum of
    every 5^6 action sequence on the same model."""
    H = 6
    env = _short_env(flex_data, H, **kw)
    oracle = FlexReachOracle(env, nx=201, ns=9, nphi=17, nb=21, lookahead=2)
    u = env.unwrapped
    gaps = []
    for target, x0 in CASES:
        env.reset(seed=0)
        u.target, u.x = target, x0
        R = 0.0
        while True:
            _, r, term, trunc, _ = env.step(oracle.act(env))
            R += r
            if term or trunc:
                break
        best, _ = brute_force_best(oracle.model, target, x0, u.H_fixed, u.S_lo, u.S_lo, 0, 0, H)
        assert R <= best + 1e-9  # brute force is the exact optimum
        gaps.append(best - R)
    assert max(gaps) <= 0.02, gaps


def test_oracle_value_interpolation_against_brute_force_from_a_soft_hidden_state(flex_data):
    """The plan's value V_m itself (no lookahead) at states whose hidden φ
    lies between grid nodes and differs from the material's S: the hair
    memory dimension is interpolated, not assumed settled."""
    H = 5
    env = _short_env(flex_data, H)
    # nx = 401: with the hairs' rate term the start (1.62, floppy material, stiff hairs) lies where V
    # steps in x, and at nx = 201 the x interpolation alone is 0.12 off (checked: nphi 17 -> 33 changes
    # nothing, nx 201 -> 401 brings it to 0.006)
    oracle = FlexReachOracle(env, nx=401, ns=9, nphi=17, nb=21, lookahead=1)
    m = oracle.model
    for (target, x0), (S0, phi0) in itertools.product([(0.75, 0.68), (1.5, 1.62)],
                                                      [(m.S_lo, m.S_hi - 0.3), (m.S_hi, m.S_lo + 0.7)]):
        p = oracle.plan(target)
        c0 = m.command_index(m.H_fixed, S0)
        V = float(p.value(H, np.array([x0]), m.H_fixed, S0, phi0, c0, 0)[0])
        best, _ = brute_force_best(m, target, x0, m.H_fixed, S0, phi0, c0, 0, H)
        assert V == pytest.approx(best, abs=0.03), (target, x0, S0, phi0, V, best)


def test_brute_force_is_exhaustive(flex_data):
    env = _short_env(flex_data, 3, hold_beats=1)
    m = FlexModel(env)
    u = env.unwrapped
    best, seq = brute_force_best(m, 1.5, 1.4, u.H_fixed, u.S_lo, u.S_lo, 0, 0, 3)
    for a in itertools.product(range(5), repeat=3):
        x, S, phi, c, k, R, done = [np.array([v]) for v in (1.4, u.S_lo, u.S_lo)] + [0, np.array([0]), 0.0, False]
        for i in a:
            if done:
                break
            x, _, S, phi, r, k, d = m.step(1.5, x, u.H_fixed, S, phi, c, k, np.array([i]))
            c, R, done = i, R + r[0], bool(d[0])
        assert R <= best + 1e-12
    assert len(seq) == 3


@pytest.mark.slow
def test_no_controller_beats_the_oracle_on_the_same_seeds(flex_data):
    env = gym.make("flagenv/Reach-v0", action_mode="stiffness", **flex_data)
    oracle = FlexReachOracle(env)
    ctrls = {"qs-bang-bang": QuasiStaticBangBang(env), "relay": QuasiStaticBangBang(env, hover=False),
             "random": RandomPolicy(env)}
    for seed in range(100, 103):
        R_or = rollout(env, oracle, seed)["return"]
        for name, c in ctrls.items():
            R = rollout(env, c, seed)["return"]
            assert R <= R_or + 1e-6, (name, seed, R, R_or)


def test_oracle_reads_the_hidden_state_and_its_tracking_copy_estimates_it(flex_data):
    env = gym.make("flagenv/Reach-v0", action_mode="stiffness", **flex_data)
    oracle = FlexReachOracle(env, nx=101, ns=5, nphi=9, nb=21, lookahead=1)
    u = env.unwrapped
    tr = oracle.tracking_copy()
    assert tr.plans is oracle.plans and not tr.reads_hidden and oracle.reads_hidden
    env.reset(seed=3)
    tr.reset()
    for a in (4, 4, 4, 0, 0, 2):
        st = tr.state_of(env)
        assert st[4] == pytest.approx(u.backend.get_hidden(), abs=1e-12)  # φ tracked on the same model
        tr._last = (u.x, u.H, u.S, st[4], a)
        env.step(a)
    # the hidden state matters: the same observation (a floppy material, target in -x) with hairs still
    # stiff (just softened: they bend over tau = 3 beats, and the synthetic rate term k = +2e-3 λ carries
    # the swimmer k Δφ = 0.014 λ away from the target while they do) is worth less than with hairs already
    # bent (with 10 steps to go: the Reach return's progress term telescopes, so given time both succeed)
    p = oracle.plan(1.5)
    v_bent = p.value(10, np.array([1.8]), u.H_fixed, u.S_hi, u.S_hi, 4, 0)[0]
    v_straight = p.value(10, np.array([1.8]), u.H_fixed, u.S_hi, u.S_lo, 4, 0)[0]
    assert math.isfinite(v_bent) and v_bent > v_straight + 0.05, (v_bent, v_straight)
