"""rl-baselines3-zoo reads the project's hyper-parameter files as they are.

The documented command is

    python -m rl_zoo3.train --algo ppo --env flagenv/Reach-v0 --gym-packages flagenv \
        --conf-file agents.hyperparams.ppo --num-threads 1

(the path form ``--conf-file agents/hyperparams/ppo.yml`` works from the repo root).
"""
import importlib.util
import inspect
import os
import subprocess
import sys
from pathlib import Path

import pytest

# the rl extra (CI installs it).  Never import rl_zoo3 here: importing it patches
# gymnasium's TimeLimit for the whole process (rl_zoo3/gym_patches.py), which
# changes the info of every env made afterwards; the zoo runs in a subprocess.
if importlib.util.find_spec("rl_zoo3") is None:
    pytest.skip("rl-zoo3 is not installed (pip install 'flagenv[rl]')", allow_module_level=True)
import yaml  # noqa: E402
from stable_baselines3 import PPO, SAC  # noqa: E402

from agents import hyperparams  # noqa: E402
from agents.hyperparams import ppo as ppo_conf  # noqa: E402
from agents.hyperparams import sac as sac_conf  # noqa: E402
from agents.train import ZOO_KEYS, load_hyperparams  # noqa: E402

ALGOS = {"ppo": PPO, "sac": SAC}


@pytest.mark.parametrize("algo", sorted(ALGOS))
def test_every_entry_is_what_the_zoo_accepts(algo):
    raw = hyperparams.read(algo)
    assert raw == yaml.safe_load(hyperparams.path(algo).read_text())
    assert (ppo_conf if algo == "ppo" else sac_conf).hyperparams == raw  # the --conf-file module: same table
    accepted = set(inspect.signature(ALGOS[algo].__init__).parameters) - {"self", "env", "policy"}
    for env_id, hp in raw.items():
        # the zoo passes env_kwargs to the env as they are: a string (even "dict()") breaks it
        assert isinstance(hp.get("env_kwargs", {}), dict), env_id
        # the zoo evals policy_kwargs and normalize strings; the rest goes to the algorithm as is
        for k in ("policy_kwargs", "normalize"):
            if isinstance(hp.get(k), str):
                eval(hp[k], {})
        unknown = set(hp) - set(ZOO_KEYS) - accepted
        assert not unknown, f"{algo}.yml {env_id}: not arguments of {ALGOS[algo].__name__}: {unknown}"
        load_hyperparams(algo, env_id)  # and agents/train.py reads the same entry


def _zoo(args, cwd):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", "rl_zoo3.train", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_this_module_leaves_gymnasium_unpatched():
    assert "rl_zoo3" not in sys.modules


def test_zoo_trains_ppo_reach_with_the_project_hyperparams(tmp_path):
    """A few hundred steps through the zoo's own entry point, run from outside
    the repository (the module form of --conf-file needs no path)."""
    r = _zoo(["--algo", "ppo", "--env", "flagenv/Reach-v0", "--gym-packages", "flagenv",
              "--conf-file", "agents.hyperparams.ppo", "--num-threads", "1", "-n", "256", "--seed", "0",
              "-f", str(tmp_path / "logs"), "--hyperparams", "n_envs:2", "n_steps:64", "batch_size:64",
              "n_epochs:2"], cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    run = tmp_path / "logs" / "ppo" / "flagenv-Reach-v0_1"
    assert (run / "flagenv-Reach-v0.zip").exists(), sorted(p.name for p in run.iterdir())
    assert (run / "flagenv-Reach-v0" / "vecnormalize.pkl").exists()  # normalize came from ppo.yml
    model = PPO.load(run / "flagenv-Reach-v0.zip", device="cpu")
    yml = load_hyperparams("ppo", "flagenv/Reach-v0")
    assert model.n_steps == 64 and model.n_envs == 2  # the overrides
    assert model.ent_coef == yml["ent_coef"] and model.gamma == yml["gamma"]  # the rest from ppo.yml
    assert model.policy.net_arch == yml["policy_kwargs"]["net_arch"]


def test_zoo_reads_the_yaml_path_from_the_repo_root(tmp_path):
    repo = Path(__file__).resolve().parents[2]
    r = _zoo(["--algo", "sac", "--env", "flagenv/ReachContinuous-v0", "--gym-packages", "flagenv",
              "--conf-file", "agents/hyperparams/sac.yml", "--num-threads", "1", "-n", "64", "--seed", "0",
              "-f", str(tmp_path / "logs"), "--hyperparams", "learning_starts:32", "batch_size:16",
              "buffer_size:500"], cwd=repo)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert (tmp_path / "logs" / "sac" / "flagenv-ReachContinuous-v0_1" / "flagenv-ReachContinuous-v0.zip").exists()
