"""The 2-D stiffness mode at fidelity "fsi": ``FlexibleFSI`` in the channel
in the loop (flagenv/envs/fsi_pose_model.py).

Every velocity here is body frame (U along the body's axis, V toward the
upper row [λ/T], Ω counter-clockwise [rad/T]).  The fast tests run a coarse
swimmer (16 elements per λ, 3 per hair, Nm = 8, 16 FSI steps per beat)
through the env's ``fsi_options``; the env's own swimmer is timed by
``scripts/bench_env_2d.py``-style runs in the docs, not here."""
from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import flagenv  # noqa: F401
from flagenv.envs.core import EnvSolverError
from flagenv.physics import FlexibleFSI, channel
from flagenv.physics.errors import ConvergenceError

COARSE = dict(n_per_wavelength=16, n_per_hair=3, Nm=8, steps_per_cycle=16)
POSE = (2.0, 0.3, 0.5)  # (x [λ], y [λ], θ [rad]): off the axis and turned, so body and lab frames differ


@pytest.fixture
def direct_fsi(monkeypatch):
    """The exact Schur complement (no proxy table per pose: fast set-up)."""
    monkeypatch.setattr(channel, "FLEXIBLE_METHOD", "direct")


def make(env_id="flagenv/Navigate-v0", **fsi):
    return gym.make(env_id, action_mode="stiffness", fidelity="fsi", fsi_options={**COARSE, **fsi}).unwrapped


def test_both_checkers_pass_with_no_warnings(direct_fsi):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        env = make(pose_bucket=(1.0, math.pi))  # the settled gaits: y bucket 0, θ in {−π, 0, π}
        check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)
    assert [str(x.message) for x in w] == []


def _lag_mean(S0, cmd, tau, a, b):
    """The material's mean ln Fm over [a, b] [T] of the lag dS/dt = (cmd − S)/τ from S0 at 0."""
    return cmd + (S0 - cmd) * tau * (math.exp(-a / tau) - math.exp(-b / tau)) / (b - a)  # ∫ over [a, b], / (b − a)


def test_one_step_is_flexible_fsi_by_hand_at_the_pose(direct_fsi):
    """A control step (2 beats, two substeps of a beat) against FlexibleFSI
    built by hand at the pose (θ = 0.5: the body frame is not the lab's),
    settled at the reset's rows (both stiffest) and driven by the
    material's lag toward the commanded rows (its mean over each substep
    integrated here in closed form from the step's start)."""
    env = make(pose_bucket=None)
    env.reset(seed=1, options={"start_pose": POSE})
    action = env.action_space.sample()
    while True:  # rows commanded apart (a turning step)
        S_cmd = env.act.decode(action)[1]
        if S_cmd[0] != S_cmd[1]:
            break
        action = env.action_space.sample()
    S0 = env.S_top
    _, _, _, _, info = env.step(action)

    p = env.model.params_at(POSE[1], POSE[2])
    assert (p.y0, p.theta) == POSE[1:] and p.n_per_wavelength == 16 and p.Nm == 8
    f = FlexibleFSI(p, math.exp(S0), 16, Fm_bottom=math.exp(S0))
    st = f.cycle().state
    f.set_state(st)
    f.t = 0.0
    n, dt, tau = env.n_substeps, env.dt, env.stiffness_time
    assert n * dt == env.step_beats == 2.0
    U = V = Om = E = 0.0
    for j in range(n):
        Ft, Fb = (math.exp(_lag_mean(S0, c, tau, j * dt, (j + 1) * dt)) for c in S_cmd)
        f.set_Fm(Ft, Fb)
        r = f.advance(dt)
        U, V, Om, E = U + r.U / n, V + r.V / n, Om + r.Omega / n, E + r.power * dt
    assert abs(Om) > 1e-4 and abs(V) > 1e-5  # the rows differ: it turns and drifts across its axis
    for got, want in ((info["U"], U), (info["V"], V), (info["Omega"], Om), (info["energy"], E)):
        assert got == pytest.approx(want, rel=1e-10, abs=1e-13)
    # the hairs' state the env carries is the hand-run solver's
    s_env = env.model.get_hidden()
    assert np.allclose(s_env.pos, f.get_state().pos, rtol=0, atol=1e-12)


def test_the_state_is_carried_and_the_pose_held_per_step(direct_fsi):
    env = make(pose_bucket=None)
    env.reset(seed=2, options={"start_pose": POSE})
    m = env.model
    starts, begin = [], m.begin_step

    def spy(pose):
        begin(pose)
        starts.append((m.get_hidden(), (env.y, env.theta)))

    m.begin_step = spy
    a = env.action_space.sample()
    env.step(a)
    end1 = m.get_hidden()
    env.step(a)
    s2, pose2 = starts[1]
    # the second step starts from the first's end state (moved to the new pose: only the walls move)
    for x, y in ((s2.pos, end1.pos), (s2.theta, end1.theta), (s2.prev_rel, end1.prev_rel)):
        assert np.array_equal(x, y)
    assert (s2.t, s2.nsince, s2.Fm, s2.Fm_bottom) == (end1.t, end1.nsince, end1.Fm, end1.Fm_bottom) and s2.t == 2.0
    assert (s2.params.y0, s2.params.theta) == pose2 != (end1.params.y0, end1.params.theta)
    assert (end1.params.y0, end1.params.theta) == (POSE[1], POSE[2])  # held over the first step


def test_a_failed_step_is_env_solver_error_and_restores_the_state(direct_fsi, monkeypatch):
    env = make(pose_bucket=None)
    env.reset(seed=3, options={"start_pose": POSE})
    before = env.model.get_hidden()
    pose0 = (env.x, env.y, env.theta)

    def fail(self, span, **kw):
        raise ConvergenceError("Newton did not converge (test)")

    monkeypatch.setattr(FlexibleFSI, "advance", fail)
    with pytest.raises(EnvSolverError, match="fsi model failed"):
        env.step(env.action_space.sample())
    assert env.model.get_hidden().same_as(before) and (env.x, env.y, env.theta) == pose0


def test_the_settled_gait_cache_is_keyed_by_rows_and_pose_bucket(direct_fsi):
    from flagenv.physics import fsi_cache

    env = make(pose_bucket=(0.2, math.pi / 8))
    m = env.model
    assert m.bucket(0.35, 0.45) == (0.2, math.pi / 8) and m.bucket(-0.35, -0.2) == (-0.2, -math.pi / 16 * 2)
    n0 = len(fsi_cache._LRU)
    env.reset(seed=4, options={"start_pose": (2.0, 0.3, 0.4)})
    env.reset(seed=5, options={"start_pose": (2.5, 0.25, 0.35)})  # the same bucket: no second settle
    assert len(fsi_cache._LRU) == n0 + 1
    s = m.get_hidden()
    assert (s.params.y0, s.params.theta, s.t) == (0.25, 0.35, 0.0)  # moved to the exact pose, phase 0


def test_the_fsi_is_solved_where_it_fits_the_channel(direct_fsi):
    """Near a wall at a steep angle the env's contact rectangle allows a
    centre the FSI's envelope check refuses: the FSI is solved at the
    nearest offset where the padded envelope keeps FIT_GAP from the wall,
    which ChannelBEM (bending hairs) itself measures."""
    from flagenv.envs.fsi_pose_model import FIT_GAP
    from flagenv.physics.channel import ChannelBEM

    env = make(pose_bucket=None)
    m = env.model
    th = 1.86
    lo, hi = m.fit_range(th)
    assert -1.0 < lo < 0.0 < hi < 1.0
    gap = ChannelBEM(m.params_at(hi, th), flexible=True)._gap_min
    assert gap == pytest.approx(FIT_GAP, abs=1e-9)
    y = env.W / 2 - env.extents(th)[1]  # the env's contact line
    assert y > hi and m.solved_pose(y, th) == (hi, th)
    env.reset(seed=6, options={"start_pose": (2.0, y, th)})
    assert env.model.hidden()["pose_solved"] == (hi, th)


def test_fsi_options_belong_to_fidelity_fsi():
    with pytest.raises(ValueError, match="fsi_options"):
        gym.make("flagenv/Navigate-v0", action_mode="stiffness", fsi_options=COARSE)
    with pytest.raises(ValueError, match="walls"):
        gym.make("flagenv/Navigate-v0", action_mode="stiffness", fidelity="fsi", walls="free")
