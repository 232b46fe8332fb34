"""The benchmark's additions: reused runs are checked (algorithm, budget, env
seeds), the transfer gap between two fidelities, and Transit's randomised,
unobserved flow (``scripts/benchmark.py``'s ``RandomFlow``) against envs
built with that flow."""
import json

import gymnasium as gym
import numpy as np
import pytest

import flagenv  # noqa: F401
from agents import protocol
from tests.scripts import load_script


def _fake_run(folder, algo="ppo", total=60_000, env0=1000):
    """A run folder as ``agents.train.train`` leaves it (config.json, a model.zip placeholder)."""
    folder.mkdir(parents=True)
    (folder / "model.zip").write_bytes(b"")
    (folder / "config.json").write_text(json.dumps({"algo": algo, "total_timesteps": total, "num_timesteps": total,
                                                    "env_seeds": [env0, env0 + 7], "wall_s": 1.0}))


@pytest.mark.parametrize("algo, total, env0, match", [  # run seed S = 1: the protocol's envs 1000..
    ("sac", 60_000, 1000, "a run of 'sac'"),            # another algorithm
    ("ppo", 200_000, 1000, "trained for 200000 steps"),  # another budget
    ("ppo", 60_000, 1, "not the protocol's"),            # the plain trainer's env seeds S + k
])
def test_reused_runs_of_another_algorithm_budget_or_env_seeds_are_refused(tmp_path, algo, total, env0, match):
    _fake_run(tmp_path / "old" / "ppo_reach_stiffness_seed1", algo=algo, total=total, env0=env0)
    with pytest.raises(ValueError, match=match):
        protocol.train_runs("flagenv/Reach-v0", 2, 60_000, tmp_path / "new", "ppo_reach_stiffness", base_seed=1,
                            reuse_from=tmp_path / "old", algo="ppo")


def test_reuse_from_a_folder_without_the_run_is_an_error(tmp_path):
    (tmp_path / "old").mkdir()
    with pytest.raises(FileNotFoundError, match="model.zip"):
        protocol.train_runs("flagenv/Reach-v0", 1, 60_000, tmp_path / "new", "ppo_x", reuse_from=tmp_path / "old")


def _eps(seeds, vals, success=True):
    return [{"seed": s, "unshaped": v, "success": success, "time": 1.0, "cost": 0.0, "return": v}
            for s, v in zip(seeds, vals)]


def test_transfer_gap_scores_both_fidelities_with_the_reference_tables_yardstick():
    """Gap per (run, seed) = (R_other − R_ref)/(R_best − R_idle) with the
    reference table's R_best per seed; the per-run gaps and their mean, by
    hand."""
    seeds = [10, 11, 12]
    ref = {"seeds": seeds, "idle_return": 0.0, "fidelity": "transient",
           "episodes": {"ppo": [_eps(seeds, [4.0, 8.0, 2.0]), _eps(seeds, [2.0, 4.0, 2.0])],
                        "relay": [_eps(seeds, [3.0, 6.0, 1.0])], "oracle": [_eps(seeds, [4.0, 8.0, 4.0])]}}
    summ = protocol.summarise_protocol(ref, reps=20)
    assert summ["best_per_seed"] == [4.0, 8.0, 4.0]
    sub = seeds[:2]  # the transfer runs on the first two seeds only
    other = {"seeds": sub, "idle_return": -9.0, "fidelity": "fsi",
             "episodes": {"ppo": [_eps(sub, [3.0, 8.0]), _eps(sub, [2.0, 6.0], success=False)],
                          "relay": [_eps(sub, [3.0, 4.0])]}}
    g = protocol.transfer_gap(ref, summ, other, reps=200)
    ppo = g["rows"]["ppo"]
    # run 0: (3 − 4)/4, (8 − 8)/8; run 1: (2 − 2)/4, (6 − 4)/8
    np.testing.assert_allclose(ppo["gap_matrix"], [[-0.25, 0.0], [0.0, 0.25]])
    assert ppo["run_gaps"] == pytest.approx([-0.125, 0.125]) and ppo["gap"] == pytest.approx(0.0)
    assert ppo["unshaped_gap"] == pytest.approx((-1 + 0 + 0 + 2) / 4)
    assert ppo["ci_over"] == "runs" and ppo["gap_lo"] <= 0.0 <= ppo["gap_hi"]
    assert ppo["success_ref"] == 1.0 and ppo["success_other"] == 0.5
    relay = g["rows"]["relay"]
    assert relay["ci_over"] == "seeds" and relay["gap"] == pytest.approx((0.0 - 2.0 / 8) / 2)
    assert "| ppo | 2 |" in protocol.markdown_transfer(g)
    bad = {**other, "seeds": [10, 99]}
    with pytest.raises(ValueError, match="not all among"):
        protocol.transfer_gap(ref, summ, bad)
    with pytest.raises(ValueError, match="runs"):
        protocol.transfer_gap(ref, summ, {**other, "episodes": {"ppo": other["episodes"]["ppo"][:1]}})


def _path(env, seed, steps=40):
    env.reset(seed=seed)
    a = np.array([2, 1])  # a steady turn: the flow's advection and vorticity both act
    xs = []
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(a)
        u = env.unwrapped
        xs.append((u.x, u.y, u.theta))
        if term or trunc:
            break
    return np.array(xs)


def test_random_flow_is_the_env_built_with_that_flow():
    """The wrapper's episode is the episode of a Transit-v0 built with the
    drawn u_c (same seed, same actions: the same path to the last digit), the
    draw is the same for a seed whatever came before, and it spans both
    signs."""
    bench = load_script("benchmark")
    env_id, kw = bench.task_of("transit-random0.02")
    assert kw == {"flow_speed": -0.02, "observe_flow": False}
    env = bench.wrapper_of("transit-random0.02")(gym.make(env_id, **kw))
    drawn = {}
    for seed in (100_000, 100_001, 100_000):
        _, info = env.reset(seed=seed)
        drawn.setdefault(seed, info["flow_speed"])
        assert info["flow_speed"] == drawn[seed]
        ref = gym.make(env_id, flow_speed=info["flow_speed"], observe_flow=False)
        np.testing.assert_array_equal(_path(env, seed), _path(ref, seed))
        ref.close()
    flows = []
    for seed in range(100_000, 100_040):
        flows.append(env.reset(seed=seed)[1]["flow_speed"])
    assert min(flows) < -0.01 and max(flows) > 0.01 and max(abs(f) for f in flows) <= 0.02
    with pytest.raises(ValueError, match="observe_flow=False"):
        bench.RandomFlow(gym.make(env_id, flow_speed=-0.02), 0.02)
    with pytest.raises(ValueError, match="flow_speed = -u_max"):
        bench.RandomFlow(gym.make(env_id, flow_speed=-0.01, observe_flow=False), 0.02)
