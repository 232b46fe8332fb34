"""Steric repulsion between non-neighbouring elements (flagenv.physics.contact,
issue 10 section 1): the barrier, the node–segment distance and its
derivatives, the continuous collision test, the quadrature at contact gaps,
and hairs that never cross in the FSI."""
import numpy as np
import pytest
from scipy.integrate import quad

from flagenv.physics import SwimmerParams
from flagenv.physics.contact import DELTA_PER_H, ContactModel, barrier, default_delta, point_segment
from flagenv.physics.fsi import FlexibleFSI
from flagenv.physics.kernels import FreeSpaceKernel
from flagenv.physics.quadrature import element_integrals

COARSE = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=3)


def test_barrier_is_C2_at_delta_and_diverges_at_contact():
    delta = 0.01
    b, b1, b2 = barrier(np.array([delta * (1 - 1e-7), delta, 2 * delta]), delta)
    assert np.all(np.abs(b) < 1e-15) and np.all(np.abs(b1) < 1e-8) and np.all(np.abs(b2) < 1e-5)
    d = delta * np.logspace(-8, -0.01, 50)
    b, b1, b2 = barrier(d, delta)
    assert np.all(b > 0) and np.all(b1 < 0) and np.all(b2 > 0)  # repulsive and convex
    assert b[0] > 1e3 * b[-1] and np.all(np.diff(b) < 0)
    h = 1e-6 * d
    fd1 = (barrier(d + h, delta)[0] - barrier(d - h, delta)[0]) / (2 * h)
    fd2 = (barrier(d + h, delta)[1] - barrier(d - h, delta)[1]) / (2 * h)
    assert np.allclose(fd1, b1, rtol=1e-6) and np.allclose(fd2, b2, rtol=1e-5)


@pytest.mark.parametrize("case", ["interior", "end_a", "end_b"])
def test_point_segment_derivatives_match_finite_differences(case):
    rng = np.random.default_rng(3)
    m = 50
    a = rng.normal(size=(m, 2))
    b = a + rng.normal(size=(m, 2))
    tau = {"interior": rng.uniform(0.1, 0.9, m), "end_a": rng.uniform(-1, -0.1, m), "end_b": rng.uniform(1.1, 2, m)}[case]
    e = b - a
    n = np.stack([-e[:, 1], e[:, 0]], axis=1)
    p = a + tau[:, None] * e + rng.uniform(0.05, 0.5, m)[:, None] * n
    d, g, H = point_segment(p, a, b)
    tc = np.clip(tau, 0, 1)
    assert np.allclose(d, np.hypot(*(p - a - tc[:, None] * e).T), rtol=1e-12)
    z = np.concatenate([p, a, b], axis=1)
    h = 1e-6
    for j in range(6):
        zp, zm = z.copy(), z.copy()
        zp[:, j] += h
        zm[:, j] -= h
        dp, gp, _ = point_segment(zp[:, :2], zp[:, 2:4], zp[:, 4:])
        dm, gm, _ = point_segment(zm[:, :2], zm[:, 2:4], zm[:, 4:])
        assert np.allclose((dp - dm) / (2 * h), g[:, j], atol=1e-7)
        assert np.allclose((gp - gm) / (2 * h), H[:, :, j], atol=1e-5 * (1 + np.abs(H).max()))


def test_contact_forces_and_tangent_are_consistent():
    """∂E/∂d from the energy by central differences, and the exact tangent
    (psd=False) from the forces, at a configuration with active pairs."""
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16)
    c = f.contact
    c.psd = False
    pos = f.pos.copy()
    hn = f.topo.hair_nodes
    # lay hair 1's upper side towards the flagellum element next to hair 2
    nf = f.topo.n_flag
    e = int(hn[2, 0, 0]) - 1  # the flagellum element (root − 1, root) of hair 2
    A, B = pos[f.topo.elems[e, 0]], pos[f.topo.elems[e, 1]]
    mid = 0.5 * (A + B)
    nrm = np.array([-(B - A)[1], (B - A)[0]]) / np.hypot(*(B - A))
    pos[hn[1, 0, -1]] = mid + 0.4 * c.delta * nrm
    pos[hn[1, 0, -2]] = mid + 0.3 * (B - A) + 0.9 * c.delta * nrm
    assert (c.distances(pos) < c.delta).sum() >= 2
    F, K, dmin = c.forces(pos, f.ndof)
    assert 0 < dmin < c.delta
    h = 1e-9
    for node in (hn[1, 0, -1], hn[1, 0, -2]):
        for comp in range(2):
            j = 3 * (node - nf) + comp
            pp, pm = pos.copy(), pos.copy()
            pp[node, comp] += h
            pm[node, comp] -= h
            assert (c.energy(pp) - c.energy(pm)) / (2 * h) == pytest.approx(F[j], rel=1e-5, abs=1e-9)
            col = (c.forces(pp, f.ndof)[0] - c.forces(pm, f.ndof)[0]) / (2 * h)
            assert np.allclose(col, K[:, j], rtol=1e-4, atol=1e-6 * np.abs(K).max())
    # the PSD projection keeps the force and gives a positive semi-definite tangent
    c.psd = True
    F2, K2, _ = c.forces(pos, f.ndof)
    assert np.array_equal(F, F2) and np.linalg.eigvalsh(0.5 * (K2 + K2.T)).min() > -1e-9 * np.abs(K2).max()


def test_first_contact_is_the_exact_crossing_time():
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16)
    c = f.contact
    pos = f.pos.copy()
    tip = f.topo.hair_nodes[1, 0, -1]
    # the pair's element and the distance of the tip from it
    k = np.nonzero(c.P == tip)[0]
    d = c.distances(pos)[k]
    j = k[np.argmin(d)]
    A, B = pos[c.A[j]] + c.Ashift[j], pos[c.B[j]] + c.Bshift[j]
    target = 0.5 * (A + B)
    dpos = np.zeros_like(pos)
    dpos[tip] = 2.0 * (target - pos[tip])  # reaches the element's midpoint at α = 1/2
    assert c.first_contact(pos, dpos) == pytest.approx(0.5, rel=1e-9)
    assert c.safe_step(pos, dpos) == pytest.approx(0.4, rel=1e-9)
    dpos[tip] = 0.3 * (target - pos[tip])  # stops short
    assert c.first_contact(pos, dpos) == np.inf and c.safe_step(pos, dpos) == 1.0


def test_pairs_exclude_neighbours_and_own_hair():
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16)
    c = f.contact
    E = f.topo.elems
    assert np.all((E[c.elem, 0] != c.P) & (E[c.elem, 1] != c.P))
    nf = f.topo.n_flag
    assert np.all((c.P >= nf) | (c.elem >= E.shape[0] - f.he_a.size))  # flagellum vs flagellum never
    assert c.delta == pytest.approx(max(DELTA_PER_H * COARSE.H, 0.4 / 32)) == default_delta(COARSE)
    assert default_delta(COARSE.replace(n_per_wavelength=64)) == pytest.approx(DELTA_PER_H * COARSE.H)
    # straight hairs at every phase: no pair is active
    for t in np.linspace(0, 1, 9):
        assert c.distances(f.rigid_positions(t)).min() > c.delta


@pytest.mark.parametrize("gap_per_delta", [1.0, 0.4, 0.1])
def test_quadrature_at_the_contact_gap(gap_per_delta):
    """A target at gap δ (and below, where the barrier holds floppy hairs)
    from a flagellum-sized element, against an adaptive reference integral."""
    delta = DELTA_PER_H * 0.125
    L = 1 / 64  # the default flagellum element [λ]
    a, b = np.array([0.0, 0.0]), np.array([L, 0.0])
    target = np.array([0.37 * L, gap_per_delta * delta])
    J, stats = element_integrals(target[None], np.array([-1]), a[None], b[None], np.array([[0, 1]]), FreeSpaceKernel())
    assert stats["near"] == 1
    kern = FreeSpaceKernel()
    ref = np.zeros((2, 3))
    for slot, N in enumerate((lambda s: 1 - s, lambda s: s)):
        for comp in range(3):
            def fn(s):
                dd = target - (a + s * (b - a))
                return kern.evaluate(np.array(dd[0]), np.array(dd[1]))[comp] * N(s) * L
            ref[slot, comp] = quad(fn, 0, 1, points=[0.37], limit=500, epsabs=1e-15, epsrel=1e-13)[0]
    assert np.allclose(J[0, 0], ref, rtol=1e-7, atol=1e-7 * np.abs(ref).max())


def _full_sweep(c, pos, ndof):
    """The barrier's force and tangent summed over every candidate pair,
    written out here without the neighbour list."""
    F, K = np.zeros(ndof), np.zeros((ndof, ndof))
    d = c.distances(pos)
    for k in np.nonzero(d < c.delta)[0]:
        p = pos[c.P[k]][None]
        a = (pos[c.A[k]] + c.Ashift[k])[None]
        b = (pos[c.B[k]] + c.Bshift[k])[None]
        dk, g, H = point_segment(p, a, b)
        _, b1, b2 = barrier(dk, c.delta)
        wk = c.kappa * c.w[c.P[k]]
        f = wk * b1[0] * g[0]
        Kp = wk * b2[0] * np.outer(g[0], g[0]) + wk * b1[0] * H[0]
        lam, V = np.linalg.eigh(Kp)
        Kp = (V * np.maximum(lam, 0.0)) @ V.T
        for i, di in enumerate(c.dofs[k]):
            if di < 0:
                continue
            F[di] += f[i]
            for j, dj in enumerate(c.dofs[k]):
                if dj >= 0:
                    K[di, dj] += Kp[i, j]
    return F, K, float(d.min())


def test_neighbour_list_gives_the_full_sweep():
    """The neighbour list (module docstring) may leave pairs out only when
    they provably cannot act: forces, tangent, smallest gap and the
    collision time equal a sweep over all pairs, as the hairs move by more
    than the list's skin (so it is rebuilt) and by less (so it is reused)."""
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16)
    c = f.contact
    rng = np.random.default_rng(7)
    pos0 = f.pos.copy()
    hn = f.topo.hair_nodes
    e = int(hn[2, 0, 0]) - 1
    A, B = pos0[f.topo.elems[e, 0]], pos0[f.topo.elems[e, 1]]
    nrm = np.array([-(B - A)[1], (B - A)[0]]) / np.hypot(*(B - A))
    pos0[hn[1, 0, -1]] = 0.5 * (A + B) + 0.4 * c.delta * nrm  # one pair inside δ
    rebuilds = c.nrebuild
    for scale in (0.0, 0.2 * c.skin, 0.45 * c.skin, 3.0 * c.skin, 0.1 * c.skin):
        pos = pos0.copy()
        pos[f.topo.n_flag:] += scale * rng.uniform(-1, 1, size=(pos.shape[0] - f.topo.n_flag, 2)) / np.sqrt(2)
        F, K, dmin = c.forces(pos, f.ndof)
        F_ref, K_ref, dmin_ref = _full_sweep(c, pos, f.ndof)
        assert np.allclose(F, F_ref, rtol=1e-12, atol=1e-12 * np.abs(F_ref).max(initial=1.0))
        assert np.allclose(K, K_ref, rtol=1e-10, atol=1e-10 * np.abs(K_ref).max(initial=1.0))
        assert dmin == dmin_ref
        for g in (0.5 * dmin_ref, dmin_ref, 1.5 * dmin_ref, 0.0):  # the cheap bound decides as the sweep does
            assert c.gap_at_least(pos, g) == (dmin_ref >= g)
        dpos = np.zeros_like(pos)
        tip = hn[1, 0, -1]
        dpos[tip] = 3.0 * (0.5 * (A + B) - pos[tip])
        c_near = c.first_contact(pos, dpos)
        c._ref_pos = None  # a list built from scratch sees every pair ...
        skin, c.skin = c.skin, np.inf  # ... and never drops one: the full test
        c._ref_d = np.zeros(c.n_pairs)
        c._ref_pos = pos.copy()
        assert c.first_contact(pos, dpos) == c_near
        c.skin, c._ref_pos = skin, None
    assert c.nrebuild > rebuilds


def test_compiled_full_sweep_matches_numpy_reference():
    """The neighbour list's rebuild (every pair's distance) runs compiled;
    it equals the numpy form to round-off, on a deformed configuration."""
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=16)
    c = f.contact
    rng = np.random.default_rng(3)
    pos = f.pos.copy()
    pos[f.topo.n_flag:] += 0.3 * COARSE.H * rng.uniform(-1, 1, size=(pos.shape[0] - f.topo.n_flag, 2))
    d_c, d_np = c._distances(pos, None), c._distances(pos, None, compiled=False)
    assert d_c.shape == (c.n_pairs,) and c.n_pairs > 100
    assert np.allclose(d_c, d_np, rtol=1e-13, atol=1e-15)
