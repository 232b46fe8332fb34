"""The single layer built from an earlier, translated phase
(``flagenv.physics.assembly_reuse``) against a full assembly."""
from __future__ import annotations

import numpy as np
import pytest

from flagenv.physics.assembly_reuse import ShiftReuse
from flagenv.physics.bem import RigidBEM
from flagenv.physics.geometry import body_state
from flagenv.physics.params import SwimmerParams

_SCENE = SwimmerParams(A=0.05, L=2.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=2, phases=8)


def _update(solver, pos0, pos1, plan):
    n2 = 2 * solver.topo.n_nodes
    G0 = solver.single_layer(pos0)
    out = np.full((n2, n2), np.nan)  # every entry must be written
    solver.single_layer(pos1, reuse=(G0, plan.node_src, plan.col_src, plan.dirty_elems, out))
    return out


@pytest.mark.parametrize("t0,dt", [(0.0, 1 / 8), (0.375, 1 / 8), (0.0, 3 / 8)])
def test_update_equals_a_full_assembly(t0, dt):
    s = RigidBEM(_SCENE)
    pos0, _ = body_state(_SCENE, s.topo, t0)
    pos1, _ = body_state(_SCENE, s.topo, t0 + dt)
    plan = ShiftReuse(s.topo).plan(pos0, pos1, [[dt, 0.0], [dt - 1.0, 0.0]])
    assert plan is not None
    # the wave moved dt λ: all nodes but those that entered at the left end map
    n_entered = int(round(dt * 32)) + int(round(dt * 8)) * 2 * _SCENE.n_per_hair
    assert plan.n_mapped == s.topo.n_nodes - n_entered
    assert 0 < plan.n_dirty_cols < 0.3 * s.topo.n_nodes
    G_full = s.single_layer(pos1)
    G_up = _update(s, pos0, pos1, plan)
    assert np.all(np.isfinite(G_up))
    assert np.max(np.abs(G_up - G_full)) <= 1e-14 * np.max(np.abs(G_full))


def test_no_symmetry_no_plan():
    s = RigidBEM(_SCENE)
    pos0, _ = body_state(_SCENE, s.topo, 0.0)
    other = _SCENE.replace(A=0.06)
    pos1, _ = body_state(other, s.topo, 0.125)  # another amplitude: nothing maps
    assert ShiftReuse(s.topo).plan(pos0, pos1, [[0.125, 0.0], [-0.875, 0.0]]) is None


def test_update_refuses_shared_memory():
    s = RigidBEM(_SCENE)
    pos0, _ = body_state(_SCENE, s.topo, 0.0)
    pos1, _ = body_state(_SCENE, s.topo, 0.125)
    plan = ShiftReuse(s.topo).plan(pos0, pos1, [[0.125, 0.0]])
    G0 = s.single_layer(pos0)
    with pytest.raises(ValueError, match="separate memory"):
        s.single_layer(pos1, reuse=(G0, plan.node_src, plan.col_src, plan.dirty_elems, G0))
