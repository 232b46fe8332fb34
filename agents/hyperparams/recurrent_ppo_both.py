"""rl-baselines3-zoo config module: ``--conf-file agents.hyperparams.recurrent_ppo_both`` reads the
``<env id>:both`` entries of recurrent_ppo.yml, keyed by env id."""
from agents.hyperparams import read_mode

hyperparams = read_mode("recurrent_ppo", "both")
