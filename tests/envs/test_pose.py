"""The 2-D scene (flagenv/envs/pose.py): registration, the checkers on every
id, pose integration against the closed-form circle, hard wall contact,
the velocity model's symmetries, and bad input."""
import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

from flagenv.envs.navigate import NavigateEnv
from flagenv.envs.register_2d import ENV_IDS_2D, register_2d
from flagenv.envs.steer_model import SurrogateModel, fold
from flagenv.envs.transit import TransitEnv

register_2d()


def test_register_2d_is_idempotent():
    register_2d()
    register_2d()
    for env_id in ENV_IDS_2D:
        assert env_id in gym.registry
    assert set(ENV_IDS_2D) == {"flagenv/Navigate-v0", "flagenv/NavigateContinuous-v0", "flagenv/Transit-v0",
                               "flagenv/TransitContinuous-v0"}


def _no_warnings(fn):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        fn()
    msgs = [str(x.message) for x in w]
    assert not msgs, msgs


def _check_both(env_id, **kw):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make(env_id, **kw)
    _no_warnings(lambda: gym_check(env.unwrapped, skip_render_check=True))
    env.close()
    env = gym.make(env_id, **kw)
    _no_warnings(lambda: sb3_check(env, warn=True))
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS_2D)
@pytest.mark.parametrize("walls", ["map", "free"])
def test_checkers_surrogate(env_id, walls):
    _check_both(env_id, fidelity="surrogate", walls=walls)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENV_IDS_2D)
def test_checkers_bem(env_id):
    _check_both(env_id, fidelity="bem", bem_dy=0.25, bem_dtheta=0.25, bem_dH=0.125 / 2)


def test_observation_scaled_and_in_space():
    env = gym.make("flagenv/Navigate-v0")
    obs, _ = env.reset(seed=3)
    assert obs.shape == (13,) and env.observation_space.contains(obs)
    rng = np.random.default_rng(0)
    big = 0.0
    for _ in range(300):
        obs, r, term, trunc, info = env.step(rng.integers(0, 3, 2))
        assert env.observation_space.contains(obs)
        big = max(big, float(np.abs(obs).max()))
        if term or trunc:
            env.reset()
    assert big < 10.0  # O(1) observations: nothing far beyond the channel's diagonal in body lengths


# -- pose integration -------------------------------------------------------------------------------------------


def test_constant_rows_trace_the_closed_form_circle():
    """Constant (U, V, Ω) in free space: the centre moves on a circle of
    radius |(U, V)|/|Ω| about a fixed centre, at the closed-form position."""
    env = NavigateEnv(walls="free", channel_length=40.0, channel_width=20.0, beats_per_step=1.0, solver_dt=0.25,
                      target=(30.0, 5.0))
    x0, y0, th0 = 20.0, 0.0, 0.3
    env.reset(seed=0, options={"start_pose": (x0, y0, th0)})
    env.H_top = env.cmd_top = env.H_max  # rows already at their commands: constant velocities
    env.H_bot = env.cmd_bot = 0.0
    U, V, Om, _, _ = env.model.velocity(env.H_max, 0.0, 0.0, 0.0)
    assert abs(Om) > 0.02 and U > 0.005  # the upper row alone turns it (issue 13: -0.0337 rad/T)
    n = 60
    for _ in range(n):
        _, _, _, _, info = env.step(np.array([2, 0]))
        assert not info["contacts"]
    t = n * 1.0
    a = Om * t
    bx = (U * math.sin(a) - V * (1 - math.cos(a))) / Om
    by = (U * (1 - math.cos(a)) + V * math.sin(a)) / Om
    x = x0 + math.cos(th0) * bx - math.sin(th0) * by
    y = y0 + math.sin(th0) * bx + math.cos(th0) * by
    assert env.x == pytest.approx(x, abs=1e-10) and env.y == pytest.approx(y, abs=1e-10)
    assert env.theta == pytest.approx(math.remainder(th0 + a, 2 * math.pi), abs=1e-12)
    # the circle: centre at p0 + (R_body rotated), radius |(U, V)| / |Ω|
    cx = x0 + (-math.sin(th0) * U - math.cos(th0) * V) / Om
    cy = y0 + (math.cos(th0) * U - math.sin(th0) * V) / Om
    assert math.hypot(env.x - cx, env.y - cy) == pytest.approx(math.hypot(U, V) / abs(Om), rel=1e-10)
    assert abs(V) < 1e-12  # free space: V = 0, so the radius is U / Ω
    # an independent fine Euler integration agrees
    px, py, pth = x0, y0, th0
    h = 1e-3
    for _ in range(int(t / h)):
        px += (U * math.cos(pth) - V * math.sin(pth)) * h
        py += (U * math.sin(pth) + V * math.cos(pth)) * h
        pth += Om * h
    assert math.hypot(px - env.x, py - env.y) < 1e-3 * abs(U) * t


def test_hair_lag_is_the_first_order_law():
    env = NavigateEnv(walls="free", beats_per_step=1.0, solver_dt=0.25, switch_time=2.0)
    env.reset(seed=1)
    env.step(np.array([2, 1]))
    Hm = env.H_max
    assert env.H_top == pytest.approx(Hm * (1 - math.exp(-1.0 / 2.0)), rel=1e-12)
    assert env.H_bot == pytest.approx(0.5 * Hm * (1 - math.exp(-1.0 / 2.0)), rel=1e-12)
    rate = NavigateEnv(walls="free", beats_per_step=1.0, solver_dt=0.25, switch_time=2.0, switch_model="rate")
    rate.reset(seed=1)
    rate.step(np.array([2, 0]))
    assert rate.H_top == pytest.approx(Hm * 1.0 / 2.0, rel=1e-12)


# -- walls ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("walls", ["map", "free"])
def test_walls_are_never_crossed(walls):
    env = NavigateEnv(walls=walls, channel_length=4.0, w_wall=0.1)
    rng = np.random.default_rng(5)
    env.reset(seed=5)
    n_contacts = 0
    for k in range(1500):
        _, r, term, trunc, info = env.step(rng.integers(0, 3, 2))
        ex, ey = env.extents(env.theta)
        assert abs(env.y) <= 0.5 * env.W - ey + 1e-12
        assert ex - 1e-12 <= env.x <= env.length - ex + 1e-12
        assert info["wall_contact"] == bool(info["contacts"])
        n_contacts += len(info["contacts"])
        if info["contacts"]:
            assert info["reward_wall"] == -0.1
            assert {c["wall"] for c in info["contacts"]} <= {"top", "bottom", "left", "right"}
        if term or k % 300 == 299:
            env.reset()
    assert n_contacts > 0  # the random walk does hit the walls


def test_contact_slides_along_the_wall():
    """Heading at 45° into the top wall with both rows tall (swims along
    +x body): it reaches the wall, stays on the contact line and keeps
    moving along x."""
    env = NavigateEnv(walls="free", beats_per_step=2.0, target=(5.0, 0.0))
    ey = env.extents(math.pi / 4)[1]
    y_start = 0.5 * env.W - ey - 0.01
    env.reset(seed=0, options={"start_pose": (2.0, y_start, math.pi / 4)})
    env.H_top = env.H_bot = env.cmd_top = env.cmd_bot = env.H_max
    xs, hit = [], False
    for _ in range(10):
        _, _, _, _, info = env.step(np.array([2, 2]))
        xs.append(env.x)
        if info["contacts"]:
            hit = True
            c = info["contacts"][-1]
            assert c["wall"] == "top" and c["y"] == pytest.approx(0.5 * env.W - env.extents(c["theta"])[1])
    assert hit and xs[-1] > xs[0] + 0.1
    assert env.y == pytest.approx(0.5 * env.W - env.extents(env.theta)[1], abs=1e-12)


# -- the velocity model ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("walls", ["map", "free"])
def test_model_mirror_and_half_turn(walls):
    """Reflecting y swaps the rows and negates (y, θ): U, P even, V, Ω odd;
    turning the swimmer by π about the axis maps (y, θ) to (−y, θ − π)
    with the same body-frame velocities."""
    m = SurrogateModel(walls=walls)
    rng = np.random.default_rng(2)
    for _ in range(50):
        ht, hb = rng.uniform(0, 0.125, 2)
        th = rng.uniform(-math.pi, math.pi)
        y = rng.uniform(-0.3, 0.3)
        a = m.velocity(ht, hb, y, th)
        b = m.velocity(hb, ht, -y, -th)
        c = m.velocity(ht, hb, -y, th - math.pi)
        assert b[0] == pytest.approx(a[0], rel=1e-9, abs=1e-15) and b[3] == pytest.approx(a[3], rel=1e-9)
        assert b[1] == pytest.approx(-a[1], rel=1e-9, abs=1e-14) and b[2] == pytest.approx(-a[2], rel=1e-9, abs=1e-14)
        assert c[:4] == pytest.approx(a[:4], rel=1e-9, abs=1e-14)
    yb = rng.uniform(-0.3, 0.3, 40)
    tb = rng.uniform(-math.pi, math.pi, 40)
    hts, hbs = rng.uniform(0, 0.125, 40), rng.uniform(0, 0.125, 40)
    batch = m.velocity_batch(hts, hbs, yb, tb)
    for i in range(40):
        one = m.velocity(hts[i], hbs[i], yb[i], tb[i])
        assert [float(batch[k][i]) for k in range(4)] == pytest.approx(one[:4], rel=1e-12, abs=1e-15)


def test_fold_points_forwards():
    y, th = fold(np.array([0.2, 0.2]), np.array([3.0, -3.0]))
    assert np.all(np.cos(th) >= 0) and np.allclose(y, -0.2)
    np.testing.assert_allclose(th, [3.0 - math.pi, -3.0 + math.pi])


# -- bad input -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kw, match", [
    ({"channel_width": 1.0, "walls": "free"}, "channel_width=1.0 is too narrow"),
    ({"start_pose": (2.0, 0.95, 0.0)}, "start_pose=.*crosses a side wall"),
    ({"start_pose": (2.0, 0.15, math.pi / 2), "channel_width": 1.2, "walls": "free"}, "crosses a side wall"),
    ({"start_pose": (0.1, 0.0, 0.0)}, "start_pose=.*crosses an end"),
    ({"target": (3.0, 0.9)}, "target=.*outside the channel"),
    ({"target": (9.0, 0.0)}, "target=.*outside the channel"),
    ({"flow_speed": 0.2}, "flow_speed=0.2 .*too fast"),
    ({"channel_width": 3.0}, "channel_width=3.0: the channel map was built for W=2"),
    ({"fidelity": "rft"}, "fidelity='rft'"),
    ({"H_max": 0.2}, "H_max=0.2"),
])
def test_bad_input_is_a_one_line_value_error(kw, match):
    with pytest.raises(ValueError, match=match) as e:
        NavigateEnv(**kw)
    assert "\n" not in str(e.value)


def test_bad_reset_options_and_actions():
    env = NavigateEnv()
    with pytest.raises(ValueError, match="options\\['target'\\]"):
        env.reset(options={"target": (3.0, 5.0)})
    with pytest.raises(ValueError, match="options\\['start_pose'\\]"):
        env.reset(options={"start_pose": (3.0, -0.99, 0.0)})
    env.reset(seed=0)
    for bad in (np.array([3, 0]), np.array([0.5, 0.5]), np.array([1])):
        with pytest.raises(ValueError, match="not in MultiDiscrete"):
            env.step(bad)
    cont = NavigateEnv(action_type="continuous")
    cont.reset(seed=0)
    with pytest.raises(ValueError, match="\\[-1, 1\\]"):
        cont.step(np.array([1.5, 0.0], np.float32))


def test_flow_faster_than_the_swimmer_on_the_axis_only_warns():
    m = SurrogateModel()
    U = m.U_max()
    with pytest.warns(UserWarning, match="headway is possible only near the walls"):
        TransitEnv(flow_speed=-1.1 * U)
    with pytest.raises(ValueError, match="no headway anywhere"):
        TransitEnv(flow_speed=-4.0 * U)


def test_pickle_round_trip():
    env = gym.make("flagenv/NavigateContinuous-v0", flow_speed=0.01, observe_flow=True)
    env2 = pickle.loads(pickle.dumps(env))
    o1, _ = env.reset(seed=4)
    o2, _ = env2.reset(seed=4)
    np.testing.assert_array_equal(o1, o2)
    a = np.array([0.3, -0.7], np.float32)
    np.testing.assert_array_equal(env.step(a)[0], env2.step(a)[0])


@pytest.mark.parametrize("kw", [{}, {"walls": "free", "flow_speed": 0.01, "flow_alignment": 0.5},
                                {"switch_model": "rate", "beats_per_step": 1.5, "channel_length": 3.0}])
def test_compiled_step_is_the_python_step(kw):
    """The surrogate's compiled hot path (kernels_2d.advance_one) against
    the same arithmetic in Python (_advance_py), contacts included."""
    fast = NavigateEnv(**kw)
    slow = NavigateEnv(**kw)
    slow._kernel = None
    rng = np.random.default_rng(7)
    fast.reset(seed=7)
    slow.reset(seed=7)
    n_contacts = 0
    for _ in range(300):
        a = rng.integers(0, 3, 2)
        o1, r1, t1, _, i1 = fast.step(a)
        o2, r2, t2, _, i2 = slow.step(a)
        np.testing.assert_allclose(o1, o2, rtol=1e-6, atol=1e-9)
        assert r1 == pytest.approx(r2, rel=1e-9, abs=1e-12) and t1 == t2
        assert [c["wall"] for c in i1["contacts"]] == [c["wall"] for c in i2["contacts"]]
        n_contacts += len(i1["contacts"])
        if t1:
            fast.reset(seed=8)
            slow.reset(seed=8)
    assert fast._kernel is not None
    if "channel_length" in kw:
        assert n_contacts > 0
