"""The positivity of the discrete drag (``fsi_drag``) and the
``DiscreteDragError`` the integrator raises where it is lost.

References: the dissipation of Stokes flow, uᵀ F(u) > 0 (the drag's
symmetric part is positive definite), computed independently of S through
the tractions (G t = u, power tᵀ (M ⊗ I) u, the integrator's own power
formula); a hair laid round the flagellum's free end at half an element,
which the mesh cannot resolve."""
import numpy as np
import pytest

from flagenv.physics import SwimmerParams
from flagenv.physics.errors import ConvergenceError, DiscreteDragError, SolverError
from flagenv.physics.fsi import FlexibleFSI
from flagenv.physics.fsi_drag import drag_positivity, drag_spectrum
from flagenv.physics.params import default_n_per_hair


@pytest.fixture(scope="module")
def box_fsi():
    # the corner of the box that loses positivity (A* = 0.2, H* = 1/8, Nm = 8, Fm = 100) at the CLI's mesh
    p = SwimmerParams(A=0.2, L=1.0, H=0.125, Nm=8, n_per_hair=default_n_per_hair(0.125, 8))
    return FlexibleFSI(p, 100.0)


def folded(f, gap_elements=0.5):
    """The straight-hair configuration of ``f`` with the upper hair of the
    last pair laid on a half circle of radius ``gap_elements`` flagellum
    elements round the flagellum's free end (node positions [λ]), the
    last hair's index and the end node."""
    topo = f.problem.topo
    pos = f.pos.copy()
    end, prev = topo.flag_nodes[-1], topo.flag_nodes[-2]
    tang = pos[end] - pos[prev]
    l = np.linalg.norm(tang)
    tang /= l
    nrm = np.array([-tang[1], tang[0]])
    h = topo.hair_nodes.shape[0] - 1
    side = topo.hair_nodes[h, 0]
    for node, a in zip(side[1:], np.linspace(np.pi / 2, -np.pi / 2, side.size)[1:]):
        pos[node] = pos[end] + gap_elements * l * (np.cos(a) * tang + np.sin(a) * nrm)
    return pos, h, int(end)


def test_symmetric_part_is_the_dissipated_power_and_positive_at_straight_hairs(box_fsi):
    pr = box_fsi.problem
    G, _, Mb = pr.fluid(box_fsi.pos, 0.0)
    d = drag_spectrum(G, Mb, pr.topo)
    assert d.positive and 0.0 < d.lam_min < d.lam_max
    # the power of random nodal velocities through the tractions (G t = u; P = tᵀ (M ⊗ I) u) lies
    # between the extreme eigenvalues of S times |u|² (Rayleigh quotient)
    rng = np.random.default_rng(0)
    for _ in range(5):
        u = rng.standard_normal(G.shape[0])
        t = np.linalg.solve(G, u)
        P = float(t @ pr.mkron(Mb, u))
        q = P / float(u @ u)
        assert d.lam_min * (1 - 1e-9) <= q <= d.lam_max * (1 + 1e-9)


def test_a_hair_folded_round_the_free_end_is_not_positive_and_the_mode_is_there(box_fsi):
    pos, h, end = folded(box_fsi)
    d = drag_positivity(box_fsi.problem, pos, 0.0)
    assert not d.positive and d.lam_min < 0.0
    # the non-dissipating mode lives on the folded hair and the flagellum's end
    assert end in d.flag_nodes and d.free_end and list(d.hairs) == [h]
    # the eigenvector is a real non-dissipating velocity field: its power through the tractions is negative
    pr = box_fsi.problem
    G, _, Mb = pr.fluid(pos, 0.0)
    D = pr.mkron(Mb, np.linalg.inv(G))
    w, V = np.linalg.eigh(0.5 * (D + D.T))
    assert w[0] == pytest.approx(d.lam_min, rel=1e-8)
    u = V[:, 0]
    assert float(np.linalg.solve(G, u) @ pr.mkron(Mb, u)) == pytest.approx(d.lam_min, rel=1e-8) and d.lam_min < 0


def test_a_step_failure_at_a_non_positive_geometry_becomes_a_discrete_drag_error(box_fsi):
    st = box_fsi.stepper
    newton = ConvergenceError("Newton did not converge in 25 iterations at t=0.5 T (Fm=100.0)")
    st._last_geometry = (0.5, box_fsi.pos.copy())  # straight hairs: the failure stays Newton's
    st.check_drag(newton)
    st._last_geometry = (0.5, folded(box_fsi)[0])
    with pytest.raises(DiscreteDragError) as info:
        st.check_drag(newton)
    exc = info.value
    msg = str(exc)
    assert isinstance(exc, SolverError) and not isinstance(exc, ConvergenceError)  # not halved again
    assert exc.__cause__ is newton and "\n" not in msg
    assert msg.startswith("the discrete drag is no longer positive at t=0.5 T (Newton did not converge")
    assert "folds round the flagellum's end" in msg and f"{exc.state['lam_min']:.3g} μ" in msg
    # the remedy: twice the mesh or twice the contact range in use
    p = box_fsi.params
    assert exc.state["remedy"] == {"n_per_wavelength": 2 * p.n_per_wavelength,
                                   "contact_delta": 2 * box_fsi.contact.delta}
    assert f"n_per_wavelength = {2 * p.n_per_wavelength}" in msg and f"contact_delta = {2 * box_fsi.contact.delta:.3g} λ" in msg
    st._last_geometry = None
