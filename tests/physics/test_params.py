import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flagenv.physics import NearContactError, RigidBEM, SwimmerParams
from flagenv.physics.geometry import body_state, build_topology, find_crossing
from flagenv.physics.params import required_n_per_hair


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"A": 0.0}, "A"),
        ({"A": -0.1}, "A"),
        ({"A": math.nan}, "A"),
        ({"L": 0.0}, "L"),
        ({"L": math.inf}, "L"),
        ({"H": -0.01}, "H"),
        ({"H": 1e-300, "Nm": 4}, "H"),
        ({"Nm": -1}, "Nm"),
        ({"Nm": 2.5}, "Nm"),
        ({"mode": "swim"}, "mode"),
        ({"domain": "channel"}, "domain"),
        ({"phases": 0}, "phases"),
        ({"n_per_wavelength": 2}, "n_per_wavelength"),
        ({"n_per_hair": 0}, "n_per_hair"),
        ({"log_length": 0.4}, "log_length"),
        ({"A": 0.2, "n_per_wavelength": 16}, "n_per_wavelength"),  # too coarse for the amplitude
        ({"domain": "periodic", "L": 1.5}, "L"),
        ({"H": 0.1, "Nm": 1, "L": 0.5}, "Nm"),
    ],
)
def test_bad_input_names_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        SwimmerParams(**kwargs)


def test_hairs_without_a_density_are_refused_not_read_as_smooth():
    with pytest.raises(ValueError, match=r"H=0\.125 with Nm=0.*Nm in \[1, 256\]"):
        SwimmerParams(H=0.125)  # Nm defaults to 0
    assert not SwimmerParams(H=0.0, Nm=16).has_hairs  # H = 0 is smooth whatever Nm
    assert SwimmerParams(H=0.125, Nm=16).smooth().Nm == 0


def test_hair_resolution_is_checked_by_the_interacting_solver():
    p = SwimmerParams(H=0.3, Nm=16, n_per_hair=4)
    with pytest.raises(ValueError, match="n_per_hair"):
        RigidBEM(p)


def test_numpy_scalars_are_accepted_and_normalised():
    p = SwimmerParams(A=np.float32(0.05), Nm=np.int64(8), H=np.float64(0.1))
    assert type(p.Nm) is int and type(p.A) is float


def test_crossing_hairs_are_refused():
    p = SwimmerParams(A=0.2, L=1, H=0.3, Nm=32, n_per_wavelength=64, n_per_hair=16, phases=2)
    topo = build_topology(p)
    pos, _ = body_state(p, topo, 0.0)
    assert find_crossing(topo, pos) == find_crossing(topo, pos, backend="numpy") is not None
    with pytest.raises(NearContactError, match="intersect"):
        RigidBEM(p).cycle()


def test_mesh_has_roots_at_hair_positions():
    p = SwimmerParams(H=0.1, Nm=16, L=1.0)
    topo = build_topology(p)
    assert topo.hair_nodes.shape == (16, 2, p.n_per_hair + 1)
    assert np.allclose(topo.X[topo.hair_roots], (np.arange(16) + 0.5) / 16)
    h = np.diff(topo.X)
    assert h.max() <= 1.0 / p.n_per_wavelength + 1e-12 and h.min() > 0.4 / p.n_per_wavelength


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    A=st.floats(0.005, 0.2),
    L=st.sampled_from([1.0, 1.5, 2.0]),
    H=st.one_of(st.just(0.0), st.floats(1e-3, 0.3)),
    Nm=st.integers(1, 32),
    mode=st.sampled_from(["paper", "free"]),
    domain=st.sampled_from(["finite", "periodic"]),
)
def test_valid_box_gives_finite_results_or_a_clear_error(A, L, H, Nm, mode, domain):
    if domain == "periodic":
        L = round(L) or 1.0
    n = max(32, 2 * Nm, math.ceil(4 * A * (2 * math.pi) ** 2))
    nh = max(2, required_n_per_hair(H, Nm))
    p = SwimmerParams(A=A, L=L, H=H, Nm=Nm, mode=mode, domain=domain, n_per_wavelength=n, n_per_hair=nh, phases=2)
    try:
        res = RigidBEM(p).cycle()
    except NearContactError as exc:
        assert "intersect" in str(exc) or "near-contact" in str(exc)
        return
    vals = [res.U, res.V, res.Omega, res.power]
    assert all(math.isfinite(v) for v in vals)
    assert res.power > 0
