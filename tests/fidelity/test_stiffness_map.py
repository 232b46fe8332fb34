"""The steady-gait table over (H, Fm) (flagenv/fidelity/stiffness_map.py): the
Dask builder's resume (counting solver calls), a node against the FSI,
interpolation in ln Fm, refusal outside the grid and provenance, on a tiny
grid with a coarse mesh (16 elements/λ, 3 per hair, Nm = 8, 16 steps/beat)."""
import json
import math

import numpy as np
import pytest

from flagenv.fidelity import stiffness_map as SM
from flagenv.fidelity.surrogate import OutOfGridError, phase_weights

from .test_channel_map import client  # noqa: F401  (the in-process Dask cluster fixture)

FIXED = dict(A=0.05, L=1.0, Nm=8, mode="paper", domain="finite", n_per_wavelength=16, phases=16, log_length=10.0,
             n_per_hair=3, fsi={})
GRID = {"H": (0.0, 0.125, 2), "Fm": (0.05, 0.2, 2)}  # H = 0 (one smooth node) and 2 x 2 flexible nodes


@pytest.fixture(scope="module")
def built(client, tmp_path_factory):
    store = tmp_path_factory.mktemp("smap") / "points.jsonl"
    c0 = SM.SOLVER_CALLS
    part, st1 = SM.build_stiffness_map(grid=GRID, fixed=FIXED, store=store, client=client, progress=False,
                                       max_points=2)
    c1 = SM.SOLVER_CALLS
    table, st2 = SM.build_stiffness_map(grid=GRID, fixed=FIXED, store=store, client=client, progress=False,
                                        build_command="pytest")
    c2 = SM.SOLVER_CALLS
    return part, table, (st1, st2), (c1 - c0, c2 - c1), store


def test_nodes_cover_the_grid_with_one_smooth_node():
    pts = SM.node_points(SM.make_axes(GRID))
    assert pts[0] == {"H": 0.0, "Fm": 0.0} and len(pts) == 1 + 2
    ax = SM.make_axes({"H": (0.0, 0.1, 3), "Fm": (0.01, 10.0, 4)})
    np.testing.assert_allclose(ax["Fm"], [0.01, 0.1, 1.0, 10.0])  # geometric
    with pytest.raises(ValueError, match="positive"):
        SM.make_axes({"H": (0.0, 0.1, 3), "Fm": [0.0, 1.0]})


def test_interrupted_build_resumes_without_recomputing(built, client):
    part, table, (st1, st2), (c1, c2), store = built
    n = st2["nodes"]
    assert part is None and st1["computed"] == 2 and c1 == 2
    assert n == 3 and st2["reused"] == 2 and st2["computed"] == n - 2 and c2 == n - 2
    lines = store.read_text().splitlines()
    assert json.loads(lines[0])["format"] == SM.STORE_FORMAT and len(lines) == 1 + n
    calls = SM.SOLVER_CALLS
    again, st3 = SM.build_stiffness_map(grid=GRID, fixed=FIXED, store=store, client=client, progress=False)
    assert SM.SOLVER_CALLS == calls and st3["computed"] == 0
    np.testing.assert_array_equal(again.data["U_t"], table.data["U_t"])
    with pytest.raises(ValueError, match="other parameters"):
        SM.build_stiffness_map(grid=GRID, fixed={**FIXED, "Nm": 4}, store=store, client=client, progress=False)


def test_node_is_the_settled_fsi_cycle(built):
    """A node's cycle average is the periodic FSI gait's (fsi_cache), and the
    beat after the settled state repeats it."""
    from flagenv.physics.fsi_cache import settled_state

    table = built[1]
    st, info = settled_state(SM._params(FIXED, 0.125), 0.2, 16)
    s = table.cycle(H=0.125, Fm=0.2)
    assert s["U"] == pytest.approx(info["U"], rel=1e-6, abs=1e-9)
    assert s["power"] == pytest.approx(info["power"], rel=1e-6)
    # stiffer hairs swim further in +x at H = 1/8
    assert table.cycle(H=0.125, Fm=0.05)["U"] > s["U"]
    # the smooth row does not depend on Fm and swims -x
    np.testing.assert_array_equal(table.data["U_t"][0, 0], table.data["U_t"][0, 1])
    assert table.cycle(H=0.0, Fm=0.1)["U"] < 0


def test_interpolation_is_linear_in_ln_Fm(built):
    table = built[1]
    a, b = table.cycle(H=0.125, Fm=0.05)["U"], table.cycle(H=0.125, Fm=0.2)["U"]
    assert table.cycle(H=0.125, Fm=0.1)["U"] == pytest.approx(0.5 * (a + b), rel=1e-12)  # geometric midpoint
    w = phase_weights(table.phases, 0.25, 0.5)
    fast = table.projected("U_t", w)
    for H, F in ((0.0, 0.05), (0.07, 0.1), (0.125, 0.2), (0.1, 0.13)):
        ref = float(table.interpolate("U_t", H=H, Fm=F) @ w)
        assert fast(H, math.log(F)) == pytest.approx(ref, rel=1e-12, abs=1e-15)
        assert fast.batch(np.array([H]), np.log([F]))[0] == pytest.approx(ref, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("point", [{"H": 0.13, "Fm": 0.1}, {"H": 0.1, "Fm": 0.3}, {"H": 0.1, "Fm": 0.01},
                                   {"H": 0.1, "Fm": float("nan")}])
def test_refuses_outside_its_grid(built, point):
    table = built[1]
    with pytest.raises(OutOfGridError, match="outside"):
        table.cycle(**point)
    fast = table.projected("U_t", np.full(table.phases, 1.0 / table.phases))
    with pytest.raises(OutOfGridError, match="outside"):
        fast(point["H"], math.log(point["Fm"]))
    with pytest.raises(OutOfGridError, match="outside"):
        fast.batch(np.array([0.1, point["H"]]), np.log([0.1, point["Fm"]]))


def test_an_end_of_the_Fm_axis_survives_its_logarithm():
    """Callers hold Fm as ln Fm, and exp(ln F) can round past the axis end
    (exp(ln 10) = 10.000000000000002); that is the end, while a point a
    part in 1e9 beyond it is still refused.  On the shipped map (0.01..10)."""
    table = SM.load_default()
    for F in table.bounds("Fm"):
        back = math.exp(math.log(F))
        np.testing.assert_array_equal(table.interpolate("U_t", H=0.1, Fm=back), table.interpolate("U_t", H=0.1, Fm=F))
    F1 = table.bounds("Fm")[1]
    with pytest.raises(OutOfGridError, match="outside"):
        table.interpolate("U_t", H=0.1, Fm=F1 * (1 + 1e-9))
    assert math.exp(math.log(F1)) > F1  # the rounding in question


def test_provenance_and_round_trip(built, tmp_path):
    table = built[1]
    p = table.provenance
    for k in ("source_fidelity", "source_solver", "resolution", "grid", "package_version", "git_commit",
              "build_command", "built_utc", "interpolation", "settle", "package_tree_clean"):
        assert k in p, k
    assert p["source_fidelity"] == "fsi" and p["build_command"] == "pytest"
    assert p["grid"]["Fm"]["spacing"] == "geometric" and p["resolution"]["steps_per_cycle"] == 16
    path = tmp_path / "s.json"
    table.save(path)
    t2 = SM.StiffnessMap.load(path)
    np.testing.assert_array_equal(t2.data["power_t"], table.data["power_t"])
    with pytest.raises(ValueError, match="format"):
        SM.StiffnessMap.load(SM.DATA_DIR / "surrogate_rigid_H.json")


def test_missing_map_names_the_build_command(tmp_path):
    with pytest.raises(FileNotFoundError, match="build_stiffness_map.py"):
        SM.StiffnessMap.load(tmp_path / "none.json")
