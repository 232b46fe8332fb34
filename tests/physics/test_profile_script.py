"""scripts/profile_fsi_step.py: the timers see every part of a step, add
up to the step, and come off again (the solver carries no timing code)."""

from flagenv.physics import fsi_problem
from flagenv.physics.fsi import FlexibleFSI
from tests.scripts import load_script


def _load():
    return load_script("profile_fsi_step")


def test_profile_parts_add_up_and_the_timers_come_off():
    mod = _load()
    before = fsi_problem.FSIProblem.__dict__["beam"]
    restore = mod.instrument(mod.CLOCK)
    try:
        assert fsi_problem.FSIProblem.__dict__["beam"] is not before
        sess = mod.Session(mod.REF, 1.0, S=16)
        rec = mod.merge([sess.block(4), sess.block(4)])
    finally:
        restore()
    assert fsi_problem.FSIProblem.__dict__["beam"] is before
    sm = mod.summary(rec)
    names = [p for _, p in mod.PARTS]
    parts = dict(zip(names, sm["parts"]))
    assert all(v >= 0.0 for v in parts.values())
    # the floor is there: one assembly of G and one LU of the Newton matrix a step, and Newton's solves
    assert parts["G (single layer)"] > 0 and parts["LU of the Newton matrix"] > 0 and sm["newton_lu"] >= 1.0
    assert sm["solves"] >= 2.0 and parts["linear solves"] > 0 and parts["internal forces, tangent"] > 0
    # per step the timed parts never exceed the step's wall (exclusive times, nothing counted twice)
    for r, w in zip(rec["rows"], rec["walls"]):
        assert sum(r.values()) <= w
    # the rigid phase is timed beside: its G and its LU, less than its wall
    g, lu, rest = sm["rigid_parts"]
    assert g > 0 and lu > 0 and rest > 0 and sm["rigid"] > 0 and 0.5 < sm["ratio"] < 20
    # a solver made after the timers came off runs untimed
    mod.CLOCK.reset()
    mod.CLOCK.on = True
    FlexibleFSI(mod.REF, 1.0, steps_per_cycle=16).step()
    mod.CLOCK.on = False
    assert not mod.CLOCK.acc
