"""The actuator layer (flagenv/envs/actuators.py): decoding, levels, lags, costs."""
import math

import numpy as np
import pytest

from flagenv.envs.actuators import Actuators

FLEX = dict(H_min=0.025, H_fixed=0.1, H_ref=0.125, Fm_range=(0.01, 10.0), n_stiffness_levels=4, stiffness_time=2.0)


def make(mode="height", action_type="discrete", rows=1, **kw):
    base = dict(mode=mode, action_type=action_type, rows=rows, n_levels=5, H_max=0.125, dt=0.25, switch_time=1.0,
                switch_model="lag")
    if mode != "height":
        base.update(FLEX)
    base.update(kw)
    return Actuators(**base)


@pytest.mark.parametrize("mode", ["height", "stiffness", "both"])
@pytest.mark.parametrize("rows", [1, 2])
@pytest.mark.parametrize("action_type", ["discrete", "continuous"])
def test_space_shape_and_decode_of_its_corners(mode, rows, action_type):
    a = make(mode, action_type, rows)
    n_comp = rows * (1 if mode != "both" else 2)
    sp = a.action_space
    if action_type == "continuous":
        assert sp.shape == (n_comp,)
        lo, hi = -np.ones(n_comp, np.float32), np.ones(n_comp, np.float32)
    elif n_comp == 1:
        lo, hi = 0, sp.n - 1
    else:
        assert len(sp.nvec) == n_comp
        lo, hi = np.zeros(n_comp, np.int64), np.asarray(sp.nvec) - 1
    H_lo = FLEX["H_min"] if mode == "both" else 0.0
    for act, H_want, S_want in ((lo, H_lo, math.log(0.01)), (hi, 0.125, math.log(10.0))):
        H, S = a.decode(act)
        Hs = H if rows == 2 else (H,)
        if mode == "stiffness":
            assert Hs == (0.1,) * rows  # the fixed height
        else:
            assert Hs == pytest.approx((H_want,) * rows, abs=1e-15)
        if mode == "height":
            assert S is None
        else:
            Ss = S if rows == 2 else (S,)
            assert Ss == pytest.approx((S_want,) * rows, abs=1e-12)


def test_levels_are_evenly_spaced_and_continuous_is_linear():
    a = make("both", "continuous")
    H, S = a.decode(np.array([0.0, 0.0], np.float32))  # the middle of both ranges
    assert H == pytest.approx(0.5 * (0.025 + 0.125), abs=1e-15)
    assert math.exp(S) == pytest.approx(math.sqrt(0.01 * 10.0), rel=1e-12)  # geometric mean: log scale
    d = make("both", "discrete")
    assert np.diff(d.H_levels) == pytest.approx([0.025] * 4, abs=1e-15)
    assert np.diff(d.S_levels) == pytest.approx([math.log(1000.0) / 3] * 3, abs=1e-12)


def test_per_row_components_are_independent():
    a = make("height", "discrete", rows=2, n_levels=3)
    assert a.decode(np.array([2, 0])) == ((0.125, 0.0), None)
    assert a.decode(np.array([0, 1])) == ((0.0, 0.0625), None)


@pytest.mark.parametrize("bad", [5, -1, 1.0, True, np.array([1, 2]), np.array([0.5])])
def test_discrete_single_refuses_outside(bad):
    with pytest.raises(ValueError):
        make().decode(bad)


@pytest.mark.parametrize("bad", [np.array([1.5]), np.array([np.nan]), np.array([0.0, 0.0])])
def test_continuous_refuses_outside(bad):
    with pytest.raises(ValueError, match="not in"):
        make(action_type="continuous").decode(bad)


def test_height_lag_is_the_exact_exponential_and_rate_limit_is_linear():
    a = make()
    H = 0.0
    for k in range(1, 9):
        H = a.height_step(H, 0.1)
        assert H == pytest.approx(0.1 * (1.0 - math.exp(-k * 0.25 / 1.0)), rel=1e-13)
    r = make(switch_model="rate")
    H, path = 0.0, []
    for _ in range(6):
        H = r.height_step(H, 0.1)
        path.append(H)
    step = 0.125 * 0.25 / 1.0  # H_max / switch_time per beat, for 0.25 T
    assert path[:3] == pytest.approx([step, 2 * step, 3 * step], abs=1e-15)
    assert path[3:] == [0.1, 0.1, 0.1]  # reached and held, no overshoot
    assert np.array_equal(r.height_step_batch(np.zeros(3), np.array([0.1, 0.0, -0.01])),
                          np.array([r.height_step(0.0, c) for c in (0.1, 0.0, -0.01)]))


def test_stiffness_lag_mean_is_the_integral_of_the_exponential():
    a = make("stiffness")
    S, S_cmd = 1.0, -2.0
    t = np.linspace(0.0, a.dt, 20001)
    path = S_cmd + (S - S_cmd) * np.exp(-t / FLEX["stiffness_time"])
    mean = float(np.sum(0.5 * (path[1:] + path[:-1]) * np.diff(t)) / a.dt)  # trapezoid quadrature
    assert S_cmd + (S - S_cmd) * a.S_mean == pytest.approx(mean, abs=1e-9)
    assert S_cmd + (S - S_cmd) * a.S_decay == pytest.approx(path[-1], abs=1e-15)


def test_fixed_material_rule():
    a = make("both")
    S = math.log(2.0)
    assert math.exp(a.lnFm(0.0625, S)) == pytest.approx(2.0 * (0.0625 / 0.125) ** 3, rel=1e-12)
    assert a.lnFm(0.0, S) == -math.inf
    assert a.Fm_material(0.0625, S) == pytest.approx(2.0 / 8, rel=1e-12)
    assert make("stiffness").lnFm(0.1, S) == S  # the command is the Fm at the fixed height


def test_switch_cost_and_penalty():
    h = make()
    assert h.switch_cost(0.125, 0.0) == 1.0
    assert h.switch_penalty(0.01, 0.0625, 0.0) == pytest.approx(-0.005, abs=1e-18)
    b = make("both")
    full = b.S_levels[-1] - b.S_levels[0]
    assert b.switch_cost(0.125, 0.025, b.S_levels[-1], b.S_levels[0]) == pytest.approx(2.0, abs=1e-15)
    assert b.switch_cost(0.025, 0.025, b.S_levels[0] + 0.5 * full, b.S_levels[0]) == pytest.approx(0.5, abs=1e-15)
    two = make(rows=2)
    assert two.switch_penalty(0.01, (0.125, 0.0), (0.0, 0.125)) == pytest.approx(-0.02, abs=1e-18)


def test_command_obs_spans_the_unit_interval():
    b = make("both")
    lo, hi = b.command_obs_bounds()
    assert len(lo) == len(b.command_obs(0.025, 0.125, b.S_lo, b.S_hi)) == 4
    assert b.command_obs(0.025, 0.125, b.S_lo, b.S_hi) == pytest.approx([0.0, 1.0, 0.0, 1.0], abs=1e-15)
    two = make(rows=2)
    assert two.command_obs((0.125, 0.0), (0.0625, 0.125)) == [1.0, 0.0, 0.5, 1.0]


def test_decode_batch_matches_decode():
    for mode, at in (("height", "discrete"), ("height", "continuous"), ("stiffness", "discrete"),
                     ("both", "continuous"), ("both", "discrete")):
        a = make(mode, at)
        a.action_space.seed(3)
        acts = [a.action_space.sample() for _ in range(16)]
        H, S = a.decode_batch(np.stack([np.asarray(x) for x in acts]), 16)
        for i, x in enumerate(acts):
            h, s = a.decode(x)
            assert H[i] == h and (S is None or S[i] == s)
    with pytest.raises(ValueError, match="shape"):
        make().decode_batch(np.zeros((4, 1), np.int64), 4)


def test_bad_configuration():
    with pytest.raises(ValueError, match="action_mode"):
        make(mode="rigidity")
    with pytest.raises(ValueError, match="switch_model"):
        make(switch_model="step")
    with pytest.raises(ValueError, match="rows"):
        make(rows=3)


@pytest.mark.parametrize("mode", ["height", "stiffness", "both"])
@pytest.mark.parametrize("rows", [1, 2])
@pytest.mark.parametrize("action_type", ["discrete", "continuous"])
def test_the_specialised_hot_paths_are_the_general_methods(mode, rows, action_type):
    a = make(mode, action_type, rows)
    a.action_space.seed(5)
    for _ in range(50):
        x, y = a.action_space.sample(), a.action_space.sample()
        (H, S), (Hp, Sp) = a.decode(x), a.decode(y)
        assert (H, S) == Actuators.decode(a, x)
        assert a.command_obs(H, Hp, S, Sp) == Actuators.command_obs(a, H, Hp, S, Sp)
        assert a.switch_penalty(0.01, H, Hp, S, Sp) == Actuators.switch_penalty(a, 0.01, H, Hp, S, Sp)
    for bad in (np.full(a.n_components + 1, 0), np.full(a.n_components, 99), np.full(a.n_components, 2.0)):
        with pytest.raises(ValueError):
            a.decode(bad)


def test_per_row_switching_cost_sums_the_rows_as_the_heights_do():
    # height mode: Σ_rows |ΔH_cmd| / H_max; stiffness: Σ_rows |Δ ln Fm_cmd| / ln(Fm_max / Fm_min); both: the sum
    st = make("stiffness", "discrete", 2)
    span = math.log(FLEX["Fm_range"][1] / FLEX["Fm_range"][0])
    S, Sp = (math.log(1.0), math.log(0.01)), (math.log(10.0), math.log(0.01))
    assert st.switch_penalty(0.01, (0.1, 0.1), (0.1, 0.1), S, Sp) == pytest.approx(-0.01 * math.log(10.0) / span,
                                                                                   rel=1e-14)
    assert st.switch_penalty(0.01, (0.1, 0.1), (0.1, 0.1), S, S) == 0.0
    # swapping the rows' commands changes both rows: twice one row's change
    assert st.switch_penalty(1.0, (0.1, 0.1), (0.1, 0.1), S[::-1], S) == pytest.approx(-2 * abs(S[0] - S[1]) / span)
    both = make("both", "discrete", 2)
    H, Hp = (0.125, 0.025), (0.025, 0.025)
    assert both.switch_penalty(1.0, H, Hp, S, Sp) == pytest.approx(
        -(0.1 / (0.125 - FLEX["H_min"]) + math.log(10.0) / span), rel=1e-14)
