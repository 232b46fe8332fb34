import gymnasium as gym
import numpy as np
import pytest

import flagenv  # noqa: F401  (registers the ids)
from flagenv.envs import ENV_IDS


def rollout(env, actions, seed):
    """Observations, rewards and infos of ``env`` under a fixed action list."""
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards, infos = [], []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(obs)
        rewards.append(r)
        infos.append(info)
        if term or trunc:
            break
    return out, rewards, infos


@pytest.fixture(params=ENV_IDS)
def env_id(request):
    return request.param


def sample_actions(space, n, seed):
    space.seed(seed)
    return [space.sample() for _ in range(n)]


__all__ = ["rollout", "sample_actions", "gym", "np"]


# -- synthetic (H, Fm) data for the stiffness modes ---------------------------
# TEST DATA ONLY, not physics: a stiffness map made from the shipped rigid table,
# U_t(H, Fm) = U_t(0) + (U_t(H) - U_t(0)) / (1 + Fm) (floppy hairs lose the hairs'
# effect), and a transient model with tau = 3 beats softening, 1 beat stiffening
# and a constant rate term k (SYN_K).  It exercises the code paths with numbers
# the tests can predict in closed form.

SYN_TAU = {"softening": 3.0, "stiffening": 1.0}
SYN_K = {"softening": 2e-3, "stiffening": -1e-3}  # [λ]


def write_synthetic_flex_data(folder):
    from pathlib import Path

    from flagenv.fidelity.stiffness_map import StiffnessMap
    from flagenv.fidelity.surrogate import load_default
    from flagenv.fidelity.transient import TransientParams

    folder = Path(folder)
    rigid = load_default()
    H = rigid.axes["H"][::4]  # 0 .. 0.25 every 0.01
    Fm = np.geomspace(1e-3, 100.0, 11)
    U = rigid.data["U_t"][::4]
    P = rigid.data["power_t"][::4]
    fac = 1.0 / (1.0 + Fm)[None, :, None]
    data = {"U_t": U[0][None, None, :] + (U[:, None, :] - U[0][None, None, :]) * fac,
            "power_t": P[0][None, None, :] + (P[:, None, :] - P[0][None, None, :]) * fac}
    table = StiffnessMap({"H": H, "Fm": Fm}, {**rigid.fixed, "fsi": {}}, rigid.phases, data,
                         {"source_fidelity": "synthetic (tests only)", "build_command": "tests/envs/conftest.py"})
    table.save(folder / "stiffness_map.json")
    nodes = np.log([0.01, 10.0])
    sw = {k: rigid.fixed[k] for k in ("A", "L", "Nm", "mode")}
    TransientParams(nodes, {d: np.full(2, SYN_TAU[d]) for d in SYN_TAU}, {d: np.full(2, SYN_K[d]) for d in SYN_K},
                    provenance={"source": "synthetic (tests only)", "swimmer": sw}).save(folder / "transient_model.json")
    return {"stiffness_map": str(folder / "stiffness_map.json"), "transient_model": str(folder / "transient_model.json")}


@pytest.fixture(scope="session")
def flex_data(tmp_path_factory):
    """kwargs pointing the envs at the synthetic stiffness data."""
    return write_synthetic_flex_data(tmp_path_factory.mktemp("flex"))
