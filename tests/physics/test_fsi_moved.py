"""``FlexibleFSI.moved``: the swimmer carried to another pose (y₀ [λ], θ
[rad]) in the channel with its hair state.  The state is in the body frame,
so moving must leave it untouched, and the moved solver must be the solver
built at the new pose given that state (the next beat the same bit for bit).
Body-frame velocities throughout (U, V [λ/T], Ω [rad/T])."""
import numpy as np
import pytest

from flagenv.physics import FlexibleFSI, SwimmerParams
from flagenv.physics import channel

# coarse: 16 elements per λ, Nm = 8, 3 elements per hair, 16 FSI steps per beat
COARSE = SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=8, n_per_wavelength=16, n_per_hair=3, mode="free",
                       domain="channel", W=2.0, y0=0.15, theta=0.3, phases=16)
S = 16
POSE_B = (-0.2, -0.5)  # (y0 [λ], θ [rad]): the other side of the axis, turned the other way


@pytest.fixture
def direct_fsi(monkeypatch):
    """The exact Schur complement (no proxy table per pose: fast set-up)."""
    monkeypatch.setattr(channel, "FLEXIBLE_METHOD", "direct")


def _shape(st):
    return [st.pos, st.theta, st.prev_rel, st.prev_ang, st.prev2_rel, st.prev2_ang]


def _beat(f):
    r = f.advance(1.0)
    return np.concatenate([r.U_t, r.V_t, r.Omega_t, r.power_t])


def test_moved_keeps_the_state_and_is_the_solver_built_there(direct_fsi):
    a = FlexibleFSI(COARSE, 3.0, S, Fm_bottom=0.1)
    a.advance(0.75)  # a deformed state with a BDF2 history, off a beat boundary
    sa = a.get_state()
    b = a.moved(*POSE_B)
    sb = b.get_state()
    assert (b.params.y0, b.params.theta) == POSE_B and b.bem.y0 == POSE_B[0] and b.bem.theta == POSE_B[1]
    # the state unchanged, bit for bit (hair shapes, history, time, rigidities); only the pose differs
    for x, y in zip(_shape(sa), _shape(sb)):
        assert np.array_equal(x, y)
    assert (sb.t, sb.nsince, sb.prev_dt, sb.Fm, sb.Fm_bottom) == (sa.t, sa.nsince, sa.prev_dt, sa.Fm, sa.Fm_bottom)
    assert sb.params == COARSE.replace(y0=POSE_B[0], theta=POSE_B[1])
    # the solver built at B given the same state: the same next beat, bit for bit
    ref = FlexibleFSI(COARSE.replace(y0=POSE_B[0], theta=POSE_B[1]), 3.0, S, Fm_bottom=0.1)
    ref.set_state(sb)
    beat_b = _beat(b)
    assert np.array_equal(beat_b, _beat(ref))
    # and the pose matters: the same state at A gives another beat (the test can fail)
    assert not np.allclose(_beat(a), beat_b, rtol=0, atol=1e-6)


def test_moved_round_trip_from_a_settled_state(direct_fsi):
    """Two beats on at B (a nearly rigid upper row, Fm = 0.01, and Fm = 1
    below: near its gait), moved to A and back: the state and the next beat
    at B the same bit for bit as the unmoved solver's."""
    pb = COARSE.replace(y0=POSE_B[0], theta=POSE_B[1])
    b = FlexibleFSI(pb, 0.01, S, Fm_bottom=1.0)
    b.advance(2.0)
    back = b.moved(COARSE.y0, COARSE.theta).moved(*POSE_B)
    assert back.get_state().same_as(b.get_state())
    assert np.array_equal(_beat(back), _beat(b))


def test_moved_refuses_free_space_and_a_pose_that_does_not_fit(direct_fsi):
    free = FlexibleFSI(SwimmerParams(A=0.05, L=1.0, H=0.125, Nm=8, n_per_wavelength=16, n_per_hair=3,
                                     mode="free"), 1.0, S)
    with pytest.raises(ValueError, match="channel"):
        free.moved(0.1, 0.0)
    a = FlexibleFSI(COARSE, 1.0, S)
    with pytest.raises(ValueError):
        a.moved(0.9, 0.0)  # the hairs (A + H = 0.175 λ) would cross the wall at y = 1 λ
