"""Single-layer boundary integrals over straight elements with linearly
interpolated tractions (paper Eq. (A10)).

For a target x_i and an element e from node a to node b (length L_e,
y(ξ) = a + ξ (b - a), shape functions N_a = 1 - ξ, N_b = ξ) we need

    J_e,a(x_i) = ∫_0^1 G(x_i - y(ξ)) N_a(ξ) L_e dξ ,   and the same with N_b.

Three kinds of pair (BRIEF, "Fluid"):

* touching: x_i is an end node of e.  Then R = ξ L_e e_t along the element,
  R_i R_j / R² = t_i t_j is constant, and the log integrates in closed form:
      ∫_0^1 (1-ξ) ln(ξ L_e) dξ = ½ ln L_e - 3/4,
      ∫_0^1  ξ    ln(ξ L_e) dξ = ½ ln L_e - 1/4,
  with ξ measured from the touched node.  A periodic kernel's regular part is
  added by Gauss quadrature.
* near (distance d < ``FAR_RATIO`` · L_e): composite Gauss-Legendre, the
  element cut into m panels with d / (L_e/m) >= ``PANEL_RATIO``.  Below
  ``MIN_RATIO`` the integral is not trusted and ``NearContactError`` is raised.
* regular: ``N_FAR`` point Gauss-Legendre.

The error of n-point Gauss for an analytic integrand whose nearest singularity
sits at distance d from a panel of half-length h decays like ρ^(-2n) with
ρ = d/h + sqrt((d/h)² + 1); the thresholds below keep it under ~1e-7.
"""
from __future__ import annotations

import functools

import numpy as np
import scipy.sparse as sp

from .errors import NearContactError

N_FAR = 4  # Gauss points for well-separated pairs (d >= FAR_RATIO L_e): ρ ≈ 8.1, error ~1e-7
FAR_RATIO = 2.0
N_NEAR = 8  # points per panel of a near pair: ρ >= 2.4 at PANEL_RATIO, error ~1e-6
PANEL_RATIO = 0.5
N_TOUCH = 4  # points for the smooth regular part on touching elements
MIN_RATIO = 2e-3  # d / L_e below which near-singular quadrature is refused
PARALLEL_MIN_PAIRS = 25_000  # target-element pairs from which the compiled assembly runs on all threads

_INV_4PI = 1.0 / (4.0 * np.pi)


@functools.lru_cache(maxsize=None)
def _gauss01_cached(n: int):
    x, w = np.polynomial.legendre.leggauss(n)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


def gauss01(n: int):
    """n-point Gauss-Legendre nodes and weights on [0, 1] (cached, read-only)."""
    return _gauss01_cached(int(n))


def composite_gauss01(n: int, panels: int):
    x, w = gauss01(n)
    offs = np.arange(panels)[:, None]
    return ((offs + x[None, :]) / panels).ravel(), np.tile(w / panels, panels)


def _integrate(kernel, tx, ty, ax, ay, bx, by, le, xi, w, part="full"):
    """Gauss sums for pairs (broadcast arrays tx.. of equal shape S) with rule
    (xi, w) on [0, 1].  Returns an array of shape S + (2, 3): shape function
    (N_a, N_b) × component (xx, xy, yy), already multiplied by L_e."""
    px = ax[..., None] + xi * (bx - ax)[..., None]
    py = ay[..., None] + xi * (by - ay)[..., None]
    dx = tx[..., None] - px
    dy = ty[..., None] - py
    if part == "regular":
        comps = kernel.regular_part(dx, dy)
    else:
        comps = kernel.evaluate(dx, dy)
    wa = w * (1.0 - xi)
    wb = w * xi
    out = np.empty(tx.shape + (2, 3))
    for c, kc in enumerate(comps):
        out[..., 0, c] = kc @ wa
        out[..., 1, c] = kc @ wb
    out *= le[..., None, None]
    return out


def segment_distance(tx, ty, ax, ay, bx, by):
    """Distance from points to segments (broadcast)."""
    ex, ey = bx - ax, by - ay
    l2 = ex * ex + ey * ey
    tau = np.clip(((tx - ax) * ex + (ty - ay) * ey) / l2, 0.0, 1.0)
    qx = tx - ax - tau * ex
    qy = ty - ay - tau * ey
    return np.sqrt(qx * qx + qy * qy)


def element_integrals(targets, target_nodes, a, b, elems, kernel, *, context: str = "geometry"):
    """All J_e,a(x_i) for targets × elements.

    Args:
        targets: (T, 2) points [λ].
        target_nodes: (T,) node id of each target, or -1 for a field point.
        a, b: (M, 2) element start and end points [λ] (periodic wrap applied).
        elems: (M, 2) node ids of the element ends.
        kernel: a kernel from ``flagenv.physics.kernels``.
    Returns:
        J: (T, M, 2, 3) integrals of 4πμ G times the shape functions.
        stats: dict with the counts of touching, near and far pairs.
    """
    T, M = targets.shape[0], a.shape[0]
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    le = np.hypot(bx - ax, by - ay)
    if np.any(le <= 0):
        raise NearContactError(f"{context}: an element has zero length")
    tx = np.broadcast_to(targets[:, 0:1], (T, M))
    ty = np.broadcast_to(targets[:, 1:2], (T, M))
    if kernel.period is not None:
        mid = 0.5 * (ax + bx)
        tx = mid[None, :] + kernel.wrap(tx - mid[None, :])
    axb, ayb = np.broadcast_to(ax, (T, M)), np.broadcast_to(ay, (T, M))
    bxb, byb = np.broadcast_to(bx, (T, M)), np.broadcast_to(by, (T, M))
    leb = np.broadcast_to(le, (T, M))

    xi, w = gauss01(N_FAR)
    J = _integrate(kernel, tx, ty, axb, ayb, bxb, byb, leb, xi, w)

    tn = np.asarray(target_nodes)[:, None]
    touch_a = elems[None, :, 0] == tn
    touch_b = elems[None, :, 1] == tn
    touch = touch_a | touch_b
    dist = segment_distance(tx, ty, axb, ayb, bxb, byb)
    ratio = dist / leb
    near = (ratio < FAR_RATIO) & ~touch
    stats = {"touching": int(touch.sum()), "near": int(near.sum()), "far": int(T * M - touch.sum() - near.sum())}

    if near.any():
        ii, ee = np.nonzero(near)
        r = ratio[ii, ee]
        if r.min() < MIN_RATIO:
            k = int(np.argmin(r))
            raise NearContactError(
                f"{context}: a target at {targets[ii[k]].round(5).tolist()} lies {dist[ii[k], ee[k]]:.3g} λ from "
                f"element {int(ee[k])} of length {le[ee[k]]:.3g} λ (ratio {r[k]:.2g} < {MIN_RATIO}); "
                "near-contact below the quadrature's reach"
            )
        panels = 2 ** np.maximum(0, np.ceil(np.log2(PANEL_RATIO / r))).astype(int)
        for m in np.unique(panels):
            sel = panels == m
            i_s, e_s = ii[sel], ee[sel]
            xi_m, w_m = composite_gauss01(N_NEAR, int(m))
            J[i_s, e_s] = _integrate(
                kernel, tx[i_s, e_s], ty[i_s, e_s], ax[e_s], ay[e_s], bx[e_s], by[e_s], le[e_s], xi_m, w_m
            )

    if touch.any():
        ii, ee = np.nonzero(touch)
        L = le[ee]
        ex, ey = (bx[ee] - ax[ee]) / L, (by[ee] - ay[ee]) / L
        logL = np.log(L)
        near_int = L * (-0.5 * logL + 0.75)  # ∫ N_touched (-ln R) ds
        far_int = L * (-0.5 * logL + 0.25)  # ∫ N_other (-ln R) ds
        half = 0.5 * L
        at_a = touch_a[ii, ee]
        la = np.where(at_a, near_int, far_int)
        lb = np.where(at_a, far_int, near_int)
        Jt = np.empty((ii.size, 2, 3))
        for slot, lg in ((0, la), (1, lb)):
            Jt[:, slot, 0] = lg + half * ex * ex
            Jt[:, slot, 1] = half * ex * ey
            Jt[:, slot, 2] = lg + half * ey * ey
        if kernel.period is not None:
            xi_t, w_t = gauss01(N_TOUCH)
            Jt += _integrate(
                kernel, tx[ii, ee], ty[ii, ee], ax[ee], ay[ee], bx[ee], by[ee], L, xi_t, w_t, part="regular"
            )
        J[ii, ee] = Jt
    return J, stats


def assemble(J, elems, n_nodes):
    """Scatter element integrals into the dense single-layer matrix
    G (2T × 2N) with u(x_i) = G t, t ordered [t_0x, t_0y, t_1x, ...]."""
    T, M = J.shape[:2]
    rows = np.arange(M)
    inc_a = sp.csr_matrix((np.ones(M), (rows, elems[:, 0])), shape=(M, n_nodes))
    inc_b = sp.csr_matrix((np.ones(M), (rows, elems[:, 1])), shape=(M, n_nodes))
    G = np.empty((2 * T, 2 * n_nodes))
    blocks = []
    for c in range(3):
        blocks.append((inc_a.T @ J[:, :, 0, c].T + inc_b.T @ J[:, :, 1, c].T).T)
    G[0::2, 0::2] = blocks[0]
    G[0::2, 1::2] = blocks[1]
    G[1::2, 0::2] = blocks[1]
    G[1::2, 1::2] = blocks[2]
    G *= _INV_4PI
    return G


def _numba_available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:  # pragma: no cover - numba is a core dependency
        return False
    return True


BACKEND = "numba" if _numba_available() else "numpy"


def _flat_rows(X: np.ndarray):
    """(flat, ld): a 1-D view of the float64 matrix X (rows contiguous, row
    stride ld elements: X[r, c] = flat[r * ld + c]), e.g. a block of a
    C-ordered system matrix."""
    if X.dtype != np.float64 or X.ndim != 2 or X.strides[1] != 8 or X.strides[0] % 8:
        raise ValueError("reuse: G_old and out must be float64 matrices with contiguous rows")
    ld = X.strides[0] // 8
    size = (X.shape[0] - 1) * ld + X.shape[1]
    return np.lib.stride_tricks.as_strided(X, shape=(size,), strides=(8,), writeable=X.flags.writeable), ld


def single_layer_matrix(targets, target_nodes, a, b, elems, n_nodes, kernel, *, backend=None, context="geometry",
                        log_length: float = 1.0, reuse=None):
    """Dense single-layer matrix G (2T × 2N), u(x_i) = G t, by the rules in
    the module docstring.  ``backend`` is "numba" (compiled, fused scatter) or
    "numpy" (the vectorised reference); both give the same numbers.

    ``log_length`` ℓ [λ] turns -ln R into -ln(R/ℓ): it adds ln(ℓ) ∫N_j ds to
    the diagonal blocks of every column (free space only; see
    ``SwimmerParams.log_length``).

    ``reuse`` = (G_old, row_src, col_src, dirty_elems, out) copies the
    entries of an earlier, translated geometry instead of integrating them
    (``assembly_reuse``), writing G into ``out`` (2T × 2N, may be a view;
    not G_old's memory); numba backend only.  The stats then count the
    integrated pairs.

    Returns (G, stats) with stats the counts of touching / near / far pairs.
    """
    backend = backend or BACKEND
    le = np.hypot(*(b - a).T)
    log_shift = 0.0 if kernel.period is not None or log_length == 1.0 else float(np.log(log_length))
    w_nodes = 0.5 * (np.bincount(elems[:, 0], le, n_nodes) + np.bincount(elems[:, 1], le, n_nodes))
    if backend == "numpy":
        J, stats = element_integrals(targets, target_nodes, a, b, elems, kernel, context=context)
        G = assemble(J, elems, n_nodes)
        if log_shift:
            G[0::2, 0::2] += (log_shift * _INV_4PI) * w_nodes[None, :]
            G[1::2, 1::2] += (log_shift * _INV_4PI) * w_nodes[None, :]
        return G, stats
    if backend != "numba":
        raise ValueError(f"backend={backend!r} is not one of ('numba', 'numpy')")
    import numba

    from ._assembly_numba import assemble_numba, assemble_numba_update

    # Threads pay off only for large matrices: below PARALLEL_MIN_PAIRS the
    # spin-up and the spinning OpenMP workers cost more than they save (FSI
    # scene, 129 nodes: 7.3 ms per step serial vs 9.7 ms parallel; reference
    # scene, 193 nodes: 4.1 ms per phase parallel vs 5.3 ms serial).
    numba.set_num_threads(1 if targets.shape[0] * a.shape[0] < PARALLEL_MIN_PAIRS else numba.config.NUMBA_NUM_THREADS)
    if np.any(le <= 0):
        raise NearContactError(f"{context}: an element has zero length")
    xf, wf = gauss01(N_FAR)
    xn, wn = gauss01(N_NEAR)
    xt, wt = gauss01(N_TOUCH)
    period = -1.0 if kernel.period is None else float(kernel.period)
    args = (
        np.ascontiguousarray(targets, dtype=float),
        np.ascontiguousarray(target_nodes, dtype=np.int64),
        np.ascontiguousarray(a, dtype=float),
        np.ascontiguousarray(b, dtype=float),
        np.ascontiguousarray(elems, dtype=np.int64),
        int(n_nodes),
        period,
        xf, wf, xn, wn, xt, wt,
        FAR_RATIO, PANEL_RATIO, MIN_RATIO, log_shift, w_nodes,
    )
    if reuse is None:
        G, worst, worst_e, counts = assemble_numba(*args)
    else:
        G_old, row_src, col_src, dirty, out = reuse
        shape = (2 * targets.shape[0], 2 * n_nodes)
        if G_old.shape != shape or out.shape != shape or np.shares_memory(G_old, out):
            raise ValueError(f"reuse: need G_old and out of shape {shape} in separate memory, got {G_old.shape}, "
                             f"{out.shape}")
        G = out
        (Gof, ldo), (Gf, ld) = _flat_rows(G_old), _flat_rows(out)
        worst, worst_e, counts = assemble_numba_update(
            *args, Gof, ldo, np.ascontiguousarray(row_src, dtype=np.int64),
            np.ascontiguousarray(col_src, dtype=np.int64), np.ascontiguousarray(dirty, dtype=np.int64), Gf, ld)
    if worst.size and worst.min() < MIN_RATIO:
        i = int(np.argmin(worst))
        e = int(worst_e[i])
        raise NearContactError(
            f"{context}: a target at {np.round(targets[i], 5).tolist()} lies {worst[i] * le[e]:.3g} λ from "
            f"element {e} of length {le[e]:.3g} λ (ratio {worst[i]:.2g} < {MIN_RATIO}); "
            "near-contact below the quadrature's reach"
        )
    tot = counts.sum(axis=0)
    return G, {"touching": int(tot[0]), "near": int(tot[1]), "far": int(tot[2])}
