import math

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
# effect), and a step-response table with tau = 3 beats softening, 1 beat
# stiffening.  It exercises the code paths until the FSI-built data ship.

SYN_TAU = {"softening": 3.0, "stiffening": 1.0}


def write_synthetic_flex_data(folder):
    import json
    from pathlib import Path

    from flagenv.fidelity.stiffness_map import StiffnessMap
    from flagenv.fidelity.surrogate import load_default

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
    from flagenv.fidelity.transient import predict_U_beat

    rows = []
    for a, b in ((0.01, 10.0), (10.0, 0.01), (0.1, 1.0), (1.0, 0.1)):
        d = "softening" if b > a else "stiffening"
        tau = SYN_TAU[d]
        U_beat = predict_U_beat(table, 0.125, math.log(a), math.log(b), tau, 20).tolist()  # the model's own answer
        rows.append({"kind": "Fm", "H_a": 0.125, "H_b": 0.125, "Fm_a": a, "Fm_b": b, "direction": d,
                     "U_a": table.cycle(H=0.125, Fm=a)["U"], "U_b": table.cycle(H=0.125, Fm=b)["U"], "U_beat": U_beat,
                     "beats_to_90": tau * math.log(10.0), "rate": math.exp(-1.0 / tau), "tau_beats": tau})
    sw = {k: rigid.fixed[k] for k in ("A", "L", "Nm", "mode")}
    sr = {"format": "flagenv-step-response/1", "provenance": {"source": "synthetic (tests only)"},
          "swimmer": sw, "steps_per_cycle": rigid.phases, "rows": rows}
    (folder / "step_response.json").write_text(json.dumps(sr))
    return {"stiffness_map": str(folder / "stiffness_map.json"), "step_response": str(folder / "step_response.json")}


@pytest.fixture(scope="session")
def flex_data(tmp_path_factory):
    """kwargs pointing the envs at the synthetic stiffness data."""
    return write_synthetic_flex_data(tmp_path_factory.mktemp("flex"))
