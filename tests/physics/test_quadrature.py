import numpy as np
import pytest
from scipy.integrate import quad

from flagenv.physics import NearContactError, SwimmerParams
from flagenv.physics.geometry import body_state, build_topology, element_endpoints
from flagenv.physics.kernels import FreeSpaceKernel, PeriodicKernel
from flagenv.physics.quadrature import element_integrals, single_layer_matrix

from .tolerances import BACKEND_ATOL, QUADRATURE_RTOL


def quad_reference(kernel, target, a, b, breakpoint=None):
    """∫_0^1 K(x - y(ξ)) N_{a,b}(ξ) L dξ by adaptive scipy.quad."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    L = np.linalg.norm(b - a)
    out = np.zeros((2, 3))
    for slot, N in enumerate((lambda s: 1 - s, lambda s: s)):
        for c in range(3):
            def f(s):
                p = a + s * (b - a)
                d = np.asarray(target) - p
                return kernel.evaluate(np.array(d[0]), np.array(d[1]))[c] * N(s) * L
            pts = None if breakpoint is None else [breakpoint]
            out[slot, c] = quad(f, 0, 1, points=pts, limit=400, epsabs=1e-14, epsrel=1e-12)[0]
    return out


def one_pair(kernel, target, node, a, b):
    J, stats = element_integrals(np.array([target], float), np.array([node]), np.array([a], float),
                                 np.array([b], float), np.array([[0, 1]]), kernel)
    return J[0, 0], stats


@pytest.mark.parametrize("kernel", [FreeSpaceKernel(), PeriodicKernel(1.0)])
@pytest.mark.parametrize("end", [0, 1])
def test_touching_element_closed_form(kernel, end):
    a, b = (0.1, 0.05), (0.13, 0.07)
    target = a if end == 0 else b
    J, stats = one_pair(kernel, target, end, a, b)
    assert stats["touching"] == 1
    ref = quad_reference(kernel, target, a, b)
    assert np.allclose(J, ref, rtol=QUADRATURE_RTOL, atol=QUADRATURE_RTOL * np.abs(ref).max())


@pytest.mark.parametrize("ratio", [1.5, 0.3, 0.02, 0.004])
def test_near_singular_composite_rule(ratio):
    kernel = FreeSpaceKernel()
    a, b = (0.0, 0.0), (0.05, 0.0)
    target = (0.02, ratio * 0.05)
    J, stats = one_pair(kernel, target, -1, a, b)
    assert stats["near"] == 1
    ref = quad_reference(kernel, target, a, b, breakpoint=0.4)
    assert np.allclose(J, ref, rtol=1e-6, atol=1e-6 * np.abs(ref).max())


def test_near_contact_is_refused():
    with pytest.raises(NearContactError, match="near-contact"):
        one_pair(FreeSpaceKernel(), (0.02, 1e-5), -1, (0.0, 0.0), (0.05, 0.0))


@pytest.mark.parametrize("domain", ["finite", "periodic"])
def test_numba_and_numpy_backends_agree(domain):
    p = SwimmerParams(A=0.08, L=1, H=0.125, Nm=8, domain=domain, n_per_wavelength=32, n_per_hair=3)
    topo = build_topology(p)
    pos, _ = body_state(p, topo, 0.37)
    a, b = element_endpoints(topo, pos)
    kernel = PeriodicKernel(1.0) if domain == "periodic" else FreeSpaceKernel()
    ids = np.arange(topo.n_nodes)
    G1, s1 = single_layer_matrix(pos, ids, a, b, topo.elems, topo.n_nodes, kernel, backend="numpy")
    G2, s2 = single_layer_matrix(pos, ids, a, b, topo.elems, topo.n_nodes, kernel, backend="numba")
    assert np.abs(G1 - G2).max() < BACKEND_ATOL
    assert s1["touching"] == s2["touching"]
