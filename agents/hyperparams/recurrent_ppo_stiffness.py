"""rl-baselines3-zoo config module: ``--conf-file agents.hyperparams.recurrent_ppo_stiffness`` reads the
``<env id>:stiffness`` entries of recurrent_ppo.yml, keyed by env id."""
from agents.hyperparams import read_mode

hyperparams = read_mode("recurrent_ppo", "stiffness")
