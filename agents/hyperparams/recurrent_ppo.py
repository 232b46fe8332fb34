"""rl-baselines3-zoo config module: ``--conf-file agents.hyperparams.recurrent_ppo`` reads recurrent_ppo.yml
(its keys are ``<env id>:<mode>``: use the ``recurrent_ppo_<mode>`` modules for the zoo)."""
from agents.hyperparams import read

hyperparams = read("recurrent_ppo")
