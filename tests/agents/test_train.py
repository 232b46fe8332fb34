"""Tiny training runs end to end, save/load, resume (PPO and SAC)."""
import json

import numpy as np
import pytest

import stable_baselines3  # noqa: E402,F401  (the rl extra; CI installs it)

from agents.evaluate import make_env  # noqa: E402
from agents.train import TrainedAgent, latest_checkpoint, load_hyperparams, parse_value, train  # noqa: E402

TINY_PPO = {"n_steps": 64, "batch_size": 64, "n_epochs": 2, "normalize": {"norm_obs": True, "norm_reward": True}}
TINY_SAC = {"learning_starts": 50, "batch_size": 32, "buffer_size": 1000}


def test_hyperparams_follow_the_zoo_layout():
    for algo, env_id in (("ppo", "flagenv/Reach-v0"), ("sac", "flagenv/ReachContinuous-v0")):
        hp = load_hyperparams(algo, env_id)
        for k in ("n_timesteps", "policy", "n_envs", "normalize", "policy_kwargs", "env_kwargs"):
            assert k in hp
        assert isinstance(hp["env_kwargs"], dict) and isinstance(hp["policy_kwargs"], dict)
    assert parse_value("dict(a=1, b=[1, 2], c=dict(d=-0.5))") == {"a": 1, "b": [1, 2], "c": {"d": -0.5}}
    assert parse_value("{'norm_obs': True}") == {"norm_obs": True}
    assert parse_value("MlpPolicy") == "MlpPolicy"
    with pytest.raises(ValueError):
        parse_value("dict(a=__import__('os'))")
    with pytest.raises(ValueError, match="no entry"):
        load_hyperparams("ppo", "CartPole-v1")


def _actions(agent, env_id, kw, seeds=(0, 1)):
    env = make_env(env_id, "surrogate", kw)
    out = []
    for s in seeds:
        obs, _ = env.reset(seed=s)
        for _ in range(20):
            a = agent.act(env, obs)
            out.append(np.asarray(a).copy())
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                break
    return np.array(out)


def test_tiny_ppo_run_saves_loads_and_resumes(tmp_path):
    out = tmp_path / "ppo"
    cfg = train("flagenv/Reach-v0", "ppo", 256, out, n_envs=2, eval_freq=128, save_freq=128, progress=False,
                n_eval_episodes=1,
                overrides=TINY_PPO)
    assert cfg["num_timesteps"] == 256
    for f in ("model.zip", "vecnormalize.pkl", "config.json", "eval/evaluations.npz"):
        assert (out / f).exists(), f
    assert list((out / "monitor").glob("*.monitor.csv"))
    assert latest_checkpoint(out)[2] == 256
    # save -> load gives identical deterministic actions (obs statistics frozen)
    a1 = _actions(TrainedAgent(out), "flagenv/Reach-v0", cfg["env_kwargs"])
    a2 = _actions(TrainedAgent(out / "model.zip"), "flagenv/Reach-v0", cfg["env_kwargs"])
    np.testing.assert_array_equal(a1, a2)
    stats = TrainedAgent(out).obs_rms.mean.copy()
    # resume continues the step count from the newest checkpoint
    cfg2 = train("flagenv/Reach-v0", "ppo", 512, out, n_envs=2, eval_freq=128, save_freq=128, progress=False,
                 n_eval_episodes=1,
                 overrides=TINY_PPO, resume=True)
    assert cfg2["resumed_from_steps"] == 256 and cfg2["num_timesteps"] == 512
    assert json.loads((out / "config.json").read_text())["num_timesteps"] == 512
    assert latest_checkpoint(out)[2] == 512
    assert not np.array_equal(TrainedAgent(out).obs_rms.mean, stats)  # statistics kept updating in training


def test_resume_without_a_checkpoint_fails(tmp_path):
    with pytest.raises(FileNotFoundError):
        train("flagenv/Reach-v0", "ppo", 128, tmp_path / "none", resume=True, progress=False)


def test_tiny_sac_run_on_continuous_actions(tmp_path):
    out = tmp_path / "sac"
    cfg = train("flagenv/ReachContinuous-v0", None, 100, out, eval_freq=100, save_freq=50, progress=False,
                n_eval_episodes=1,
                overrides=TINY_SAC)
    assert cfg["algo"] == "sac" and cfg["num_timesteps"] == 100
    a1 = _actions(TrainedAgent(out), "flagenv/ReachContinuous-v0", cfg["env_kwargs"])
    a2 = _actions(TrainedAgent(out), "flagenv/ReachContinuous-v0", cfg["env_kwargs"])
    np.testing.assert_array_equal(a1, a2)
    assert np.all(np.abs(a1) <= 1)
    cfg2 = train("flagenv/ReachContinuous-v0", "sac", 150, out, eval_freq=100, save_freq=50, progress=False,
                 n_eval_episodes=1,
                 overrides=TINY_SAC, resume=True)
    assert cfg2["num_timesteps"] == 150 and cfg2["resumed_from_steps"] == 100


def test_flagenv_train_tensorboard_writes_event_files(tmp_path):
    """A short ``flagenv train --tensorboard DIR`` leaves TensorBoard event files with scalars in DIR."""
    import yaml
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from agents.hyperparams import read
    from flagenv.cli import main

    table = {"flagenv/Reach-v0": {**read("ppo")["flagenv/Reach-v0"], "n_envs": 2, "n_steps": 32, "batch_size": 32,
                                  "n_epochs": 1}}
    hp = tmp_path / "tiny.yml"
    hp.write_text(yaml.safe_dump(table))
    tb = tmp_path / "tb"
    assert main(["train", "--env", "flagenv/Reach-v0", "--algo", "ppo", "--timesteps", "192", "--out",
                 str(tmp_path / "run"), "--hyperparams", str(hp), "--tensorboard", str(tb), "--eval-freq", "100000",
                 "--save-freq", "100000", "--quiet"]) == 0
    events = sorted(tb.glob("ppo_*/events.out.tfevents.*"))
    assert events, sorted(str(p) for p in tb.rglob("*"))
    acc = EventAccumulator(str(events[0].parent))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"time/fps", "train/entropy_loss"} <= tags, tags
    assert not (tmp_path / "run" / "tb").exists()  # DIR replaces the default OUT/tb


def test_bench_plain_sb3_smoke(tmp_path, capsys):
    """scripts/bench_plain_sb3.py end to end at a tiny budget (no timing asserted)."""
    from tests.scripts import load_script

    bench = load_script("bench_plain_sb3")
    out = tmp_path / "b.json"
    assert bench.main(["--budgets", "1x64", "--seeds", "2", "--episodes", "1", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    (row,) = r["rows"]
    assert (row["n_envs"], row["timesteps"], len(row["success"])) == (1, 64, 2)
    assert all(s in (0.0, 1.0) for s in row["success"]) and len(r["loadavg_before"]) == 3
    assert row["steps_run"] == 2048  # one whole default rollout
    assert "| 1 | 64 (2,048) |" in capsys.readouterr().out
