"""Registration of the 2-D steering ids (``register_2d()``, idempotent).

| id | task | actions |
|----|------|---------|
| flagenv/Navigate-v0 | NavigateEnv | MultiDiscrete([3, 3]) row levels |
| flagenv/NavigateContinuous-v0 | NavigateEnv | Box(-1, 1, (2,)) row heights |
| flagenv/Transit-v0 | TransitEnv (flow −0.01 λ/T, observed) | MultiDiscrete([3, 3]) |
| flagenv/TransitContinuous-v0 | TransitEnv (flow −0.01 λ/T, observed) | Box(-1, 1, (2,)) |

Fidelity and every other argument are keywords of ``gymnasium.make``
(``fidelity="bem"``, ``walls="free"``, ``flow_speed=...``)."""
from __future__ import annotations

import gymnasium as gym

# id -> (entry point, vector entry point, fixed kwargs, max_episode_steps)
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


def register_2d() -> None:
    """Register every 2-D id once (idempotent)."""
    for env_id, (entry, vec_entry, kwargs, max_steps) in SPECS_2D.items():
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point=entry, vector_entry_point=vec_entry, kwargs=dict(kwargs),
                     max_episode_steps=max_steps)


__all__ = ["register_2d", "ENV_IDS_2D", "SPECS_2D"]
