"""rl-baselines3-zoo config module: ``--conf-file agents.hyperparams.ppo_stiffness`` reads the
``<env id>:stiffness`` entries of ppo.yml, keyed by env id."""
from agents.hyperparams import read_mode

hyperparams = read_mode("ppo", "stiffness")
