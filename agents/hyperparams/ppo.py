"""rl-baselines3-zoo config module: ``--conf-file agents.hyperparams.ppo`` reads ppo.yml."""
from agents.hyperparams import read

hyperparams = read("ppo")
