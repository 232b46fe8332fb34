"""rl-baselines3-zoo config module: ``--conf-file agents.hyperparams.sac`` reads sac.yml."""
from agents.hyperparams import read

hyperparams = read("sac")
