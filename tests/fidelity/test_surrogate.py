"""The shipped cycle surrogate (flagenv/fidelity/surrogate.py) against its source solver."""
import numpy as np
import pytest

from flagenv.fidelity import surrogate as S
from flagenv.physics import RigidBEM


@pytest.fixture(scope="module")
def table():
    return S.load_default()


def test_provenance(table):
    p = table.provenance
    assert p["source_fidelity"] == "bem"
    for k in ("resolution", "grid", "package_version", "built_utc", "git_commit", "validation"):
        assert k in p
    assert p["validation"]["max_rel_err_U"] < 0.02 and p["validation"]["max_rel_err_power"] < 0.02
    assert table.fixed["Nm"] == 16 and table.fixed["A"] == 0.05 and table.phases == 16
    assert list(table.axes) == ["H"]


def _err(sur, ref, U_smooth):
    return abs(sur["U"] - ref.U) / max(abs(ref.U), 0.1 * abs(U_smooth)), abs(sur["power"] - ref.power) / ref.power


def test_grid_node_reproduces_solver(table):
    H = float(table.axes["H"][40])
    ref = RigidBEM(table.source_params(H=H)).cycle()
    s = table.cycle(H=H)
    assert s["U"] == pytest.approx(ref.U, rel=1e-12)
    np.testing.assert_allclose(s["U_t"], ref.U_t, rtol=1e-12, atol=1e-15)


def _random_points(table, n, seed):
    lo, hi = table.bounds("H")
    return np.random.default_rng(seed).uniform(lo, hi, n)


@pytest.mark.parametrize("H", list(_random_points(S.load_default(), 2, 0)))
def test_random_points_within_2_percent(table, H):
    U_smooth = table.cycle(H=0.0)["U"]
    eU, eP = _err(table.cycle(H=float(H)), RigidBEM(table.source_params(H=float(H))).cycle(), U_smooth)
    assert eU < 0.02 and eP < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("H", list(_random_points(S.load_default(), 20, 1)))
def test_many_random_points_within_2_percent(table, H):
    U_smooth = table.cycle(H=0.0)["U"]
    eU, eP = _err(table.cycle(H=float(H)), RigidBEM(table.source_params(H=float(H))).cycle(), U_smooth)
    assert eU < 0.02 and eP < 0.02


@pytest.mark.parametrize("H", [-0.01, 0.3, float("nan")])
def test_outside_grid_raises(table, H):
    with pytest.raises(S.OutOfGridError, match="outside"):
        table.cycle(H=H)
    t1 = table.projected_1d("U_t", np.full(16, 1 / 16))
    with pytest.raises(S.OutOfGridError):
        t1(H)
    with pytest.raises(S.OutOfGridError):
        t1.batch(np.array([0.1, H]))


def test_fallback_to_solver_outside_grid(table):
    out = table.cycle(H=0.26, fallback=True)
    assert out["source"] == "bem" and out["U"] > 0.1


def test_missing_axis_raises(table):
    with pytest.raises(S.OutOfGridError, match="Fm"):
        table.cycle(H=0.1, Fm=2.0)
    assert table.cycle(H=0.1, Fm=0.0)["U"] == table.cycle(H=0.1)["U"]  # Fm = 0 is what a rigid table holds


def test_table1d_scalar_equals_batch(table):
    w = S.phase_weights(16, 0.3, 0.25)
    t1 = table.projected_1d("power_t", w)
    H = np.linspace(0, 0.25, 97)
    np.testing.assert_array_equal(t1.batch(H), [t1(float(h)) for h in H])
    np.testing.assert_allclose(t1.batch(H), table.interpolate("power_t", H=H) @ w, rtol=1e-12)


def test_phase_weights_integrate_trig_polynomials_exactly():
    n = 16
    tj = np.arange(n) / n
    f = lambda t: 0.3 + np.cos(2 * np.pi * 2 * t) - 0.5 * np.sin(2 * np.pi * 5 * t + 0.2)  # noqa: E731
    F = lambda t: 0.3 * t + np.sin(4 * np.pi * t) / (4 * np.pi) + 0.5 * np.cos(10 * np.pi * t + 0.2) / (10 * np.pi)  # noqa: E731
    for t0, dt in [(0.0, 0.25), (0.13, 0.4), (0.9, 0.3), (0.5, 1.7)]:
        w = S.phase_weights(n, t0, dt)
        assert w @ f(tj) == pytest.approx((F(t0 + dt) - F(t0)) / dt, rel=1e-12, abs=1e-14)
    np.testing.assert_array_equal(S.phase_weights(n, 0.37, 2.0), np.full(n, 1 / n))
    quarters = sum(S.phase_weights(n, j / 4, 0.25) for j in range(4)) / 4
    np.testing.assert_allclose(quarters, np.full(n, 1 / n), atol=1e-15)
    with pytest.raises(ValueError):
        S.phase_weights(n, 0.0, 0.0)


def test_save_load_round_trip(tmp_path, table):
    p = tmp_path / "t.json"
    table.save(p)
    t2 = S.CycleSurrogate.load(p)
    np.testing.assert_array_equal(t2.data["U_t"], table.data["U_t"])
    assert t2.provenance == table.provenance


def test_surrogate_imports_without_gymnasium():
    import subprocess
    import sys

    code = ("import sys\n"
            "class B:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] == 'gymnasium': raise ImportError(name)\n"
            "sys.meta_path.insert(0, B())\n"
            "import flagenv.fidelity.surrogate as s\n"
            "print(s.load_default().cycle(H=0.1)['U'] > 0)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "True"
