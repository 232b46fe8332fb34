"""Plane Poiseuille flow (flagenv/envs/flow.py) against its formulas, and
what the 2-D env does with it: advection by u(y) and rotation by
-(γ̇/2)(1 - B cos 2θ)."""
import math

import numpy as np
import pytest

from flagenv.envs.flow import PoiseuilleFlow
from flagenv.envs.navigate import NavigateEnv


def test_profile_shear_and_vorticity():
    f = PoiseuilleFlow(0.02, 2.0)
    assert f.u(0.0) == pytest.approx(0.02) and f.u(1.0) == pytest.approx(0.0) and f.u(-1.0) == pytest.approx(0.0)
    assert f.u(0.5) == pytest.approx(0.02 * (1 - 0.25))
    y = np.linspace(-0.9, 0.9, 7)
    h = 1e-6
    np.testing.assert_allclose(f.shear(y), (f.u(y + h) - f.u(y - h)) / (2 * h), rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(f.vorticity(y), -f.shear(y))
    # the mean over the width is 2/3 of the centreline speed
    yy = np.linspace(-1, 1, 20001)
    assert np.trapezoid(f.u(yy), yy) / 2.0 == pytest.approx(2 / 3 * 0.02, rel=1e-6)


@pytest.mark.parametrize("B", [0.0, 0.6])
def test_rotation_rate_is_half_vorticity_plus_jeffery(B):
    f = PoiseuilleFlow(-0.03, 2.0, alignment=B)
    for y, th in [(0.4, 0.0), (-0.7, 1.0), (0.2, 2.5)]:
        g = -8 * (-0.03) * y / 4.0
        _, _, w = f.rate(y, th)
        assert w == pytest.approx(0.5 * f.vorticity(y) + B * 0.5 * g * math.cos(2 * th), rel=1e-12)
    # B -> 1 is a rod: at rest along the flow (θ = 0), turning fastest across it
    rod = PoiseuilleFlow(0.03, 2.0, alignment=0.999999)
    assert abs(rod.rate(0.5, 0.0)[2]) < 1e-7 and abs(rod.rate(0.5, math.pi / 2)[2]) == pytest.approx(
        abs(rod.shear(0.5)), rel=1e-5)


@pytest.mark.parametrize("B", [0.0, 0.8])
def test_env_is_advected_and_rotated_by_the_formula(B):
    """Smooth symmetric rows in free space (Ω = V = 0): over one substep the
    heading turns by exactly the flow's rate at the start pose, and the
    centre moves by the swimming arc plus u(y0) dt."""
    u_c = 0.02
    kw = dict(walls="free", beats_per_step=1.0, solver_dt=1.0, target=(5.0, 0.0))
    env = NavigateEnv(flow_speed=u_c, flow_alignment=B, **kw)
    still = NavigateEnv(**kw)
    pose = (3.0, 0.5, 0.4)
    for e in (env, still):
        e.reset(seed=0, options={"start_pose": pose})
        e.step(np.array([0, 0]))
    U = env.model.velocity(0.0, 0.0, 0.0, 0.0)[0]
    f = env.flow
    _, _, w = f.rate(pose[1], pose[2])
    assert env.theta - pose[2] == pytest.approx(w * 1.0, rel=1e-12) and abs(w) > 1e-4
    a = w
    bx, by = U * math.sin(a) / a, U * (1 - math.cos(a)) / a
    x = pose[0] + math.cos(pose[2]) * bx - math.sin(pose[2]) * by + float(f.u(pose[1])) * 1.0
    y = pose[1] + math.sin(pose[2]) * bx + math.cos(pose[2]) * by
    assert env.x == pytest.approx(x, abs=1e-12) and env.y == pytest.approx(y, abs=1e-12)
    assert still.theta == pytest.approx(pose[2], abs=1e-15)
    assert env.x - still.x == pytest.approx(float(f.u(pose[1])), rel=0.05)


def test_observe_flow_adds_the_local_speed():
    env = NavigateEnv(flow_speed=0.01, observe_flow=True, target=(5.0, 0.0))
    obs, _ = env.reset(seed=0, options={"start_pose": (2.0, 0.3, 0.0)})
    assert obs.shape == (14,)
    assert obs[12] == pytest.approx(0.01 * (1 - 0.09) / 0.05, rel=1e-6)
    assert NavigateEnv(target=(5.0, 0.0)).reset(seed=0)[0].shape == (13,)
