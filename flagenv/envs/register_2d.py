"""Registration of the 2-D steering ids (``register_2d()``, idempotent).

| id | task | actions |
|----|------|---------|
| flagenv/Navigate-v0 | NavigateEnv | MultiDiscrete([3, 3]) row levels |
| flagenv/NavigateContinuous-v0 | NavigateEnv | Box(-1, 1, (2,)) row heights |
| flagenv/Transit-v0 | TransitEnv (flow −0.01 λ/T, observed) | MultiDiscrete([3, 3]) |
| flagenv/TransitContinuous-v0 | TransitEnv (flow −0.01 λ/T, observed) | Box(-1, 1, (2,)) |

Fidelity and every other argument are keywords of ``gymnasium.make``
(``fidelity="bem"``, ``walls="free"``, ``flow_speed=...``).  ``import flagenv``
registers them with the 1-D ids (``registration.register_envs``); this
module keeps the name the tests and docs use."""
from __future__ import annotations

from .registration import ENV_IDS_2D, SPECS_2D, register_2d

__all__ = ["register_2d", "ENV_IDS_2D", "SPECS_2D"]
