"""The restartable FSI state (issue 10, section 3): copy / pickle / restore
bit for bit, advancing by fractions of a beat, changing Fm and H between
calls, and the cache of settled periodic states."""
import pickle

import numpy as np
import pytest

from flagenv.physics import SwimmerParams
from flagenv.physics.errors import ConvergenceError
from flagenv.physics.fsi import FlexibleFSI
from flagenv.physics.fsi_state import FSIState, rescale_height, root_relative
from flagenv.physics import fsi_cache, periodic

COARSE = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=3)
S = 16


def _solver(Fm=1.0, p=COARSE, **kw):
    return FlexibleFSI(p, Fm, steps_per_cycle=S, **kw)


def _same_record(a, b):
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("t", "dt", "U_t", "V_t", "Omega_t", "power_t"))


def test_restore_after_pickle_reproduces_the_trajectory_bit_for_bit():
    f = _solver()
    f.advance(0.5)
    saved = pickle.loads(pickle.dumps(f.get_state()))
    assert saved.same_as(f.get_state()) and saved.t == 0.5 and saved.prev_rel is not None and saved.prev2_rel is not None
    rec_a = f.advance(0.75)
    end_a = f.get_state()
    g = _solver()  # a fresh solver
    g.set_state(saved)
    rec_b = g.advance(0.75)
    assert _same_record(rec_a, rec_b) and g.get_state().same_as(end_a)
    # and a copy is independent of the solver it came from
    c = end_a.copy()
    g.advance(0.1)
    assert c.same_as(end_a) and not g.get_state().same_as(end_a)


def test_split_at_grid_points_equals_one_call():
    """Two half beats are the same steps as one beat, bit for bit."""
    f, g = _solver(), _solver()
    r1 = f.advance(1.0)
    a, b = g.advance(0.5), g.advance(0.5)
    assert f.t == g.t == 1.0
    assert np.array_equal(r1.U_t, np.concatenate([a.U_t, b.U_t]))
    assert f.get_state().same_as(g.get_state())


def _split_vs_whole(steps, cut):
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=steps)
    r, r2 = f.advance(cut), f.advance(1.0 - cut)
    g = FlexibleFSI(COARSE, 1.0, steps_per_cycle=steps)
    whole = g.advance(1.0)
    U_split = r.U_t @ r.dt + r2.U_t @ r2.dt
    return f, r, r2, abs(U_split - whole.U), np.abs(f.pos - g.pos).max() / COARSE.H


def test_fraction_of_a_beat_advance():
    """A span that ends between grid points ends with a shortened step; the
    next span first completes that grid interval.  The result differs from
    the unsplit beat only by the time-step error of the split step, which
    falls under refinement of Δt."""
    f, r, r2, dU16, dX16 = _split_vs_whole(S, 0.3)
    assert f.t == 1.0 and r.span == pytest.approx(0.3, abs=1e-15)
    assert r.dt.size == 5 and r.dt[-1] == pytest.approx(0.3 - 4 / S) and np.allclose(r.dt[:-1], 1 / S)
    assert r2.dt[0] == pytest.approx(5 / S - 0.3) and np.allclose(r2.t[1:] * S, np.arange(6, 17))
    _, _, _, dU32, dX32 = _split_vs_whole(2 * S, 0.3)
    # (BDF2: the split's short steps perturb the hair shape by 1.2e-2 H at
    # 16 steps, a third of the scheme's own whole-beat change between 16 and
    # 32 steps per beat, 3.8e-2 H, on this first beat from straight hairs)
    assert 0 < dX16 < 2e-2 and dX32 < dX16 / 1.5, (dX16, dX32)
    assert dU32 < dU16 / 1.5, (dU16, dU32)
    # zero span does nothing
    st = f.get_state()
    assert f.advance(0.0).dt.size == 0 and f.get_state().same_as(st)


def test_change_Fm_acts_on_the_current_shape():
    f = _solver(0.1)
    f.advance(1.0)
    st = f.get_state()
    f.set_Fm(10.0)
    assert f.get_state().pos is not st.pos and np.array_equal(f.pos, st.pos)  # the shape is untouched
    assert f.EI == pytest.approx(FlexibleFSI(COARSE, 10.0, steps_per_cycle=S).EI, rel=1e-15)
    rec = f.advance(1.0)
    # the same as a solver built at the new Fm continuing the same state
    g = _solver(10.0)
    st10 = st.copy()
    st10.Fm = 10.0
    g.set_state(st10)
    assert _same_record(rec, g.advance(1.0)) and f.get_state().same_as(g.get_state())
    # the floppy hairs deflect far more than the stiff ones did
    h = _solver(0.1)
    h.set_state(st)
    h.advance(1.0)
    assert f.tip_deflection() > 3 * h.tip_deflection()


@pytest.mark.parametrize("keep", ["Fm", "EI"])
def test_change_H_is_continuous(keep):
    """with_height rescales each hair's shape along its length (root frame):
    the same height gives the same trajectory; a height change ε moves the
    state and the next beat's U by O(ε)."""
    f = _solver(2.0)
    f.advance(1.25)
    base = f.with_height(COARSE.H, keep=keep)
    assert base.get_state().same_as(f.get_state())
    U0 = base.advance(0.5).U
    dU, dX = [], []
    for eps in (1e-2, 1e-3):
        g = f.with_height(COARSE.H * (1 + eps), keep=keep)
        assert g.params.H == COARSE.H * (1 + eps)
        assert g.Fm == pytest.approx(2.0 * ((1 + eps) ** 3 if keep == "EI" else 1.0), rel=1e-14)
        rel_f, ang_f = root_relative(f.params, f.topo, f.pos, f.theta, f.t)
        rel_g, ang_g = root_relative(g.params, g.topo, g.pos, g.theta, g.t)
        assert np.allclose(rel_g, (1 + eps) * rel_f, rtol=0, atol=1e-15) and np.allclose(ang_g, ang_f, atol=1e-15)
        # element lengths stay at their reference lengths times the old stretch
        L_f = np.hypot(*(f.pos[f.he_b] - f.pos[f.he_a]).T) / f.l0
        L_g = np.hypot(*(g.pos[g.he_b] - g.pos[g.he_a]).T) / g.l0
        assert np.allclose(L_f, L_g, atol=1e-12)
        dX.append(np.abs(g.pos - f.pos).max() / COARSE.H)
        dU.append(abs(g.advance(0.5).U - U0))
    assert 5 < dX[0] / dX[1] < 20 and dX[0] < 0.05
    assert 5 < dU[0] / dU[1] < 20, dU


def test_set_state_checks_its_input():
    f = _solver()
    st = f.get_state()
    with pytest.raises(ValueError, match="with_height"):
        FlexibleFSI(COARSE.replace(H=0.1), 1.0, steps_per_cycle=S).set_state(st)
    bad = st.copy()
    bad.pos[-1, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        f.set_state(bad)
    with pytest.raises(ValueError, match="FSIState"):
        f.set_state({"t": 0})
    with pytest.raises(ValueError, match="params may differ only in H"):
        rescale_height(st, COARSE.replace(Nm=4, H=0.1))


def test_a_failed_step_leaves_the_state_unchanged():
    f = _solver(newton_max_iter=1, max_substep_depth=0)
    st = f.get_state()
    with pytest.raises(ConvergenceError):
        f.advance(0.5)
    assert f.get_state().same_as(st)


def test_settled_state_is_periodic_and_cached(tmp_path):
    fsi_cache.clear_cache()
    st, info = fsi_cache.settled_state(COARSE, 1.0, S, cache_dir=tmp_path)
    assert isinstance(st, FSIState) and st.t == 0.0 and st.Fm == 1.0
    assert info["state_residual"] < 1e-7 and info["beats"] >= 2
    # periodic: one beat later the hair state is the same (to the tolerance, in H)
    f = fsi_cache.settled_solver(COARSE, 1.0, S, cache_dir=tmp_path)
    assert f.get_state().same_as(st)
    x0 = periodic.state_vector(f)
    U = f.advance(1.0).U
    assert np.abs(periodic.state_vector(f) - x0).max() < 1e-6
    assert U == pytest.approx(info["U"], abs=1e-6)
    # the second call is a cache hit: no solve (same object contents, fresh copy)
    st2, info2 = fsi_cache.settled_state(COARSE, 1.0, S, cache_dir=tmp_path)
    assert st2.same_as(st) and st2 is not st and info2 == info
    # on disk: a cleared in-memory cache reloads the same state
    fsi_cache.clear_cache()
    assert list(tmp_path.glob("fsi_settled_*.pkl"))
    st3, info3 = fsi_cache.settled_state(COARSE, 1.0, S, cache_dir=tmp_path)
    assert st3.same_as(st) and info3 == info
    # a different Fm is a different entry
    st4, _ = fsi_cache.settled_state(COARSE, 2.0, S, cache_dir=tmp_path)
    assert st4.Fm == 2.0 and not np.array_equal(st4.pos, st.pos)
