"""The physics-model interface (flagenv/envs/models.py): every fidelity the envs
step on implements it, and the hot paths are the same arithmetic as it."""
import math

import gymnasium as gym
import numpy as np
import pytest

import flagenv  # noqa: F401
from flagenv.envs.backends import phase_key
from flagenv.envs.kernels_2d import advance_one
from flagenv.envs.models import AxisModel, SwimmerModel, pose_model


@pytest.mark.parametrize("kw", [{}, {"action_mode": "stiffness"}, {"action_mode": "both", "fidelity": "quasistatic"}])
def test_1d_models_implement_the_interface_and_axis_fns_is_substep(kw):
    env = gym.make("flagenv/Reach-v0", **kw).unwrapped
    env.reset(seed=0)
    m = env.model
    assert isinstance(m, AxisModel) and isinstance(m, SwimmerModel) and m.rows == 1
    keys = [phase_key(0.25 * j, 0.25) for j in range(4)]
    lnFm = -1.0 if m.flexible else None
    h0 = m.get_hidden()
    fast = []
    for fn in m.axis_fns(keys, 0.25):
        fast.append(fn(0.1, lnFm))
    m.set_hidden(h0)  # the same hidden state again: substep must retrace the fast path
    slow = [m.substep(0.1, lnFm, (0.0, 0.0), k, 0.25) for k in keys]
    assert [(U, P) for U, V, Om, P in slow] == fast
    assert all(V == 0.0 and Om == 0.0 for _, V, Om, _ in slow)  # tied rows on the axis: no side motion, no turn
    if m.flexible:
        assert m.get_hidden() != h0  # the hairs relaxed toward the commanded material
    else:
        assert m.get_hidden() is None and m.hidden() == {}
        with pytest.raises(ValueError, match="no hidden state"):
            m.set_hidden(1.0)


def test_2d_surrogate_substep_matches_the_kernel_step():
    env = gym.make("flagenv/Navigate-v0", start_pose=(3.0, 0.3, 0.4)).unwrapped
    env.reset(seed=1)
    m = env.model
    assert isinstance(m, SwimmerModel) and m.rows == 2 and not m.flexible
    U, V, Om, P = m.substep((0.125, 0.0), None, (0.3, 0.4), phase_key(0.0, 1.0), 1.0)
    assert abs(Om) > 1e-3 and abs(V) > 0  # unequal rows near a wall: it turns and slides
    # one substep of the compiled path with the rows held (commands = rows) is one substep of the model
    margs, prm, rec = env._kernel
    prm = prm.copy()
    prm[0] = 1  # one substep
    x, y, th, ht, hb, Uk, Vk, Omk, E = advance_one(3.0, 0.3, 0.4, 0.125, 0.0, 0.125, 0.0, *margs, prm, rec[:1])
    assert (Uk, Vk, Omk) == pytest.approx((U, V, Om), rel=1e-12, abs=1e-15)
    assert E == pytest.approx(P * prm[1], rel=1e-12)


def test_2d_bem_model_has_the_interface():
    m = pose_model("height", "bem", walls="map", channel_width=2.0, map_path=None, free_path=None, bem_dH=0.125 / 8,
                   bem_dy=0.05, bem_dtheta=0.05)
    assert isinstance(m, SwimmerModel) and m.fidelity == "bem" and m.get_hidden() is None


def test_equal_rows_on_the_axis_of_the_2d_model_do_not_turn():
    # the up-down symmetry of equal rows on the axis in free space: V = Ω = 0 (to the table's round-off), U of the
    # 1-D sign pattern (smooth swims backward, tall hairs forward)
    two = pose_model("height", "surrogate", walls="free", channel_width=2.0, map_path=None, free_path=None,
                     bem_dH=0.1, bem_dy=0.1, bem_dtheta=0.1)
    Us = []
    for H in (0.0, 0.0625, 0.125):
        U, V, Om, _ = two.substep((H, H), None, (0.0, 0.0), phase_key(0.0, 1.0), 1.0)
        assert abs(V) < 1e-12 * abs(U) + 1e-15 and abs(Om) < 1e-12 * abs(U) + 1e-15
        Us.append(U)
    assert Us[0] < 0 < Us[2]


def test_pose_model_names_what_is_missing():
    with pytest.raises(ValueError, match="holds H = 1/8 only"):
        pose_model("both", "quasistatic")
    with pytest.raises(ValueError, match="rigid hairs"):
        pose_model("stiffness", "surrogate")
    with pytest.raises(ValueError, match="fidelity='fsi'"):
        pose_model("height", "fsi")
    m = pose_model("stiffness", "quasistatic", walls="map", channel_width=2.0, map_path=None, free_path=None,
                   bem_dH=0.1, bem_dy=0.1, bem_dtheta=0.1)
    assert isinstance(m, SwimmerModel) and m.rows == 2 and m.flexible and m.H_range == (0.125, 0.125)
    # substep is velocity_ln at the rows' ln Fm; the hairs settle on it at once (quasi-static)
    S = (math.log(0.05), math.log(3.0))
    assert m.substep((0.125, 0.125), S, (0.2, 0.4), (0.0, 1.0), 1.0) == m.velocity_ln(*S, 0.2, 0.4)[:4]
    assert m.get_hidden() == S
    m.set_hidden((0.0, 0.0))
    assert m.hidden() == {"mode": "quasi_static", "phi_top": 0.0, "phi_bottom": 0.0}


def test_the_1d_env_steps_through_its_model():
    # replacing the model's hot path changes the step: the env's physics comes from the interface only
    env = gym.make("flagenv/Reach-v0").unwrapped
    env.reset(seed=3)
    env._fns = None

    def fns(keys, dt):
        return [lambda H, lnFm=None: (0.01, 1.0) for _ in keys]

    env.model.axis_fns = fns
    x0 = env.x
    _, _, _, _, info = env.step(0)
    assert info["U"] == pytest.approx(0.01, abs=1e-15) and info["power"] == pytest.approx(1.0, abs=1e-15)
    assert env.x == pytest.approx(min(x0 + 0.01, env.x_hi), abs=1e-12)
    assert math.isfinite(info["energy"])
    assert np.isfinite(env._obs()).all()
