"""The 2-D tasks in action_mode="stiffness": the rows' rigidity at the fixed
height, on the channel stiffness model (flagenv/envs/stiff_model.py,
flagenv/fidelity/channel_stiffness.py).

Every velocity here is body frame (U along the body's axis, V toward the
upper row, Ω counter-clockwise) unless named ``*_lab``."""
from __future__ import annotations

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.integrate import solve_ivp

import flagenv  # noqa: F401
from flagenv.fidelity import channel_map as CM
from flagenv.fidelity.channel_stiffness import ENV_FM_LEVELS, RowHairState, load_default

IDS = ["flagenv/Navigate-v0", "flagenv/NavigateContinuous-v0", "flagenv/Transit-v0", "flagenv/TransitContinuous-v0"]
LN = [math.log(f) for f in ENV_FM_LEVELS]


def make(env_id="flagenv/Navigate-v0", **kw):
    return gym.make(env_id, action_mode="stiffness", **kw).unwrapped


@pytest.mark.parametrize("env_id", IDS)
def test_both_checkers_pass_with_no_warnings(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        env = make(env_id)
        check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)
    assert [str(x.message) for x in w] == []
    assert env.fidelity == "quasistatic"
    assert env.observation_space.shape == gym.make(env_id).observation_space.shape  # rigidities replace heights
    if "Continuous" in env_id:
        assert env.action_space.shape == (2,)
    else:
        assert list(env.action_space.nvec) == [5, 5]  # the 1-D stiffness mode's five levels per row
        assert np.allclose(np.exp(env.act.S_levels), ENV_FM_LEVELS, rtol=1e-12)


def _eta(y, theta):
    """η of the rows_eta map at the lab pose, from the map's own geometry (folded by hand)."""
    th = math.remainder(theta, 2 * math.pi)
    if math.cos(th) < 0:
        y, th = -y, (th - math.pi if th > 0 else th + math.pi)
    return y / float(CM.y_max(load_default().map.fixed, th)), th


@pytest.mark.parametrize("pose", [(2.0, 0.3, 0.7), (3.0, -0.2, 2.5), (2.5, 0.1, -1.2)])
@pytest.mark.parametrize("levels", [(0, 4), (3, 1)])
def test_a_step_is_the_channel_models_cycle_mean_rotated_to_the_lab(pose, levels):
    # one substep of one beat, the materials already at their commands: the step's (U, V, Ω, P) must be
    # ChannelStiffnessModel.cycle_mean at the start pose, and the pose must move by those body-frame
    # velocities rotated into the lab (integrated here by an ODE solver, not the env's arc)
    env = make(beats_per_step=1.0, solver_dt=1.0)
    env.reset(seed=0, options={"start_pose": pose})
    i, j = levels
    env.S_top, env.S_bot = LN[i], LN[j]
    obs, r, term, trunc, info = env.step(np.array([i, j]))
    eta, th_f = _eta(pose[1], pose[2])  # the folded pose: the same swimmer rotated by π
    assert abs(eta) < 1.0
    m = load_default().cycle_mean(ENV_FM_LEVELS[i], ENV_FM_LEVELS[j], eta, th_f)
    for k, ik in (("U", "U"), ("V", "V"), ("Omega", "Omega"), ("P", "power")):
        assert info[ik] == pytest.approx(m[k], rel=1e-10, abs=1e-14), k
    # RowHairState (quasi-static, the shipped hidden state) says the same
    _, _, c = RowHairState(load_default()).step(LN[0], LN[0], ENV_FM_LEVELS[i], ENV_FM_LEVELS[j], eta, th_f, 1.0)
    assert info["Omega"] == pytest.approx(c["Omega"], rel=1e-10)

    def rhs(t, s):
        return [m["U"] * math.cos(s[2]) - m["V"] * math.sin(s[2]), m["U"] * math.sin(s[2]) + m["V"] * math.cos(s[2]),
                m["Omega"]]

    sol = solve_ivp(rhs, (0.0, 1.0), list(pose), rtol=1e-12, atol=1e-14)
    x, y, th = sol.y[:, -1]
    assert not info["contacts"]
    assert (env.x, env.y) == pytest.approx((x, y), abs=1e-10)
    assert env.theta == pytest.approx(math.remainder(th, 2 * math.pi), abs=1e-12)
    # the frames differ here: the lab displacement is not the body-frame (U, V)
    assert abs((env.x - pose[0]) - m["U"]) > 1e-3 or abs((env.y - pose[1]) - m["V"]) > 1e-3


def test_the_mirror_swaps_the_rows_and_negates_V_and_Omega():
    # swap the rows' commands and map (y, θ) -> (−y, −θ): U and P are the same, V and Ω change sign
    for (i, j), (y, th) in (((0, 4), (0.3, 0.7)), ((1, 3), (-0.45, 2.2)), ((4, 2), (0.0, 0.0))):
        out = []
        for (a, b), (yy, tt) in (((i, j), (y, th)), ((j, i), (-y, -th))):
            env = make(beats_per_step=1.0)
            env.reset(seed=1, options={"start_pose": (3.0, yy, tt)})
            env.S_top, env.S_bot = LN[a], LN[b]
            out.append(env.step(np.array([a, b]))[4])
        p, q = out
        scale = 1e-12 + 1e-10 * max(abs(p["U"]), abs(p["Omega"]))
        assert abs(p["U"] - q["U"]) < scale and abs(p["power"] - q["power"]) < 1e-10 * p["power"]
        assert abs(p["V"] + q["V"]) < scale and abs(p["Omega"] + q["Omega"]) < scale
        if i != j and th == 0.0:
            assert abs(p["Omega"]) > 1e-3  # unequal rows turn it


def test_the_materials_lag_their_commands_and_the_observation_carries_them():
    env = make(stiffness_time=1.5)
    obs, info = env.reset(seed=3)
    span = LN[-1] - LN[0]
    assert list(obs[8:12]) == [0.0, 0.0, 0.0, 0.0] and info["Fm"] == pytest.approx((0.01, 0.01))
    obs, r, term, trunc, info = env.step(np.array([4, 2]))
    T = env.step_beats
    S = [LN[4] + (LN[0] - LN[4]) * math.exp(-T / 1.5), LN[2] + (LN[0] - LN[2]) * math.exp(-T / 1.5)]
    assert obs[8:12] == pytest.approx([(S[0] - LN[0]) / span, (S[1] - LN[0]) / span, 1.0, 0.5], abs=1e-6)
    assert info["Fm"] == pytest.approx(tuple(math.exp(s) for s in S), rel=1e-12)
    assert info["Fm_cmd"] == pytest.approx((10.0, ENV_FM_LEVELS[2]), rel=1e-12)
    # the hidden hair state is reported, not observed: quasi-static, at the last substep's mean material
    assert info["hidden"]["mode"] == "quasi_static"
    assert LN[0] < info["hidden"]["phi_top"] < S[0]
    # the switching cost: Σ_rows |Δ ln Fm_cmd| / ln(Fm_max / Fm_min), weighted by w_switch
    assert info["reward_switch"] == pytest.approx(-env.w_switch * (LN[4] - LN[0] + LN[2] - LN[0]) / span, rel=1e-12)
    info = env.step(np.array([4, 2]))[4]
    assert info["reward_switch"] == 0.0


def test_the_compiled_step_is_the_python_reference():
    fast, slow = make("flagenv/TransitContinuous-v0"), make("flagenv/TransitContinuous-v0")
    assert fast._stiff_kernel is not None
    slow._stiff_kernel = None
    rng = np.random.default_rng(7)
    for ep in range(3):
        fast.reset(seed=ep)
        slow.reset(seed=ep)
        for _ in range(60):
            a = rng.uniform(-1, 1, 2).astype(np.float32)
            o1, r1, t1, _, i1 = fast.step(a)
            o2, r2, t2, _, i2 = slow.step(a)
            assert np.abs(o1 - o2).max() <= 1e-5 and r1 == pytest.approx(r2, abs=1e-10)
            assert (fast.x, fast.y, fast.theta, fast.S_top) == pytest.approx((slow.x, slow.y, slow.theta,
                                                                              slow.S_top), abs=1e-11)
            assert i1["hidden"]["phi_top"] == pytest.approx(i2["hidden"]["phi_top"], abs=1e-12)
            assert len(i1["contacts"]) == len(i2["contacts"]) and t1 == t2
            if t1:
                break


def test_determinism_reset_and_pickling():
    a, b = make(), make()
    acts = [np.array([i % 5, (3 * i) % 5]) for i in range(40)]
    runs = []
    for env in (a, b, a):  # a third run on a used env: reset restores everything
        obs, _ = env.reset(seed=11)
        rec = [obs]
        for act in acts:
            o, r, t, tr, info = env.step(act)
            rec += [o, np.array([r])]
        runs.append(np.concatenate(rec))
    assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[0], runs[2])
    c = pickle.loads(pickle.dumps(a))
    assert c.action_mode == "stiffness" and np.array_equal(c.reset(seed=11)[0], a.reset(seed=11)[0])


def test_bad_modes_and_fidelities_are_refused_in_one_line():
    for kw, match in ((dict(action_mode="both"), "H = 1/8"),
                      (dict(action_mode="stiffness", fidelity="surrogate"), "rigid hairs"),
                      (dict(action_mode="stiffness", fidelity="transient"), "not one of"),
                      (dict(fidelity="quasistatic"), "stiffness mode"),
                      (dict(action_mode="stiffness", H_max=0.1), "one hair height"),
                      (dict(action_mode="stiffness", Fm_range=(0.001, 10.0)), "Fm range"),
                      (dict(action_mode="stiffness", Fm_range=(1.0, 0.1)), "Fm_min < Fm_max"),
                      (dict(action_mode="stiffness", n_stiffness_levels=1), "n_stiffness_levels"),
                      (dict(Fm_range=(0.1, 1.0)), "action_mode='stiffness'"),
                      (dict(action_mode="rigidity"), "not one of")):
        with pytest.raises(ValueError, match=match) as e:
            gym.make("flagenv/Navigate-v0", **kw)
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="vectorization_mode='sync'"):
        gym.make_vec("flagenv/Navigate-v0", num_envs=2, vectorization_mode="vector_entry_point",
                     action_mode="stiffness")
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not in"):
        env.step(np.array([5, 0]))


def test_a_narrower_range_and_fewer_levels():
    env = make(Fm_range=(0.1, 1.0), n_stiffness_levels=3)
    assert list(env.action_space.nvec) == [3, 3]
    assert np.exp(env.act.S_levels) == pytest.approx([0.1, math.sqrt(0.1), 1.0], rel=1e-12)
    env.reset(seed=0)
    assert env.step(np.array([2, 0]))[4]["Fm_cmd"] == pytest.approx((1.0, 0.1), rel=1e-12)


def test_the_renderer_labels_the_rows_by_their_rigidity():
    env = gym.make("flagenv/Navigate-v0", action_mode="stiffness", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.array([4, 0]))
    frame = env.render()
    assert frame.ndim == 3 and frame.dtype == np.uint8
    up, lo = env.unwrapped._renderer.legend_labels()
    S = env.unwrapped.S_top
    assert f"Fm = {math.exp(S):.3g}" in up and "Fm = 0.01," in lo
    env.close()
