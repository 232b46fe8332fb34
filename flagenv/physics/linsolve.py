"""A linear solver that reuses a factorisation: the LU of an earlier matrix
preconditions the solve of a new, nearby one.

A sequence of dense systems A_k x = b whose matrices change a little from one
to the next (the phases of a rigid beat, 1/32 T apart; the steps of an FSI)
need not pay one LU (≈ n³ flops) each.  ``ReusedLU`` keeps the LU factors P of
an earlier matrix and solves A_k x = b by right-preconditioned flexible GMRES
(FGMRES, Saad 1993): each iteration costs one product with A_k and one
triangular solve with P (≈ 4 n² flops, memory bound), and the Krylov space of
A_k P⁻¹, which is close to the identity while A_k is close to the factorised
matrix, converges in a few tens of iterations.  When a solve needs more than
``stale_iters`` iterations the kept factors have gone stale, and the next
``factorize`` factorises afresh.

Relabelled low-rank levels.  When the caller knows that the new matrix is an
earlier one with its indices relabelled, except in a few rows R and columns C
(a rigid phase against the phase before: ``bem.RigidBEM``'s reuse path),
A = Pπ A_prev Pπᵀ + U Vᵀ with U, V of rank |R| + |C|, and the Woodbury
formula turns the kept inverse of A_prev into that of A for |R| + |C|
triangular solves (one block, BLAS-3) and a small dense LU.  The levels stack
(each on an earlier one), so FGMRES on A converges in one or two iterations
for as long as ``max_depth`` levels, after which A is factorised afresh.

Tolerance.  FGMRES minimises the true residual ‖b − A x‖₂ over its Krylov
space; the solve stops at ‖b − A x‖₂ ≤ ``rtol`` ‖b‖₂ and the residual is then
recomputed from A (one extra product) and checked before the answer is
returned.  The difference from the LU path's answer x_LU, whose own residual
is at round-off (backward stable), is then bounded component by component:

    |x_i − x_LU,i| ≤ ‖A⁻ᵀ e_i‖₂ (‖b − A x‖₂ + ‖b − A x_LU‖₂),

and ``row_bound`` evaluates ‖A⁻ᵀ e_i‖₂ ‖b‖₂ rtol from a factorisation of A
(for a rigid phase: i = the swimming velocity U).

``precision="single"`` keeps the factors in float32: an LU of half the cost
and triangular solves of half the memory traffic; FGMRES (unlike plain GMRES)
tolerates the preconditioner's rounding, and the iterate and residual stay in
float64, so the tolerance is the same.  A fresh single-precision LU then
needs a few iterations on its own matrix too.

The FSI.  ``FlexibleFSI(linear="reuse")`` (or "auto" from
``FSI_REUSE_MIN_UNKNOWNS`` unknowns on) solves its Newton matrices with one
``ReusedLU`` (``fsi_linear_solver``: float32 factors, refreshed after a
solve of more than ``FSI_STALE_ITERS`` iterations), kept across Newton
iterations and steps; no relabelling is claimed (the hairs bend), so the
kept LU is a plain preconditioner.  The LU path already reuses one LU
within a step (Newton's chord iterations), so the reuse path saves the
step's one to three LUs and pays a few FGMRES iterations per Newton
solve: it pays only on big scenes (scripts/bench_scaling.py, docs/speed.md
"Big scenes").  G's own LU (a Newton slow start) goes through the same
solver, on a kept factorisation of its own shape.

Interface: that of ``fsi_newton.LinearSolver`` (``factorize(A, overwrite=,
context=, **info)`` returning an object with ``solve(b)``, ``nfactor``), with
one kept factorisation per matrix shape (an FSI factorises two matrices of
different sizes per step).  Counters: ``nfactor`` LU factorisations,
``nsolve`` right-hand sides solved, ``niter`` FGMRES iterations in all,
``nstale`` refactorisations because the kept factors went stale,
``nfallback`` solves that did not converge in ``max_iter`` and were finished
by a fresh LU of their own matrix; ``last_iterations`` of the latest solve.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

from .errors import SolverError

RTOL = 1e-12  # default relative residual ‖b − A x‖₂ / ‖b‖₂ of an iterative solve
MAX_ITER = 80  # FGMRES iterations (one cycle, no restart) before a solve falls back to a fresh LU
STALE_ITERS = 30  # a solve that needed more iterations than this makes the next factorize refactorise
MAX_DEPTH = 8  # low-rank levels on one LU: each level makes every later one dearer (scripts/bench_scaling.py)
# the FSI's Newton matrix (2 N_nodes + the rigid modes unknowns) is solved by
# ReusedLU from this size on, by an exact DenseLU below it (``fsi_linear_solver``).
# Measured by scripts/bench_scaling.py (docs/speed.md "Big scenes"): the reuse
# path's FSI step is 1.12-1.37x the LU path's from 771 to 4,099 unknowns and
# 0.78x at 6,147; the threshold sits between the last two.
FSI_REUSE_MIN_UNKNOWNS = 5000
FSI_LINEAR_CHOICES = ("auto", "lu", "reuse")
# the FSI's ReusedLU: float32 factors (half an LU, half a triangular solve's
# memory traffic) refreshed once a solve needs more than 10 iterations (in a
# one-off comparison at N = 1,539 and 2,051, 8 and 12 gave about the same
# step time and 20 a slower one; 30, the rigid path's, with float64 factors
# left ~18 iterations a solve and a step 2.2x the LU path's)
FSI_STALE_ITERS = 10
FSI_PRECISION = "single"


def fsi_linear_solver(choice: str, n_unknowns: int):
    """The linear solver of an FSI's Newton iteration: ``"lu"`` an exact
    ``fsi_newton.DenseLU`` (a fresh LU of every Newton matrix: the shipped
    numbers), ``"reuse"`` a ``ReusedLU`` (the kept LU of an earlier Newton
    matrix preconditions FGMRES on the new one, to ``RTOL``), ``"auto"`` the
    reuse path from ``FSI_REUSE_MIN_UNKNOWNS`` unknowns on."""
    from .fsi_newton import DenseLU

    if choice not in FSI_LINEAR_CHOICES:
        raise ValueError(f"linear={choice!r} is not one of {FSI_LINEAR_CHOICES}")
    if choice == "reuse" or (choice == "auto" and n_unknowns >= FSI_REUSE_MIN_UNKNOWNS):
        return ReusedLU(stale_iters=FSI_STALE_ITERS, precision=FSI_PRECISION)
    return DenseLU()


class _Factors:
    """LU factors (of Aᵀ when ``trans``: LAPACK's trans=1 gives A⁻¹) in float64 or float32."""

    __slots__ = ("lu", "trans", "dtype")

    def __init__(self, lu, trans, dtype):
        self.lu, self.trans, self.dtype = lu, trans, dtype

    def apply(self, v: np.ndarray) -> np.ndarray:
        """A⁻¹ v for the factorised A (float64 out)."""
        out = sla.lu_solve(self.lu, v.astype(self.dtype, copy=False), trans=1 if self.trans else 0,
                           check_finite=False)
        return out.astype(float, copy=False)


def lu_factors(A: np.ndarray, *, overwrite: bool = False, dtype=np.float64, context: str = "", **info) -> _Factors:
    """LU factors of A in ``dtype``.  With ``overwrite`` (float64 only) a
    C-ordered A is factorised in place as its transpose (its memory read in
    Fortran order; solved with trans=1), as ``bem.lu_factorise`` does."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", sla.LinAlgWarning)  # a zero pivot is raised below
            if dtype == np.float64 and overwrite and A.flags.c_contiguous:
                f = _Factors(sla.lu_factor(A.T, overwrite_a=True, check_finite=False), True, np.float64)
            elif dtype == np.float64:
                f = _Factors(sla.lu_factor(A, check_finite=False), False, np.float64)
            else:
                # float32: the transposed view of the converted C-ordered copy is
                # Fortran-ordered, so LAPACK works on it in place
                A32 = np.ascontiguousarray(A, dtype=dtype)
                f = _Factors(sla.lu_factor(A32.T, overwrite_a=True, check_finite=False), True, dtype)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise SolverError(f"{context}: {exc}", **info) from exc
    d = np.diagonal(f.lu[0])
    if not np.all(np.isfinite(d)) or np.any(d == 0.0):
        raise SolverError(f"{context}: singular matrix (zero or non-finite pivot in its LU)", **info)
    return f


def fgmres(A: np.ndarray, b: np.ndarray, prec, *, rtol: float = RTOL, max_iter: int = MAX_ITER,
           x0: np.ndarray | None = None):
    """Right-preconditioned flexible GMRES (one cycle of at most ``max_iter``
    iterations, classical Gram–Schmidt applied twice, Givens rotations).

    Solves A x = b with the preconditioner ``prec(v) ≈ A⁻¹ v``.  Returns
    (x, iterations, ‖b − A x‖₂ / ‖b‖₂) with the residual recomputed from A;
    the caller decides what a residual above ``rtol`` means."""
    n = b.size
    bnorm = float(np.linalg.norm(b))
    if bnorm == 0.0:
        return np.zeros(n), 0, 0.0
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=float)
    r = b - A @ x if x0 is not None else b.copy()
    beta = float(np.linalg.norm(r))
    if beta <= rtol * bnorm:
        return x, 0, beta / bnorm
    m = max_iter
    V = np.empty((m + 1, n))
    Z = np.empty((m, n))
    H = np.zeros((m + 1, m))
    cs = np.zeros(m)
    sn = np.zeros(m)
    g = np.zeros(m + 1)
    g[0] = beta
    V[0] = r / beta
    j = 0
    for j in range(m):
        Z[j] = prec(V[j])
        w = A @ Z[j]
        h = V[: j + 1] @ w
        w -= h @ V[: j + 1]
        h2 = V[: j + 1] @ w  # second pass: orthogonal to round-off
        w -= h2 @ V[: j + 1]
        h += h2
        hn = float(np.linalg.norm(w))
        H[: j + 1, j] = h
        H[j + 1, j] = hn
        for i in range(j):  # earlier rotations on the new column
            a_, b_ = H[i, j], H[i + 1, j]
            H[i, j] = cs[i] * a_ + sn[i] * b_
            H[i + 1, j] = -sn[i] * a_ + cs[i] * b_
        d = math.hypot(H[j, j], H[j + 1, j])
        cs[j], sn[j] = H[j, j] / d, H[j + 1, j] / d
        H[j, j], H[j + 1, j] = d, 0.0
        g[j + 1] = -sn[j] * g[j]
        g[j] = cs[j] * g[j]
        if abs(g[j + 1]) <= rtol * bnorm or hn == 0.0:
            break
        V[j + 1] = w / hn
    k = j + 1
    y = sla.solve_triangular(H[:k, :k], g[:k], check_finite=False)
    x += y @ Z[:k]
    res = float(np.linalg.norm(b - A @ x)) / bnorm
    return x, k, res


class _Level:
    """One low-rank node of a chain: A = Pπ A_par Pπᵀ + U Vᵀ, where A_par is
    the matrix of node ``parent`` (0: the base LU), (Pπ A_par Pπᵀ)[i, j] =
    A_par[π_i, π_j], U = [E_R, D_C], V = [D_Rᵀ, E_C] (D = A − Pπ A_par Pπᵀ,
    nonzero in rows R and columns C only; D_C its columns C with the rows R
    cleared), W = (Pπ A_par Pπᵀ)⁻¹ U and the factors of the capacitance
    matrix I + Vᵀ W (Woodbury)."""

    __slots__ = ("parent", "depth", "pi", "C", "Dr", "W", "cap")

    def __init__(self, parent, depth, pi, C, Dr, W, cap):
        self.parent, self.depth, self.pi, self.C, self.Dr, self.W, self.cap = parent, depth, pi, C, Dr, W, cap


class _Chain:
    """Inverses of a family of matrices: node 0 is the base LU, node k ≥ 1
    the Woodbury level ``levels[k - 1]`` on top of its parent node."""

    __slots__ = ("base", "levels")

    def __init__(self, base):
        self.base, self.levels = base, []

    def depth(self, node: int) -> int:
        return 0 if node == 0 else self.levels[node - 1].depth

    def apply(self, v: np.ndarray, node: int) -> np.ndarray:
        """A⁻¹ v for the matrix of ``node``."""
        if node == 0:
            return self.base.apply(v)
        lev = self.levels[node - 1]
        w = np.empty_like(v)
        w[lev.pi] = v
        z = self.apply(w, lev.parent)[lev.pi]
        t = np.concatenate([lev.Dr @ z, z[lev.C]])
        z -= lev.W @ sla.lu_solve(lev.cap, t, check_finite=False)
        return z


class ReusedLU:
    """``fsi_newton.LinearSolver`` that reuses factorisations (module docstring).

    Args:
        rtol: relative residual ‖b − A x‖₂ / ‖b‖₂ every solve reaches.
        max_iter: FGMRES iterations before a solve is finished by a fresh LU.
        stale_iters: a solve needing more iterations than this marks the kept
            factors stale; the next ``factorize`` of that shape refactorises.
        precision: "double" (float64 factors) or "single" (float32 factors).
        max_depth: low-rank levels (``factorize(relabel=...)``) stacked on one
            LU (each makes every later one dearer to build and to apply).
        max_rank_frac: a level of rank above this fraction of n is not built
            (the system is factorised afresh: the level would cost about an LU).
    """

    def __init__(self, *, rtol: float = RTOL, max_iter: int = MAX_ITER, stale_iters: int = STALE_ITERS,
                 precision: str = "double", max_depth: int = MAX_DEPTH, max_rank_frac: float = 0.125):
        if precision not in ("double", "single"):
            raise ValueError(f"precision={precision!r} is not one of ('double', 'single')")
        if not 0.0 < rtol < 1e-6:
            raise ValueError(f"rtol={rtol!r} must be in (0, 1e-6): the LU path's answers are the reference")
        if not (max_iter >= 1 and 0 <= stale_iters <= max_iter):
            raise ValueError(f"need max_iter >= 1 and 0 <= stale_iters <= max_iter, got {max_iter}, {stale_iters}")
        self.rtol = float(rtol)
        self.max_iter = int(max_iter)
        self.stale_iters = int(stale_iters)
        self.dtype = np.float64 if precision == "double" else np.float32
        self.precision = precision
        self.max_depth = int(max_depth)
        self.max_rank_frac = float(max_rank_frac)
        self._kept: dict = {}  # shape -> _Chain
        self._stale: set = set()
        self.nfactor = 0
        self.nsolve = 0
        self.niter = 0
        self.nstale = 0
        self.nfallback = 0
        self.nlevel = 0
        self.last_iterations = 0
        self.last_rank = 0

    def reset(self):
        """Forget the kept factorisations (the next ``factorize`` factorises)."""
        self._kept.clear()
        self._stale.clear()

    def _fresh(self, A, *, keep, overwrite, context, info):
        # never in A's memory: the factors are kept for later matrices, and a
        # caller that gives its matrix away (``overwrite``) may refill that
        # memory with the next one (the FSI's Newton-matrix buffer does)
        f = lu_factors(A, overwrite=False, dtype=self.dtype, context=context, **info)
        self.nfactor += 1
        chain = self._kept[A.shape] = _Chain(f)
        self._stale.discard(A.shape)
        if self.dtype == np.float64:
            return _Direct(self, chain, A if keep else None)
        return _Iterative(self, A, chain, 0, context, info)

    def factorize(self, A: np.ndarray, *, overwrite: bool = False, context: str = "", relabel=None, like=None,
                  changed_rows=None, changed_cols=None, keep: bool = False, **info):
        """An object whose ``solve(b)`` returns A⁻¹ b (to ``rtol``).

        A fresh float64 LU solves exactly; it factorises a copy of A
        (``overwrite`` is accepted for the interface and not used: the kept
        factors must outlive the caller's buffer).  Otherwise A is kept, unchanged, for the
        products; the caller must not change it while the returned object is
        in use.  Without ``like`` the kept factors of A's shape (the latest
        node) precondition the solve.

        ``like`` (an object this solver returned for an earlier matrix A_prev
        of the same shape, made with ``keep`` or ``relabel``, A_prev still
        unchanged) and ``relabel`` (n,) ints: A is A_prev relabelled,
        A[i, j] = A_prev[π_i, π_j] (π_i = -1: no counterpart), except in
        the rows ``changed_rows`` and the columns ``changed_cols`` (and those
        of the unmatched indices).  The kept inverse of A_prev is then
        updated by a low-rank level (Woodbury), which makes the
        preconditioner exact to round-off.  The claim only affects the speed:
        every solve still reaches ``rtol`` on A itself.  ``keep``: A may be
        a later call's A_prev."""
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"{context}: need a square matrix, got shape {A.shape}")
        keep = keep or relabel is not None
        chain = self._kept.get(A.shape)
        if chain is not None and A.shape in self._stale:
            self.nstale += 1
            return self._fresh(A, keep=keep, overwrite=overwrite, context=context, info=info)
        if relabel is not None and like is not None:
            # the level goes on like's chain, which need not be the latest one
            # (a phase may relabel the one two back, whose chain a refactorisation
            # in between has replaced)
            if (like.node is not None and like.A is not None and like.A.shape == A.shape
                    and like.chain.depth(like.node) < self.max_depth):
                node = self._add_level(like.chain, like, A, relabel, changed_rows, changed_cols)
                if node is not None:
                    return _Iterative(self, A, like.chain, node, context, info)
            return self._fresh(A, keep=keep, overwrite=overwrite, context=context, info=info)
        if chain is None:
            return self._fresh(A, keep=keep, overwrite=overwrite, context=context, info=info)
        return _Iterative(self, A, chain, None, context, info)

    def _add_level(self, chain, like, A, relabel, changed_rows, changed_cols):
        n = A.shape[0]
        pi = np.array(relabel, dtype=np.int64)
        if pi.shape != (n,):
            raise ValueError(f"relabel must have shape ({n},), got {pi.shape}")
        mapped = pi >= 0
        if np.any(pi >= n) or np.unique(pi[mapped]).size != mapped.sum():
            raise ValueError("relabel must map indices one to one into range(n)")
        new_free = np.nonzero(~mapped)[0]
        used = np.zeros(n, dtype=bool)
        used[pi[mapped]] = True
        pi[new_free] = np.nonzero(~used)[0]  # pair the unmatched ones in order: their rows/columns change anyway
        R = np.union1d(new_free, np.asarray([] if changed_rows is None else changed_rows, dtype=np.int64))
        C = np.union1d(new_free, np.asarray([] if changed_cols is None else changed_cols, dtype=np.int64))
        r = R.size + C.size
        self.last_rank = r
        if r > self.max_rank_frac * n:
            return None
        A_prev = like.A
        Dr = A[R, :] - A_prev[np.ix_(pi[R], pi)]
        Dc = A[:, C] - A_prev[np.ix_(pi, pi[C])]
        Dc[R, :] = 0.0
        U = np.zeros((n, r))
        U[R, np.arange(R.size)] = 1.0
        U[:, R.size:] = Dc
        w = np.empty_like(U)
        w[pi] = U
        W = chain.apply(w, like.node)[pi]
        cap = np.eye(r) + np.concatenate([Dr @ W, W[C, :]])
        try:
            cap_lu = sla.lu_factor(cap, check_finite=True)
        except (ValueError, np.linalg.LinAlgError):
            return None
        if np.any(np.diagonal(cap_lu[0]) == 0.0):
            return None
        chain.levels.append(_Level(like.node, chain.depth(like.node) + 1, pi, C, Dr, W, cap_lu))
        self.nlevel += 1
        return len(chain.levels)

    def row_bound(self, A: np.ndarray, b: np.ndarray, i: int) -> float:
        """The bound ‖A⁻ᵀ e_i‖₂ ‖b‖₂ rtol on |x_i − x_LU,i| (module docstring),
        from a fresh float64 LU of A (A is not changed)."""
        e = np.zeros(A.shape[0])
        e[i] = 1.0
        y = sla.lu_solve(sla.lu_factor(A, check_finite=False), e, trans=1, check_finite=False)
        return float(np.linalg.norm(y) * np.linalg.norm(b) * self.rtol)


class _Direct:
    """A fresh float64 LU: exact solves (node 0 of its chain; A kept when asked)."""

    __slots__ = ("owner", "chain", "A")
    node = 0

    def __init__(self, owner, chain, A):
        self.owner, self.chain, self.A = owner, chain, A

    def solve(self, b: np.ndarray, x0=None) -> np.ndarray:
        b = np.asarray(b, dtype=float)
        self.owner.nsolve += 1 if b.ndim == 1 else b.shape[1]
        self.owner.last_iterations = 0
        return self.chain.base.apply(b)


class _Iterative:
    """A matrix solved by FGMRES preconditioned by a kept chain's node
    (``node``: the one that represents A; None: the chain's latest, a plain
    stale preconditioner)."""

    __slots__ = ("owner", "A", "chain", "node", "context", "info", "exact")

    def __init__(self, owner, A, chain, node, context, info):
        self.owner, self.A, self.chain, self.node, self.context, self.info = owner, A, chain, node, context, info
        self.exact = None  # a float64 LU of A itself, once a solve has needed one

    def _solve1(self, b, x0):
        o = self.owner
        if self.exact is not None:
            o.last_iterations = 0
            return self.exact.apply(b)
        node = self.node if self.node is not None else len(self.chain.levels)
        x, its, res = fgmres(self.A, b, lambda v: self.chain.apply(v, node), rtol=o.rtol, max_iter=o.max_iter,
                             x0=x0)
        o.niter += its
        o.last_iterations = its
        if its > o.stale_iters:
            o._stale.add(self.A.shape)
        if res <= o.rtol and np.all(np.isfinite(x)):
            return x
        # not converged in max_iter (or round-off held the true residual
        # above rtol): finish with this matrix's own LU, kept for what follows
        o.nfallback += 1
        self.exact = lu_factors(self.A, dtype=np.float64, context=self.context, **self.info)
        o.nfactor += 1
        if o.dtype == np.float64:
            self.chain, self.node = _Chain(self.exact), 0
            o._kept[self.A.shape] = self.chain
            o._stale.discard(self.A.shape)
        return self.exact.apply(b)

    def solve(self, b: np.ndarray, x0=None) -> np.ndarray:
        """A⁻¹ b, b of shape (n,) or (n, k); ``x0`` an initial guess of x's shape."""
        b = np.asarray(b, dtype=float)
        if b.ndim == 1:
            self.owner.nsolve += 1
            return self._solve1(b, x0)
        out = np.empty_like(b)
        for c in range(b.shape[1]):
            self.owner.nsolve += 1
            out[:, c] = self._solve1(np.ascontiguousarray(b[:, c]), None if x0 is None else x0[:, c])
        return out
