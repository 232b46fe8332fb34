"""Swimmer geometry (flagenv.physics.geometry): the mass operator."""
import numpy as np

from flagenv.physics import SwimmerParams
from flagenv.physics.geometry import MassOperator, body_state, build_topology, mass_matrix


def test_mass_operator_is_the_mass_matrix():
    """MassOperator @ x equals the sparse consistent mass matrix times x, for
    vectors and for blocks of columns, in free space and periodic domains."""
    rng = np.random.default_rng(4)
    for p in (SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8), SwimmerParams(A=0.05, L=1.0, H=0.1, Nm=16, domain="periodic")):
        topo = build_topology(p)
        pos, _ = body_state(p, topo, 0.3)
        pos = pos + 0.01 * rng.normal(size=pos.shape)
        M, Mop = mass_matrix(topo, pos), MassOperator(topo, pos)
        x = rng.normal(size=topo.n_nodes)
        X = rng.normal(size=(topo.n_nodes, 3))
        assert np.allclose(Mop @ x, M @ x, rtol=1e-13, atol=1e-15)
        assert np.allclose(Mop @ X, M @ X, rtol=1e-13, atol=1e-15)
        assert (Mop @ np.zeros((topo.n_nodes, 0))).shape == (topo.n_nodes, 0)
