"""The evaluation protocol (agents/protocol.py) and the fixes it rests on:
the discount of evaluation, the bound's checks in compare_2d, the DP
planner's same-seed table."""
import gymnasium as gym
import numpy as np
import pytest

import flagenv  # noqa: F401
from agents import protocol
from agents.steer_baselines import PursuitSteerer


class _Trained(PursuitSteerer):
    """A stand-in for a TrainedAgent: pursuit's actions, a training config with a discount."""

    name = "stub"

    def __init__(self, gamma):
        self.env_kwargs = {"gamma": gamma}
        self.config = {"hyperparams": {"gamma": gamma}}


# -- the discount of evaluation ----------------------------------------------------
def test_compare_refuses_an_agent_evaluated_with_another_gamma():
    from agents.steer_eval import compare_2d

    with pytest.raises(ValueError, match="gamma"):
        compare_2d("flagenv/Navigate-v0", {"ppo": _Trained(0.995)}, episodes=1, progress=False,
                   max_episode_steps=2)
    r = compare_2d("flagenv/Navigate-v0", {"ppo": _Trained(0.995)}, episodes=1, progress=False,
                   env_kwargs=protocol.eval_env_kwargs(_Trained(0.995)), max_episode_steps=2)
    assert r["controllers"]["ppo"]["return"]["n"] == 1


def test_compare_1d_refuses_an_agent_evaluated_with_another_gamma():
    from agents.baselines import BangBang
    from agents.evaluate import compare, make_env

    bb = BangBang(make_env("flagenv/Reach-v0"))
    bb.env_kwargs = {"gamma": 0.995}
    with pytest.raises(ValueError, match="gamma"):
        compare("flagenv/Reach-v0", {"bb": bb}, episodes=1, progress=False)


def test_eval_env_kwargs_carries_the_training_gamma():
    a = _Trained(0.995)
    assert protocol.eval_env_kwargs(a) == {"gamma": 0.995}
    assert protocol.eval_env_kwargs(a, {"flow_speed": -0.02}) == {"gamma": 0.995, "flow_speed": -0.02}
    with pytest.raises(ValueError, match="gamma"):
        protocol.eval_env_kwargs(a, {"gamma": 0.99})
    assert protocol.trained_gamma(PursuitSteerer()) is None


def test_every_job_and_yaml_gamma_is_the_learners():
    """The YAML entries of the 2-D and 1-D ids pass the learner's gamma to the env."""
    import yaml

    from agents.hyperparams import HYPERPARAMS_DIR

    for f in HYPERPARAMS_DIR.glob("*.yml"):
        for key, hp in (yaml.safe_load(f.read_text()) or {}).items():
            g = (hp.get("env_kwargs") or {}).get("gamma")
            if g is not None and "gamma" in hp:
                assert g == hp["gamma"], (f.name, key)


# -- the strict bound in compare_2d --------------------------------------------------
def test_compare_2d_asserts_every_return_below_the_bound(monkeypatch):
    from agents import steer_eval

    monkeypatch.setattr(steer_eval, "bounds_for", lambda env_id, seeds, *a, **k: [{"seed": s, "return": -1e9}
                                                                                   for s in seeds])
    with pytest.raises(AssertionError, match="strict bound"):
        steer_eval.compare_2d("flagenv/Navigate-v0", {"pursuit": PursuitSteerer()}, episodes=1, progress=False,
                              max_episode_steps=2)


def test_bounds_for_refuses_bem():
    from agents.steer_eval import bounds_for

    with pytest.raises(ValueError, match="surrogate"):
        bounds_for("flagenv/Navigate-v0", [100_000], fidelity="bem")


# -- the DP row on the same seeds -----------------------------------------------------
def test_same_seeds_table_puts_every_row_on_the_dp_seeds():
    from agents.steer_baselines import steer_baselines
    from agents.steer_eval import compare_2d, same_seeds_2d

    env = gym.make("flagenv/Navigate-v0")
    res = compare_2d("flagenv/Navigate-v0", steer_baselines(env), episodes=3, progress=False, record=0)
    dp_like = compare_2d("flagenv/Navigate-v0", {"dp": PursuitSteerer()}, episodes=2, progress=False,
                         record=0)["episodes_raw"]["dp"]
    same = same_seeds_2d(res, 2, {"dp": dp_like})
    assert same["episodes"] == 2 and same["seeds"] == [100_000, 100_001]
    assert set(same["controllers"]) == {"pursuit", "random", "dp"}
    assert all(c["return"]["n"] == 2 for c in same["controllers"].values())
    assert same["controllers"]["dp"]["score"]["mean"] == pytest.approx(same["controllers"]["pursuit"]["score"]["mean"])
    with pytest.raises(ValueError, match="seeds"):
        same_seeds_2d(res, 3, {"dp": dp_like})


# -- seeds --------------------------------------------------------------------------
def test_training_env_seeds_do_not_overlap_across_runs_or_meet_the_held_out_ones():
    seeds = [protocol.run_seed(0, i) for i in range(10)]
    assert seeds == list(range(10))
    streams = [set(protocol.train_env_seeds(S, 8)) for S in seeds]
    for i in range(len(streams)):
        for j in range(i + 1, len(streams)):
            assert not streams[i] & streams[j]
    held = set(protocol.eval_seeds(50))
    assert not held & set().union(*streams)
    # the plain trainer's seeds overlap (seed S seeds envs S..S+7): what the protocol avoids
    assert {0 + k for k in range(8)} & {1 + k for k in range(8)}
    with pytest.raises(ValueError):
        protocol.run_seed(95, 10)  # S = 105: its envs would reach the held-out seeds


# -- statistics, against rliable's published definitions and examples ----------------------
# rliable's tests/rliable/metrics_test.py: score matrices (runs × tasks)
X = np.array([[1, 2], [2, 2], [1, 1], [2, 1]])
Y = np.array([[1, 1], [2, 2], [3, 3]])


def test_iqm_and_probability_of_improvement_match_rliables_examples():
    assert protocol.iqm(X) == 1.5 and protocol.iqm(Y) == 2.0
    assert protocol.probability_of_improvement(X, Y) == pytest.approx(1 / 3)
    assert protocol.probability_of_improvement(X, X) == 0.5
    # the 25 % trimmed mean over every entry: 8 values, the 2 lowest and 2 highest dropped
    assert protocol.iqm(np.array([[0], [1], [2], [3], [100], [4], [5], [6]])) == pytest.approx(3.5)


def test_stratified_bootstrap_on_known_cases():
    rng = np.random.default_rng(0)
    s = np.array([[0.0, 10.0], [1.0, 11.0]])
    for _ in range(50):  # runs are drawn within each task: the columns never mix
        b = protocol.stratified_resample(rng, s)
        assert set(b[:, 0]) <= {0.0, 1.0} and set(b[:, 1]) <= {10.0, 11.0}
    # one task, runs [0, 1], the mean: the bootstrap law is {0: 1/4, 1/2: 1/2, 1: 1/4}
    e = protocol.interval_estimate(np.array([[0.0], [1.0]]), lambda m: float(m.mean()), reps=4000)
    assert (e["point"], e["lo"], e["hi"]) == (0.5, 0.0, 1.0)
    # many runs of a normal score: the percentile interval of the mean is the normal one, ±1.96 σ/√n
    z = np.random.default_rng(1).standard_normal((400, 1))
    e = protocol.interval_estimate(z, lambda m: float(m.mean()), reps=2000)
    assert 0.5 * (e["hi"] - e["lo"]) == pytest.approx(1.96 * z.std() / 20, rel=0.15)
    # constant scores: the interval collapses onto the point
    e = protocol.interval_estimate(np.full((5, 3), 0.7), reps=200)
    assert e["lo"] == e["hi"] == pytest.approx(0.7)
    p = protocol.poi_interval(np.full((5, 1), 2.0), np.full((1, 1), 1.0), reps=100)
    assert (p["point"], p["lo"], p["hi"]) == (1.0, 1.0, 1.0)


def test_performance_profile_is_the_fraction_above_tau():
    s = np.array([[0.1, 0.5], [0.9, 0.95]])
    p = protocol.performance_profile(s, [0.0, 0.5, 0.92, 1.0], reps=200)
    assert p["profile"] == [1.0, 0.5, 0.25, 0.0]
    assert all(lo <= v <= hi for lo, v, hi in zip(p["lo"], p["profile"], p["hi"]))


def test_per_seed_normalisation():
    R = np.array([[5.0, 2.0, 1.0], [3.0, 4.0, 1.0]])  # two controllers, three seeds
    low = np.array([-1.0, -1.0, 1.0])
    high = R.max(axis=0)
    s = protocol.normalise_per_seed(R, low, high)
    np.testing.assert_allclose(s, [[1.0, 0.6, 1.0], [4 / 6, 1.0, 1.0]])
    assert protocol.normalise_per_seed(np.array([0.5]), np.array([1.0]), np.array([1.0]))[0] == 0.0


def test_unshaped_return_drops_the_hold_shaping_only():
    """Two hold steps from inside the disc: the shaping is γΦ₁ − Φ₀ + (0 − Φ₁) = (γ − 1)·h_b."""
    env = gym.make("flagenv/Navigate-v0", tolerance=0.6, hold_beats=4.0)
    u = env.unwrapped

    class Still:
        def reset(self, seed=None):
            pass

        def act(self, env, obs):
            return np.array([1, 1])

    env.reset(seed=0, options={"target": (3.0, 0.0), "start_pose": (3.0, 0.0, 0.0)})
    orig = env.reset
    env.reset = lambda seed=None: orig(seed=seed, options={"target": (3.0, 0.0), "start_pose": (3.0, 0.0, 0.0)})
    ep = protocol.rollout_protocol(env, Still(), 0)
    assert ep["success"] and ep["steps"] == 2
    assert ep["unshaped"] == pytest.approx(ep["return"] - (u.gamma - 1.0) * u.hold_bonus, abs=1e-12)
    assert ep["cost"] < 0 and ep["time"] == 4.0
    tr = gym.make("flagenv/Transit-v0")
    from agents.steer_baselines import PivotSteerer

    ep = protocol.rollout_protocol(tr, PivotSteerer(tr), 100_000)
    assert ep["unshaped"] == pytest.approx(ep["return"], abs=1e-9)  # Transit has no shaping


def test_provenance_records_commit_versions_command_seeds():
    p = protocol.provenance("python x.py", seeds=[1, 2])
    assert len(p["commit"]) == 40 and p["versions"]["numpy"] and p["command"] == "python x.py"
    assert p["seeds"] == [1, 2]


def test_reach_compare_under_the_protocol():
    """A 1-D compare result turned into the protocol's table: the idle
    reference is −c_min·N, the best controller per seed scores 1, the
    unshaped return drops Reach's hold shaping."""
    from agents.evaluate import compare, controllers_for

    ctrls = {k: v for k, v in controllers_for("flagenv/Reach-v0", {}).items() if k in ("oracle", "relay", "random")}
    res = compare("flagenv/Reach-v0", ctrls, episodes=4, progress=False, record=0)
    pres = protocol.from_compare(res)
    env = gym.make("flagenv/Reach-v0")
    u = env.unwrapped
    P_min = min(u.backend.cycle_average(h)[1] for h in u._levels)
    assert pres["idle_return"] == pytest.approx(-u.config["w_power"] * P_min / u._P_ref * 300)
    summ = protocol.summarise_protocol(pres, reference="relay", reps=100)
    S = np.array([summ["normalised"][k][0] for k in ("oracle", "relay", "random")])
    np.testing.assert_allclose(S.max(axis=0), 1.0)
    e = res["episodes_raw"]["oracle"][0]
    assert e["success"] and e["unshaped"] - e["return"] == pytest.approx(
        -u.hold_bonus * (u.gamma - 1.0) * sum(range(1, u.hold_steps)), rel=1e-6, abs=1e-9)
    md = protocol.markdown_protocol(pres, summ, "Reach", reference="relay")
    assert "| relay | 1 |" in md and "P(run beats relay)" in md


@pytest.mark.parametrize("mode", ["stiffness", "both"])
def test_idle_return_in_the_stiffness_modes_is_the_least_power_held(mode):
    """The stiffness modes' idle reference −c_min·N against the env's own
    power accounting: holding each command for a whole episode at the
    quasi-static model, the least realised power sum is the idle return (the
    settled gait's table power; the lag from the reset's command is small),
    and no command holds for less."""
    from agents.baselines import candidate_actions

    env = gym.make("flagenv/Reach-v0", action_mode=mode, fidelity="quasistatic")
    low = protocol.idle_return(env)
    held = []
    for a in candidate_actions(env):
        env.reset(seed=3)
        Rp = 0.0
        while True:
            _, _, term, trunc, info = env.step(a)
            Rp += info["reward_power"]
            if term or trunc:
                break
        held.append(Rp)
    assert low < 0
    assert max(held) == pytest.approx(low, rel=0.01)
    assert all(h <= low * (1 - 0.01) for h in held)  # none holds for less than the idle power (1 % lag slack)
    assert protocol.idle_fidelity({"action_mode": mode}) == "transient"
    assert protocol.idle_fidelity({}) == "surrogate"


def test_p_improvement_is_against_the_heuristic_with_the_higher_iqm():
    """``summarise_best_heuristic`` picks, of the heuristics in the table, the
    one with the highest IQM, and P(run beats it) is the Mann–Whitney
    fraction against that one (here by construction: 'b' is best on every
    seed, so a run that beats 'a' everywhere and loses to 'b' everywhere has
    P = 0)."""
    def eps(vals):
        return [{"unshaped": v, "success": True, "time": 1.0, "cost": 0.0, "return": v} for v in vals]

    res = {"seeds": [0, 1, 2, 3], "idle_return": 0.0,
           "episodes": {"ppo": [eps([2.0, 2.0, 2.0, 2.0]), eps([2.5, 2.5, 2.5, 2.5])],
                        "a": [eps([1.0, 1.0, 1.0, 1.0])], "b": [eps([3.0, 3.0, 3.0, 3.0])],
                        "oracle": [eps([4.0, 4.0, 4.0, 4.0])]}}
    summ, ref = protocol.summarise_best_heuristic(res, ("a", "b"), reps=50)
    assert ref == "b"
    assert summ["rows"]["ppo"]["p_beats_b"]["point"] == 0.0
    assert summ["rows"]["a"]["p_beats_b"]["point"] == 0.0 and summ["rows"]["oracle"]["p_beats_b"]["point"] == 1.0
    with pytest.raises(ValueError, match="heuristics"):
        protocol.summarise_best_heuristic(res, ("relay",), reps=10)
