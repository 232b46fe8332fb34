"""The 2-D tasks' DP planner and strict upper bound (agents/steer_oracle.py).

The DP's interpolation error is measured against brute force: the exhaustive
maximum over all 9^m macro-action sequences of the same model, stepped from
the exact continuous state (no grid).  Both sides share the transitions
(the env's compiled kernel), so the difference is the interpolation alone;
it must shrink under grid refinement."""
import math

import gymnasium as gym
import numpy as np
import pytest

import flagenv  # noqa: F401
from agents.steer_oracle import SteerDP, SteerDPController, StepModel, interior_states, upper_bound
from agents.steer_eval import rollout_2d


def test_step_model_is_the_env_step():
    """The planner's batched step reproduces the single env's step."""
    env = gym.make("flagenv/Navigate-v0")
    env.reset(seed=3)
    u = env.unwrapped
    sm = StepModel(env)
    for a in ([2, 0], [1, 2], [2, 2]):
        x, y, th, Ht, Hb, rec = sm.step(u.x, u.y, u.theta, u.H_top, u.H_bot, u._levels[a[0]], u._levels[a[1]])
        _, _, _, _, info = env.step(np.array(a))
        assert (x[0], y[0], th[0]) == pytest.approx(info["pose"], abs=1e-12)
        assert (Ht[0], Hb[0]) == pytest.approx(info["rows"], abs=1e-12)
        assert rec["E"][0] == pytest.approx(info["energy"], rel=1e-12)


def test_dp_interpolation_error_against_brute_force_shrinks_under_refinement():
    """W after 3 sweeps (3 macro steps of 2 control steps) at 6 interior
    states, against brute force over all 9^3 sequences, from the solve's
    own (optimistic) start: the error falls with the grid, and is below
    0.01 (reward units) on the 49 x 17 x 48 grid."""
    env = gym.make("flagenv/Navigate-v0", target=(2.5, 0.2))
    env.reset(seed=0)
    states = interior_states(env, 6)
    errs = []
    for g in ((13, 5, 12), (25, 9, 24), (49, 17, 48)):
        e = SteerDP(env, nx=g[0], ny=g[1], nth=g[2]).interpolation_error(states, 3)
        assert np.all(np.isfinite(e["bf"]))
        errs.append(e["max"])
    assert errs[0] > errs[1] > errs[2], errs
    assert errs[2] < 0.01, errs


def test_dp_interpolation_error_on_a_cone_shrinks_under_refinement():
    """From the truncated start (V = 0 after 3 macro steps, so W = −10 d: a
    cone of range ~5), at states > 1 λ from the target: the error falls
    by > 2.5x per halving of the cells and is < 2 % of the range on
    the 49 x 17 x 48 grid."""
    env = gym.make("flagenv/Navigate-v0", target=(2.5, 0.2))
    env.reset(seed=0)
    states = [s for s in interior_states(env, 40) if math.hypot(s[1] - 2.5, s[2] - 0.2) > 1.0][:6]
    errs, rng = [], None
    for g in ((13, 5, 12), (25, 9, 24), (49, 17, 48)):
        e = SteerDP(env, nx=g[0], ny=g[1], nth=g[2]).interpolation_error(states, 3, start="truncated")
        errs.append(e["max"])
        rng = max(e["bf"]) - min(e["bf"])
    assert rng > 2.0  # a non-trivial function
    assert errs[0] > 2.5 * errs[1] and errs[1] > 2.5 * errs[2], errs
    assert errs[2] < 0.02 * rng, (errs, rng)


def test_dp_interpolation_error_transit():
    """As above for Transit (flow, fail on contact), away from the walls."""
    env = gym.make("flagenv/Transit-v0")
    env.reset(seed=0)
    states = interior_states(env, 6)
    errs = [SteerDP(env, nx=g[0], ny=g[1], nth=g[2]).interpolation_error(states, 3)["max"]
            for g in ((25, 9, 24), (49, 17, 48))]
    assert errs[0] > errs[1] and errs[1] < 0.02, errs


def test_upper_bound_is_above_every_return_and_the_dp_plan_is_close():
    """On a held-out seed the strict bound exceeds the DP controller's realised
    return, which reaches the target; the DP's predicted V(s0) lies below
    the bound too."""
    env = gym.make("flagenv/Navigate-v0")
    ctrl = SteerDPController(env, nx=37, ny=13, nth=36, tol=1e-3)
    for seed in (100_000,):
        _, info = env.reset(seed=seed)
        ub = upper_bound(env, info)
        ep = rollout_2d(env, ctrl, seed)
        assert ep["success"]
        assert ep["return"] < ub
        assert ctrl.dp.value(0, *info["pose"]) < ub
        assert ep["return"] > ub - 0.15 * (ub + 5.0)  # close to the bound (the gap is the bound's slack + DP's)


def test_upper_bound_navigate_matches_its_formula():
    env = gym.make("flagenv/Navigate-v0")
    _, info = env.reset(seed=5)
    u = env.unwrapped
    (x0, y0, _), (tx, ty) = info["pose"], info["target"]
    d0 = math.hypot(tx - x0, ty - y0)
    ub = upper_bound(env, info)
    # below the loosest form (progress + bonus), above it minus the largest cost of the shortest episode
    assert ub < u.w_progress * d0 + u.success_bonus
    assert ub > u.w_progress * d0 + u.success_bonus - 0.1 - 0.01 * (d0 / 0.05 + u.hold_steps)
