"""Registration of the flagenv ids with Gymnasium (called on ``import flagenv``).

The stiffness modes are keyword arguments of these ids (``action_mode=
"stiffness"`` or ``"both"``), not ids of their own: the action space follows
from ``action_mode`` and the id's ``action_type``."""
from __future__ import annotations

import gymnasium as gym

# id -> (entry point, vector entry point, fixed kwargs, max_episode_steps)
_SPECS = {
    "flagenv/Reach-v0": ("flagenv.envs.reach:ReachEnv", "flagenv.envs.vector:make_reach_vector",
                         {"action_type": "discrete"}, 300),
    "flagenv/ReachContinuous-v0": ("flagenv.envs.reach:ReachEnv", "flagenv.envs.vector:make_reach_vector",
                                   {"action_type": "continuous"}, 300),
    "flagenv/Shuttle-v0": ("flagenv.envs.shuttle:ShuttleEnv", "flagenv.envs.vector:make_shuttle_vector",
                           {"action_type": "discrete"}, 1000),
    "flagenv/ShuttleContinuous-v0": ("flagenv.envs.shuttle:ShuttleEnv", "flagenv.envs.vector:make_shuttle_vector",
                                     {"action_type": "continuous"}, 1000),
}
ENV_IDS = tuple(_SPECS)  # the 1-D tasks

# the 2-D steering tasks (issue 13; docs/steering.md)
SPECS_2D = {
    "flagenv/Navigate-v0": ("flagenv.envs.navigate:NavigateEnv", "flagenv.envs.vector_2d:make_navigate_vector",
                            {"action_type": "discrete"}, 400),
    "flagenv/NavigateContinuous-v0": ("flagenv.envs.navigate:NavigateEnv",
                                      "flagenv.envs.vector_2d:make_navigate_vector",
                                      {"action_type": "continuous"}, 400),
    "flagenv/Transit-v0": ("flagenv.envs.transit:TransitEnv", "flagenv.envs.vector_2d:make_transit_vector",
                           {"action_type": "discrete", "observe_flow": True}, 500),
    "flagenv/TransitContinuous-v0": ("flagenv.envs.transit:TransitEnv", "flagenv.envs.vector_2d:make_transit_vector",
                                     {"action_type": "continuous", "observe_flow": True}, 500),
}
ENV_IDS_2D = tuple(SPECS_2D)


def _register(specs: dict) -> None:
    for env_id, (entry, vec_entry, kwargs, max_steps) in specs.items():
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point=entry, vector_entry_point=vec_entry, kwargs=dict(kwargs),
                     max_episode_steps=max_steps)


def register_2d() -> None:
    """Register the 2-D ids once (idempotent)."""
    _register(SPECS_2D)


def register_envs() -> None:
    """Register every id, 1-D and 2-D, once (idempotent)."""
    _register(_SPECS)
    register_2d()
