"""The two env frames of the docs, rendered through the envs' rgb_array mode.

    python scripts/fig_env_frames.py      # writes docs/figures/env_frame.png, env_frame_flow.png

* ``env_frame.png``: ``flagenv/Shuttle-v0`` (surrogate), seed 0, driven
  bang-bang toward its current station; the frame is taken 10 steps after the
  pick-up, with the cargo on board and the hairs extended.
* ``env_frame_flow.png``: ``flagenv/Reach-v0`` with ``fidelity="bem"`` and
  ``render_flow=True``, seed 0, 2 bang-bang steps (the hairs are rising).

Both are deterministic (fixed seeds, no random actions).
"""
from __future__ import annotations

import argparse
import pathlib

import numpy as np

from _common import FIG_DIR


def bang_bang(env, obs):
    """Extend the hairs (swim +x) when the target lies ahead, retract otherwise
    (obs[0] is the signed distance to the target)."""
    space = env.action_space
    hi = space.n - 1 if hasattr(space, "n") else np.ones(space.shape, np.float32)
    lo = 0 if hasattr(space, "n") else -np.ones(space.shape, np.float32)
    return hi if obs[0] > 0 else lo


def save(frame, path):
    from PIL import Image

    Image.fromarray(np.asarray(frame, dtype=np.uint8)).save(path)
    print(f"wrote {path}")


def shuttle_frame(path, seed=0, after_pickup=10, max_steps=500):
    import gymnasium as gym

    env = gym.make("flagenv/Shuttle-v0", render_mode="rgb_array")
    obs, _ = env.reset(seed=seed)
    since = None
    for _ in range(max_steps):
        obs, _, term, trunc, info = env.step(bang_bang(env, obs))
        if since is None and info.get("carrying"):
            since = 0
        elif since is not None:
            since += 1
        if since == after_pickup or term or trunc:
            break
    save(env.render(), path)
    env.close()


def flow_frame(path, seed=0, steps=2):
    import gymnasium as gym

    env = gym.make("flagenv/Reach-v0", fidelity="bem", render_flow=True, render_mode="rgb_array")
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        obs, *_ = env.step(bang_bang(env, obs))
    save(env.render(), path)
    env.close()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(FIG_DIR), help="output folder (default docs/figures)")
    args = ap.parse_args()
    pathlib.Path(args.out).mkdir(parents=True, exist_ok=True)
    import flagenv  # noqa: F401  (registers the ids)

    shuttle_frame(f"{args.out}/env_frame.png")
    flow_frame(f"{args.out}/env_frame_flow.png")


if __name__ == "__main__":
    main()
