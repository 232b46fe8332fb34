"""The agents' hyper-parameter files, ``ppo.yml``, ``sac.yml`` and
``recurrent_ppo.yml`` (one per algorithm, keyed by env id, in
rl-baselines3-zoo's format; the stiffness modes' entries are keyed
``<env id>:<action mode>``).

The modules ``agents.hyperparams.ppo`` and ``agents.hyperparams.sac`` expose
the same YAML as a ``hyperparams`` dict, which is what the zoo's
``--conf-file <module>`` imports, so that an installed flagenv needs no path::

    python -m rl_zoo3.train --algo ppo --env flagenv/Reach-v0 --gym-packages flagenv \\
        --conf-file agents.hyperparams.ppo --num-threads 1

The zoo looks an entry up by the env id alone, so the stiffness modes have a
conf module each, ``agents.hyperparams.<algo>_<mode>`` (``ppo_stiffness``,
``ppo_both``, ``recurrent_ppo_stiffness``, ``recurrent_ppo_both``), whose
``hyperparams`` maps each env id to its ``<env id>:<mode>`` entry
(``read_mode``)::

    python -m rl_zoo3.train --algo ppo_lstm --env flagenv/Reach-v0 --gym-packages flagenv \
        --conf-file agents.hyperparams.recurrent_ppo_stiffness --num-threads 1
"""
from pathlib import Path

HYPERPARAMS_DIR = Path(__file__).resolve().parent


def path(algo: str) -> Path:
    """The YAML file of ``algo`` ("ppo", "sac" or "recurrent_ppo")."""
    return HYPERPARAMS_DIR / f"{algo.lower()}.yml"


def read(algo: str) -> dict:
    """The raw YAML table of ``algo`` (strings unparsed, as the zoo reads it)."""
    import yaml

    with open(path(algo)) as fh:
        return yaml.safe_load(fh)


def read_mode(algo: str, mode: str) -> dict:
    """env id -> the raw entry ``<env id>:<mode>`` of ``algo``'s YAML (what a
    stiffness mode's zoo conf module exposes)."""
    suffix = f":{mode}"
    return {k[: -len(suffix)]: v for k, v in read(algo).items() if k.endswith(suffix)}
