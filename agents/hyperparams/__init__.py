"""The agents' hyper-parameter files, ``ppo.yml`` and ``sac.yml`` (one per
algorithm, keyed by env id, in rl-baselines3-zoo's format).

The modules ``agents.hyperparams.ppo`` and ``agents.hyperparams.sac`` expose
the same YAML as a ``hyperparams`` dict, which is what the zoo's
``--conf-file <module>`` imports, so that an installed flagenv needs no path::

    python -m rl_zoo3.train --algo ppo --env flagenv/Reach-v0 --gym-packages flagenv \\
        --conf-file agents.hyperparams.ppo --num-threads 1
"""
from pathlib import Path

HYPERPARAMS_DIR = Path(__file__).resolve().parent


def path(algo: str) -> Path:
    """The YAML file of ``algo`` ("ppo" or "sac")."""
    return HYPERPARAMS_DIR / f"{algo.lower()}.yml"


def read(algo: str) -> dict:
    """The raw YAML table of ``algo`` (strings unparsed, as the zoo reads it)."""
    import yaml

    with open(path(algo)) as fh:
        return yaml.safe_load(fh)
