"""The Newton solve of one FSI step: the fast start, the chord policy, the
line search, and the linear solver behind one interface.

A step's equations on its frozen fluid geometry (``fsi_problem.StepSystem``:
the beams' equilibrium F_int + L t = 0, paper Eq. (A8) with the load of
Eqs. (A11)–(A12), no-slip G t = u, Eqs. (A10) and (A13), and the force
balance) are solved by Newton on the condensed system, the beams eliminated
(``FSIProblem.newton_matrix``: the same update as the (K_t + K_D) Δd =
−F_int form of Eq. (A14)).  The policies are described in ``fsi``'s module
docstring ("Newton"); units: hair positions in H, angles in rad, forces
[μλ/T].

* ``LinearSolver``: factorises a square matrix and solves with the factors.
  ``DenseLU`` (LAPACK's getrf/getrs) is the one today; a
  solver that reuses an older factorisation as a preconditioner would plug
  in here.
* ``NewtonSolver``: the iteration.  Counters: ``nnewton`` (linear solves),
  ``njacobian`` (Newton-matrix factorisations), ``nlu`` (all LU
  factorisations: of G and of the Newton matrix), ``nslow_start`` (steps
  whose first update was not taken in full); ``last_newton`` holds the last
  step's updates and which used a fresh matrix.
"""
from __future__ import annotations

import math
from typing import Protocol

import numpy as np
import scipy.linalg as sla

from ._fsi_numba import all_finite, max_abs, trial_iterate
from .errors import ConvergenceError, SolverError

_EPS = float(np.finfo(float).eps)
ROUNDOFF_UPDATE = 1e-13  # a Newton update this small (in H / rad) is round-off
ROUNDOFF_RESIDUAL = 1e-6  # ... and then a relative residual below this is accepted
NEWTON_MAX_HALVINGS = 8  # line-search step halvings per Newton iteration
CHORD_MAX_UPDATE = 0.02  # [H, rad] after an update larger than this the Newton matrix is refactorised
CHORD_MAX_RATE = 0.2  # a Newton iteration on a reused matrix must shrink the update by this factor
CHORD_MAX_MORE = 5  # ... and reach convergence within this many more iterations at its rate
FAST_START_MAX_UPDATE = 0.02  # [H, rad] a step's first Newton update up to this is taken in full ...
FAST_START_MAX_RESIDUAL = 0.5  # ... if it leaves a residual (merit) below this fraction of the fluid load's


class Factorization(Protocol):
    """The factors of a square matrix A: ``solve(b)`` returns A⁻¹ b."""

    def solve(self, b: np.ndarray) -> np.ndarray: ...


class LinearSolver(Protocol):
    """Factorises square matrices (``factorize``; with ``overwrite`` the
    matrix may be destroyed) and counts its factorisations in ``nfactor``.
    A failure raises ``SolverError`` with ``context`` and the keywords."""

    nfactor: int

    def factorize(self, A: np.ndarray, *, overwrite: bool = False, context: str = "", **info) -> Factorization: ...


class _LUFactors:
    """LAPACK getrf factors (lu, piv) of A, or of Aᵀ (``trans``: then A x =
    b is LAPACK's transposed solve).  ``solve`` calls getrs directly: the
    numbers of ``scipy.linalg.lu_solve`` (the same routine and arguments)
    without its argument checks, a tenth of a small solve's time."""

    __slots__ = ("lu", "piv", "trans")

    def __init__(self, lu, piv, trans):
        self.lu, self.piv, self.trans = lu, piv, int(trans)

    def solve(self, b):
        x, info = _GETRS(self.lu, self.piv, b, trans=self.trans)
        if info != 0:
            raise ValueError(f"illegal value in argument {-info} of getrs")
        return x


_GETRF, _GETRS = sla.get_lapack_funcs(("getrf", "getrs"), (np.zeros((1, 1)),))


class DenseLU:
    """Dense LU with partial pivoting (LAPACK getrf, as scipy's
    ``lu_factor``, called directly).  A matrix given away (``overwrite``) is
    factorised in place as its transpose (a C-ordered array read in Fortran
    order, solved with trans=1: one copy saved, 1.76 against 2.67 ms at
    389², one core); else a copy of A is.  An exactly singular matrix
    raises ``SolverError``."""

    def __init__(self):
        self.nfactor = 0

    def factorize(self, A, *, overwrite=False, context="", **info):
        if A.dtype != np.float64 or A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"{context}: DenseLU factorises square float64 matrices, got {A.dtype} {A.shape}")
        if overwrite and A.flags.c_contiguous:
            lu, piv, code = _GETRF(A.T, overwrite_a=1)
            trans = True
        else:
            lu, piv, code = _GETRF(A, overwrite_a=0)
            trans = False
        if code != 0:
            why = f"U[{code - 1}, {code - 1}] is exactly zero (singular matrix)" if code > 0 else f"getrf argument {-code}"
            raise SolverError(f"{context}: {why}", **info)
        self.nfactor += 1
        return _LUFactors(lu, piv, trans)


class NewtonSolver:
    """Newton on a step's condensed system (``solve``), with the policies of
    ``fsi``'s module docstring ("Newton").

    Args: tol (``newton_tol``, [H, rad] on the update and relative on the
    residual), max_iter, linear (a ``LinearSolver``, default ``DenseLU``),
    fast_start_max_update [H, rad], steps_per_cycle (for the messages).
    """

    def __init__(self, tol: float, max_iter: int, *, linear: LinearSolver | None = None,
                 fast_start_max_update: float = FAST_START_MAX_UPDATE, steps_per_cycle: int | None = None):
        self.tol = tol
        self.steps_per_cycle = steps_per_cycle
        self.max_iter = max_iter
        self.linear = DenseLU() if linear is None else linear
        self.fast_start_max_update = fast_start_max_update
        self.nnewton = 0
        self.njacobian = 0
        self.nlu = 0
        self.nslow_start = 0
        self.last_newton = None

    @property
    def status(self) -> dict:
        """The work counters."""
        return {"nnewton": self.nnewton, "njacobian": self.njacobian, "nlu": self.nlu,
                "nslow_start": self.nslow_start}

    def chord_policy(self, hist_upd, fresh) -> bool:
        """Whether the next Newton iteration refactorises its matrix: after
        an update above CHORD_MAX_UPDATE, or when the last chord iteration
        contracted by less than CHORD_MAX_RATE, or when at its rate ρ more
        than CHORD_MAX_MORE chord iterations would still be needed to reach
        the convergence test (the remaining error u ρ/(1 − ρ) below a tenth
        of the tolerance); a refactorisation costs about as much as that many
        chord iterations."""
        if hist_upd[-1] > CHORD_MAX_UPDATE:
            return True
        if len(hist_upd) < 2 or fresh[-1]:
            return False
        u, rho = hist_upd[-1], hist_upd[-1] / hist_upd[-2] if hist_upd[-2] > 0 else 0.0
        if rho > CHORD_MAX_RATE:
            return True
        goal = 0.1 * self.tol * (1.0 - rho)
        return 0.0 < rho and u > goal and math.log(goal / u) / math.log(rho) > CHORD_MAX_MORE

    def _tangent(self, sys, kt):
        newton = sys.tangent(kt(), self.linear)
        self.nlu += 1
        self.njacobian += 1
        return newton

    def _check_update(self, sys, dw, dtr):
        if not (all_finite(dw) and all_finite(dtr)):
            p = sys.problem
            raise SolverError(f"non-finite Newton update at t={sys.t_new:.6g} T (Fm={p.Fm})", t=sys.t_new, Fm=p.Fm, params=p.params)
        self.nnewton += 1

    def _start(self, sys, dxh, theta):
        """The first update and the iterate it leaves (``solve``'s "Start")."""
        nd, nr = sys.nd, sys.nr
        dpos, drot = sys.problem.dof_pos, sys.problem.dof_rot
        pos, res, kt, fluid_h = sys.evaluate(dxh, theta, np.zeros(nr), np.zeros(sys.N))
        newton = self._tangent(sys, kt)
        # the first update from zero tractions (the no-slip residual −u)
        dw, dtr = newton(res, -sys.velocity(dxh, np.zeros(nr)))
        self._check_update(sys, dw, dtr)
        u1 = sys.update_size(dw)
        fast = u1 <= self.fast_start_max_update and sys.contact_step(pos, dw) >= 1.0
        if fast:
            trial = (dxh + dw[dpos], theta + dw[drot], dw[nd:], dtr)
            out = sys.evaluate(*trial)
            # Armijo's test with the fluid load in place of the residual at
            # the predictor, which is not computed (the two are of one size)
            fast = sys.merit(out[1]) <= FAST_START_MAX_RESIDUAL * sys.merit(np.concatenate([out[3], np.zeros(nr)]))
        if fast:
            dxh, theta, xi, trac = trial
            return (dxh, theta, xi, trac), out, dtr, newton, [u1], [True], fast
        # the start from the predictor's consistent tractions: ξ from the
        # force balance alone, t = G⁻¹ u; the first Newton iteration then
        # reuses the matrix just built (it is the one it would build)
        self.nslow_start += 1
        lu = self.linear.factorize(sys.G, context=f"LU of G failed at t={sys.t_new}", t=sys.t_new)
        self.nlu += 1
        Tx = lu.solve(np.column_stack([sys.velocity(dxh, np.zeros(nr)), sys.R]))
        MR = sys.MR
        xi = np.linalg.solve(MR.T @ Tx[:, 1:], -(MR.T @ Tx[:, 0])) if nr else np.zeros(0)
        trac = Tx[:, 0] + Tx[:, 1:] @ xi
        out = sys.evaluate(dxh, theta, xi, trac)
        return (dxh, theta, xi, trac), out, dtr, newton, [], [], fast

    def converged(self, hist_upd, fresh, last_alpha, rabs, fscale, floor) -> bool:
        """The convergence test: the last update, or the next one predicted
        from the convergence so far, below the tolerance (a tenth of it for
        the prediction), and the largest residual rabs below the tolerance
        times the fluid force scale fscale plus the round-off floor [μλ/T];
        or, round-off limited, an update at machine precision with a small
        relative residual.  The prediction: after a full Newton step
        quadratic (u_{k+1} ≈ u_k³/u_{k-1}²); after a full step on a reused
        Jacobian linear with the observed rate ρ = u_k/u_{k-1} (the
        remaining error ≈ u_k ρ/(1 − ρ))."""
        pred = np.inf
        if len(hist_upd) >= 2 and hist_upd[-2] > 0 and last_alpha == 1.0:
            if fresh[-1]:
                pred = hist_upd[-1] ** 3 / hist_upd[-2] ** 2
            else:
                rho = hist_upd[-1] / hist_upd[-2]
                pred = hist_upd[-1] * rho / (1.0 - rho) if rho < 1.0 else np.inf
        if not (hist_upd and (hist_upd[-1] < self.tol or pred < 0.1 * self.tol)):
            return False
        if rabs <= self.tol * fscale + floor:
            return True
        # round-off limited: the update is at machine precision and the
        # residual, though above the floor estimate, is small
        return max(hist_upd[-1], pred if np.isfinite(pred) else 0.0) < ROUNDOFF_UPDATE and rabs <= ROUNDOFF_RESIDUAL * fscale

    def line_search(self, sys, x, pos, res, dw, dtr, refresh):
        """Backtracking on the residual norm (Armijo, step halving up to
        NEWTON_MAX_HALVINGS times) from the iterate x = (Δx_h, θ, ξ, t) at
        node positions pos along the update (dw, dtr), starting short of the
        first contact on the path.  On a reused matrix (not ``refresh``) a
        step that does not descend is not cut (the caller refactorises).
        Returns (trial iterate, its evaluation, α, whether it descends)."""
        p, t_new, nd = sys.problem, sys.t_new, sys.nd
        dpos, drot = p.dof_pos, p.dof_rot
        dxh, theta, xi, trac = x
        m0 = sys.merit(res)
        alpha = sys.contact_step(pos, dw)
        if not alpha > 0.0:
            raise ConvergenceError(f"Newton update at t={t_new:.6g} T runs straight into contact",
                                   t=t_new, Fm=p.Fm, params=p.params)
        for _ls in range(NEWTON_MAX_HALVINGS + 1):
            # (dxh + α dw[dpos], θ + α dw[drot], ξ + α dw[nd:], t + α dtr), compiled
            trial = trial_iterate(dxh, theta, xi, trac, dw, dtr, alpha, dpos, drot, nd)
            try:
                out = sys.evaluate(*trial)
                m1 = sys.merit(out[1])
            except FloatingPointError:  # a closed gap (cannot happen inside the safe step)
                out, m1 = None, np.inf
            if m1 <= (1.0 - 1e-4 * alpha) * m0 or (_ls == NEWTON_MAX_HALVINGS and out is not None):
                break
            if not refresh:
                break  # a reused matrix that does not descend: refactorise rather than backtrack
            alpha *= 0.5
        if out is None:
            raise ConvergenceError(f"Newton line search at t={t_new:.6g} T found no update clear of contact",
                                   t=t_new, Fm=p.Fm, params=p.params)
        return trial, out, alpha, m1 <= (1.0 - 1e-4 * alpha) * m0

    def solve(self, sys, pos0, theta0):
        """Newton solve of the step ``sys`` (a ``fsi_problem.StepSystem``)
        from the configuration pos0 [λ], theta0 [rad].  Returns (Δx_h, θ, ξ,
        t, node positions, iterations).

        Each Newton iteration solves the linearised step (``StepSystem.
        tangent``: the beams are eliminated, not the fluid, so no
        multi-right-hand-side solve with G is needed).  The no-slip and
        force-balance equations are linear, so after one full update they
        hold (to round-off) at every later iterate, and t follows from the
        updates: Newton on the beams with t eliminated exactly, the paper's
        (K_t + K_D) form (Eq. (A14)), with the same iterates.

        Start.  The first update is solved from the predictor with any
        tractions (zero), which leaves the same first iterate as a start
        from the predictor's consistent tractions.  It is taken in full,
        with no line search, when it is small (≤ FAST_START_MAX_UPDATE in H
        and rad), its path is clear of contact, and the residual after it is
        at most FAST_START_MAX_RESIDUAL of the fluid load.  That stands in
        for Armijo's test against the residual at the predictor, which this
        start never computes; the two are of the same size (0.4–1.4 times,
        in a one-off check at Fm = 1e-4 … 100 on the environments' swimmer),
        so the test is looser than Armijo's, and the line search of the
        later iterations is what globalises.  Otherwise the step starts again
        from the predictor with its consistent tractions (one LU of G) and
        the backtracking line search from the first iteration on."""
        p = sys.problem
        t_new = sys.t_new
        nd = sys.nd
        dxh = pos0[p.topo.n_flag :].ravel() - sys.xh_old
        theta = np.array(theta0)
        (dxh, theta, xi, trac), (pos, res, kt, fluid_h), dtr, newton, hist_upd, fresh, fast = self._start(sys, dxh, theta)
        # round-off scale of the fluid force L t: the tractions and the first
        # update's change through |L|
        fluid_scale = sys.load_scale(np.abs(trac) + np.abs(dtr)).max()
        hist_res = []
        converged = False
        last_alpha = 1.0
        reuse_first = not fast  # the slow start's first iteration uses the matrix built above
        for it in range(1, self.max_iter + 1):
            # residual tolerance: relative to the fluid load, plus the
            # round-off floor of the internal force (an axial force EA·ε
            # carries an absolute error ~ EA·eps from the chord length)
            fscale = max(max_abs(fluid_h), max_abs(res[nd:]), 1e-300)
            floor = p.res_floor + 16.0 * _EPS * fluid_scale
            rabs = max_abs(res)
            hist_res.append(rabs / fscale)
            if self.converged(hist_upd, fresh, last_alpha, rabs, fscale, floor):
                converged = True
                break
            # the Newton matrix: refactorised on the first iteration, after a
            # line search that cut the step, or when the last iteration on the
            # reused matrix shrank the update by less than CHORD_MAX_RATE;
            # else the last factors are reused (a chord step: the beam tangent
            # changes little within a step, and the fluid part is exact)
            refresh = reuse_first or last_alpha < 1.0 or self.chord_policy(hist_upd, fresh)
            if refresh and not reuse_first:
                newton = self._tangent(sys, kt)
            reuse_first = False
            dw, dtr = newton(res)
            self._check_update(sys, dw, dtr)
            # globalisation: backtracking on the residual norm (Armijo).  The
            # axial stiffness makes the Newton model of a large rotation
            # poor (a rotated node stretches its element to second order),
            # so a full step can overshoot far from the solution.
            trial, out, alpha, descends = self.line_search(sys, (dxh, theta, xi, trac), pos, res, dw, dtr, refresh)
            if not refresh and not descends:
                last_alpha = 0.0  # discard the chord update; the next iteration refactorises
                hist_res.pop()
                continue
            dxh, theta, xi, trac = trial
            pos, res, kt, fluid_h = out
            last_alpha = alpha
            fresh.append(refresh)
            hist_upd.append(alpha * sys.update_size(dw))
        if not converged:
            raise ConvergenceError(
                f"Newton did not converge in {self.max_iter} iterations at t={t_new:.6g} T "
                f"(Fm={p.Fm}, steps_per_cycle={self.steps_per_cycle}): last update {hist_upd[-1] if hist_upd else float('nan'):.3g}, "
                f"relative residual {hist_res[-1]:.3g}, tolerance {self.tol}",
                t=t_new,
                Fm=p.Fm,
                updates=hist_upd,
                residuals=hist_res,
                params=p.params,
            )
        self.last_newton = (hist_upd, fresh)  # the step's updates and which used a fresh matrix (diagnostics)
        # the iteration that confirmed convergence did not solve: count solves
        its = len(hist_upd)
        if not (np.all(np.isfinite(trac)) and np.all(np.isfinite(pos)) and np.all(np.isfinite(theta))):
            raise SolverError(f"non-finite FSI state at t={t_new:.6g} T (Fm={p.Fm})", t=t_new, Fm=p.Fm, params=p.params)
        return dxh, theta, xi, trac, pos, its
