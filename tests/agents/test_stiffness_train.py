"""Training in the stiffness modes (agents/train.py, agents/hyperparams):
the <env id>:<mode> entries, RecurrentPPO through the trainer and as a
controller (its LSTM state carried within an episode, reset between), and
the zoo's conf modules.  Synthetic tables of tests/envs/conftest.py."""
import importlib
import importlib.util
import inspect
import os
import subprocess
import sys

import numpy as np
import pytest

if importlib.util.find_spec("sb3_contrib") is None:
    pytest.skip("sb3-contrib is not installed (pip install 'flagenv[rl]')", allow_module_level=True)
import yaml  # noqa: E402
from sb3_contrib import RecurrentPPO  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402

from agents import hyperparams  # noqa: E402
from agents.evaluate import rollout  # noqa: E402
from agents.flex_eval import make_flex_env  # noqa: E402
from agents.train import ZOO_KEYS, TrainedAgent, canonical_algo, config_key, load_hyperparams, train  # noqa: E402
from tests.envs.conftest import write_synthetic_flex_data  # noqa: E402

TINY = {"n_steps": 16, "batch_size": 32, "n_epochs": 1}


@pytest.fixture(scope="module")
def flex_data(tmp_path_factory):
    return write_synthetic_flex_data(tmp_path_factory.mktemp("flex_train"))


@pytest.mark.parametrize("algo, cls", [("ppo", PPO), ("recurrent_ppo", RecurrentPPO)])
@pytest.mark.parametrize("mode", ["stiffness", "both"])
def test_mode_entries_are_what_the_zoo_and_the_trainer_accept(algo, cls, mode):
    raw = hyperparams.read(algo)
    assert raw == yaml.safe_load(hyperparams.path(algo).read_text())
    entry = raw[f"flagenv/Reach-v0:{mode}"]
    assert entry["env_kwargs"]["action_mode"] == mode and isinstance(entry["env_kwargs"], dict)
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "env", "policy"}
    assert not set(entry) - set(ZOO_KEYS) - accepted
    for k in ("policy_kwargs", "normalize"):
        if isinstance(entry.get(k), str):
            eval(entry[k], {})
    hp = load_hyperparams(algo, "flagenv/Reach-v0", mode=mode)
    assert hp["env_kwargs"]["action_mode"] == mode
    assert "stiffness_map" not in hp["env_kwargs"]  # the data paths are the caller's, never the YAML's
    # the zoo's conf module maps the env id to the mode's entry
    conf = importlib.import_module(f"agents.hyperparams.{algo}_{mode}")
    assert conf.hyperparams["flagenv/Reach-v0"] == entry
    assert conf.hyperparams == {k[: -len(mode) - 1]: v for k, v in raw.items() if k.endswith(f":{mode}")}


def test_keys_and_algo_names():
    assert config_key("flagenv/Reach-v0") == config_key("flagenv/Reach-v0", "height") == "flagenv/Reach-v0"
    assert config_key("flagenv/Reach-v0", "both") == "flagenv/Reach-v0:both"
    assert canonical_algo("ppo_lstm") == canonical_algo("RECURRENT_PPO") == "recurrent_ppo"
    with pytest.raises(ValueError, match="algo"):
        canonical_algo("a2c")
    with pytest.raises(ValueError, match="mode"):
        config_key("flagenv/Reach-v0", "hairs")
    with pytest.raises(ValueError, match="no entry"):
        load_hyperparams("recurrent_ppo", "flagenv/Reach-v0")  # no height-mode LSTM entry
    assert load_hyperparams("ppo", "flagenv/Reach-v0")["env_kwargs"] == {"gamma": 0.99}  # height mode as before


def test_recurrent_ppo_trains_and_acts_with_its_memory(tmp_path, flex_data):
    run = tmp_path / "rppo"
    cfg = train("flagenv/Reach-v0", "recurrent_ppo", 64, run, mode="stiffness", n_envs=2, overrides=TINY,
                env_kwargs=flex_data, progress=False, eval_freq=10_000, n_eval_episodes=1)
    assert cfg["algo"] == "recurrent_ppo" and cfg["mode"] == "stiffness" and cfg["num_timesteps"] >= 64
    assert cfg["env_kwargs"]["stiffness_map"] == flex_data["stiffness_map"]
    agent = TrainedAgent(run)
    assert agent.recurrent and isinstance(agent.model, RecurrentPPO)
    env = make_flex_env("flagenv/Reach-v0", agent.env_kwargs, "transient", max_episode_steps=20)
    e1 = rollout(env, agent, 100_000, record=True)
    assert agent._state is not None  # the LSTM state is carried from step to step
    e2 = rollout(env, agent, 100_000, record=True)  # reset() clears it: the same episode again
    assert e1["trajectory"]["Fm_ref"] == e2["trajectory"]["Fm_ref"] and e1["return"] == e2["return"]
    # the memory evolves: the same observation twice leaves two different LSTM states
    obs, _ = env.reset(seed=100_001)
    agent.reset()
    agent.act(env, obs)
    h1 = np.array(agent._state[0], copy=True)
    agent.act(env, obs)
    assert not np.allclose(h1, agent._state[0])


def test_ppo_trains_in_stiffness_mode(tmp_path, flex_data):
    cfg = train("flagenv/Reach-v0", "ppo", 64, tmp_path / "ppo", mode="both", n_envs=2, overrides=TINY,
                env_kwargs=flex_data, progress=False, eval_freq=10_000, n_eval_episodes=1)
    assert cfg["env_kwargs"]["action_mode"] == "both"
    agent = TrainedAgent(tmp_path / "ppo")
    env = make_flex_env("flagenv/Reach-v0", agent.env_kwargs, "transient", max_episode_steps=5)
    ep = rollout(env, agent, 100_000)
    assert ep["steps"] == 5


@pytest.mark.slow
def test_zoo_trains_recurrent_ppo_in_stiffness_mode(tmp_path, flex_data):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    kw = [f"stiffness_map:'{flex_data['stiffness_map']}'", f"transient_model:'{flex_data['transient_model']}'"]
    r = subprocess.run([sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo_lstm", "--env", "flagenv/Reach-v0",
                        "--gym-packages", "flagenv", "--conf-file", "agents.hyperparams.recurrent_ppo_stiffness",
                        "--num-threads", "1", "-n", "128", "--seed", "0", "-f", str(tmp_path / "logs"),
                        "--env-kwargs", *kw, "--hyperparams", "n_envs:2", "n_steps:32", "batch_size:32",
                        "n_epochs:1"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    run = tmp_path / "logs" / "ppo_lstm" / "flagenv-Reach-v0_1"
    model = RecurrentPPO.load(run / "flagenv-Reach-v0.zip", device="cpu")
    assert model.observation_space.shape == (5,)  # the stiffness mode's observation


@pytest.mark.slow
def test_cli_trains_and_evaluates_in_stiffness_mode(tmp_path, flex_data, capsys):
    from flagenv.cli import main

    out = tmp_path / "run"
    data = [f"--env-kwarg=stiffness_map=\"{flex_data['stiffness_map']}\"",
            f"--env-kwarg=transient_model=\"{flex_data['transient_model']}\""]
    assert main(["train", "--algo", "recurrent_ppo", "--mode", "stiffness", "--timesteps", "64", "--n-envs", "2",
                 "--out", str(out), "--quiet", *data]) == 0
    assert main(["evaluate", "--model", str(out), "--episodes", "2", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "| recurrent_ppo |" in text and "| qs-bang-bang |" in text and "fidelity `transient`" in text
    assert (out / "evaluation.json").exists()


def test_cli_refuses_a_stiffness_mode_without_its_data(tmp_path, capsys):
    from flagenv.cli import main

    rc = main(["train", "--mode", "stiffness", "--out", str(tmp_path / "r"), "--quiet",
               f"--env-kwarg=stiffness_map=\"{tmp_path / 'none.json'}\""])
    err = capsys.readouterr().err
    assert rc == 2 and "none.json" in err and "Traceback" not in err
