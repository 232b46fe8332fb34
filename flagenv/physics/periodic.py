"""The periodic (steady) gait of flexible mastigonemes as a fixed point of
the one-beat map, and a cache of settled states (issue 10, sections 2-3).

Units: lengths [λ], times [T]; state vectors are dimensionless (below).

The beat map
------------
The FSI march (``FlexibleFSI``, paper Eqs. (A11)–(A14), backward Euler with
a linear geometry predictor) is a map from the hair state at the start of a
beat to the hair state one beat later,

    x_{n+1} = Φ(x_n),   x = (q(0), q(−Δt)),

where q is the shape of every hair in its root's frame (node positions / H
and angles relative to the root tangent [rad]) and the second half is the
shape one step earlier, which the predictor extrapolates from.  The
flagellum is prescribed and periodic, so the steady gait is a fixed point
x* = Φ(x*): the hair state is periodic, not merely U.  Marching beat after
beat is the plain (Picard) iteration of Φ; near x* its error falls by the
spectral radius ρ of Φ's Jacobian per beat (``leading_eigenvalue``), which
for floppy hairs is close to 1 (measured by ``scripts/periodic_state.py``).

Converged means the state residual ‖Φ(x) − x‖_∞ (positions in H, angles in
rad) is below ``tol``; the U of that last beat is the answer.

Anderson acceleration
---------------------
``anderson_fixed_point`` solves x = Φ(x) by Anderson mixing of depth m
(Walker & Ni, SIAM J. Numer. Anal. 49, 1715 (2011), "type II"): with the
residuals g_k = Φ(x_k) − x_k and the last m differences ΔX, ΔG,

    γ = argmin ‖g_k − ΔG γ‖₂ ,     x_{k+1} = Φ(x_k) − (ΔX + ΔG) γ .

Safeguards (the map is nonlinear and an extrapolated hair state may be
unphysical): the least-squares problem is solved by QR, dropping the oldest
differences while its condition number exceeds ``cond_max``; an iterate
whose residual grows past ``restart_growth`` times the best one so far, or
whose beat fails (``SolverError``, ``NearContactError``), is discarded, the
history is cleared and the iteration continues with the plain step Φ(x) from
the current iterate (from the best one if the current residual exceeds twice
the best): a physical state, one beat marched.  If the best residual has not fallen
by a factor 1.5 within 2m + 2 beats (stagnation, seen with m = 8 at Fm = 10
and with 3 elements per hair), the history is cleared and m plain beats are
marched from the best iterate before mixing resumes.  Before a beat is spent on
an extrapolated state, ``BeatMap.feasible`` checks (at no cost in beats)
that it is a body: no element's axial strain above 2 %, no crossing, no
contact gap below 0.1 δ; if not, the extrapolation is halved towards Φ(x)
(down to the plain step).  Each beat costs
one FSI beat; ``beats`` counts them all.

The leading eigenvalue
----------------------
Near x* the secant pairs of the iteration satisfy ΔΦ ≈ J ΔX with J = Φ'(x*).
With ΔX = Q R (thin QR) the Rayleigh–Ritz matrix Qᵀ ΔΦ R⁻¹ is J projected on
the span of the differences (an Arnoldi-like estimate from the Anderson
history, no extra beats); its eigenvalue of largest modulus estimates ρ.
For the plain march ρ is estimated from the ratio of successive residuals.
The hairs' settling time is then −1/ln ρ beats (``settling_beats``).
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field

import numpy as np

from .errors import NearContactError, SolverError
from .fsi_state import FSIState, place_hairs, root_relative
from .geometry import body_state

DEFAULT_TOL = 1e-7  # [H, rad] state residual of a converged periodic gait
DEFAULT_DEPTH = 4  # Anderson depth m (8 stagnated at a 1e-3 residual at Fm = 10, H* = 1/8; 4 converged in 46 beats)
COND_MAX = 1e10  # largest condition number of the Anderson least-squares matrix kept
RESTART_GROWTH = 10.0  # a residual this many times the best so far restarts the mixing
STALL_GAIN = 1.5  # the best residual must fall by this factor within ``stall`` beats (default 2 m + 2) ...
MAX_STRAIN = 0.02  # an extrapolated state may strain a hair element axially by at most this (ε of Eq. (A2))
MIN_GAP_FRACTION = 0.1  # ... and bring no contact pair closer than this fraction of δ


def state_vector(fsi, state: FSIState | None = None) -> np.ndarray:
    """The hair state as the dimensionless vector x of the beat map: the
    current shape and the predictor's previous shape, in the root frames,
    positions in H and angles in rad.  A state without a previous shape
    (straight hairs after ``reset``) counts as having been still."""
    st = fsi.get_state() if state is None else state
    H = st.params.H
    rel, ang = root_relative(st.params, fsi.topo, st.pos, st.theta, st.t)
    if st.prev_rel is None or st.nsince < 1:
        prel, pang = rel, ang
    else:
        prel, pang = st.prev_rel, st.prev_ang
    return np.concatenate([rel.ravel() / H, ang.ravel(), prel.ravel() / H, pang.ravel()])


def state_from_vector(fsi, x: np.ndarray, t: float = 0.0) -> FSIState:
    """The FSIState at beat time t [T] (a whole number of beats) whose hair
    state is x (``state_vector``'s layout), with the solver's Fm."""
    p, topo = fsi.params, fsi.topo
    n_h, nh = topo.hair_nodes.shape[0], p.n_per_hair
    n_rel, n_ang = n_h * 2 * nh * 2, n_h * 2 * nh
    x = np.asarray(x, dtype=float)
    if x.shape != (2 * (n_rel + n_ang),):
        raise ValueError(f"state vector has shape {x.shape}, expected {(2 * (n_rel + n_ang),)}")
    H = p.H
    rel = x[:n_rel].reshape(n_h, 2, nh, 2) * H
    ang = x[n_rel:n_rel + n_ang].reshape(n_h, 2, nh)
    o = n_rel + n_ang
    prel = x[o:o + n_rel].reshape(n_h, 2, nh, 2) * H
    pang = x[o + n_rel:].reshape(n_h, 2, nh)
    pos0, _ = body_state(p, topo, t)
    pos, theta = place_hairs(p, topo, pos0, rel, ang, t)
    return FSIState(params=p, Fm=fsi.Fm, Fm_bottom=fsi.Fm_bottom, t=float(t), pos=pos, theta=theta, prev_rel=prel, prev_ang=pang,
                    prev_dt=fsi.dt, nsince=2)


@dataclass
class BeatRecord:
    """One beat of the map: the per-step values (at the end of each step) and
    the hair-tip statistics ``FlexibleFSI.cycle`` reports."""

    U_t: np.ndarray
    V_t: np.ndarray
    Omega_t: np.ndarray
    power_t: np.ndarray
    newton_iterations: np.ndarray
    tip_deflection_max: float
    tip_deflection_mean: float
    snapshots: np.ndarray | None = None
    axial_strain_max: float = 0.0  # largest axial strain |ε| of a hair element over the beat

    @property
    def U(self) -> float:
        return float(self.U_t.mean())


class BeatMap:
    """Φ: hair state at the start of a beat → one beat later, on ``fsi``
    (which it drives: its state is overwritten).  ``beats`` counts calls."""

    def __init__(self, fsi, keep_snapshots: bool = False, progress=None):
        self.fsi = fsi
        self.keep_snapshots = keep_snapshots
        self.progress = progress
        self.beats = 0
        self.records: list[BeatRecord] = []

    def feasible(self, x: np.ndarray) -> bool:
        """Whether x is an admissible hair state at t = 0 (no beat is run):
        finite, no element's axial strain above MAX_STRAIN, no
        two elements crossing, and every contact gap above MIN_GAP_FRACTION
        of the barrier range (``contact.py``)."""
        fsi = self.fsi
        if not np.all(np.isfinite(x)):
            return False
        st = state_from_vector(fsi, x, 0.0)
        pos = st.pos
        if fsi.axial_strain(pos, st.theta, 0.0) > MAX_STRAIN:
            return False
        if fsi.find_crossing(pos) is not None:
            return False
        if fsi.contact is not None and fsi.contact.n_pairs:
            if fsi.contact.min_distance(pos) < MIN_GAP_FRACTION * fsi.contact.delta:
                return False
        return True

    def __call__(self, x: np.ndarray):
        fsi = self.fsi
        fsi.set_state(state_from_vector(fsi, x, 0.0))
        self.beats += 1
        rec = fsi.run_beat(keep_snapshots=self.keep_snapshots)
        if self.progress is not None:
            self.progress.update(1)
        self.records.append(rec)
        return state_vector(fsi), rec


@dataclass
class FixedPointResult:
    """x: the last iterate whose beat was evaluated (the answer when
    converged); fx: Φ(x); residual: ‖Φ(x) − x‖_∞ [H, rad]; residuals: per
    beat; beats: beats simulated; record: the BeatRecord of the beat from x;
    leading_eigenvalue: the estimate of Φ's eigenvalue of largest modulus
    (complex), with its source; restarts: safeguard restarts (Anderson)."""

    x: np.ndarray
    fx: np.ndarray
    residual: float
    residuals: list
    beats: int
    converged: bool
    record: BeatRecord
    method: str
    leading_eigenvalue: complex = complex("nan")
    eigenvalue_source: str = ""
    restarts: int = 0
    U_beats: list = field(default_factory=list)
    pulled_back: int = 0

    @property
    def spectral_radius(self) -> float:
        return float(abs(self.leading_eigenvalue))

    @property
    def settling_beats(self) -> float:
        """−1/ln ρ: beats for the slowest hair mode to decay by e."""
        r = self.spectral_radius
        if not (0.0 < r < 1.0):
            return float("inf") if r >= 1.0 else 0.0
        return -1.0 / math.log(r)


def ritz_leading_eigenvalue(dX: list, dF: list) -> complex:
    """Eigenvalue of largest modulus of J projected on span(ΔX), from secant
    pairs J ΔX ≈ ΔF (Rayleigh–Ritz with a thin QR of ΔX)."""
    if not dX:
        return complex("nan")
    X = np.stack(dX, axis=1)
    F = np.stack(dF, axis=1)
    if X.shape[1] > X.shape[0]:  # more pairs than dimensions: the latest ones span the space
        X, F = X[:, -X.shape[0]:], F[:, -X.shape[0]:]
    Q, R = np.linalg.qr(X)
    keep = np.abs(np.diag(R)) > 1e-12 * np.abs(np.diag(R)).max()
    if not keep.all():
        X, F = X[:, keep], F[:, keep]
        Q, R = np.linalg.qr(X)
    Hm = Q.T @ F @ np.linalg.inv(R)
    ev = np.linalg.eigvals(Hm)
    return complex(ev[np.argmax(np.abs(ev))])


def march_fixed_point(phi, x0, tol=DEFAULT_TOL, max_beats=200) -> FixedPointResult:
    """Plain iteration x_{k+1} = Φ(x_k) (marching beat after beat) until
    ‖Φ(x) − x‖_∞ < tol.  ρ from the mean ratio of the last residuals."""
    x = np.asarray(x0, dtype=float)
    res, Us = [], []
    fx, rec = phi(x)
    while True:
        r = float(np.abs(fx - x).max())
        res.append(r)
        Us.append(rec.U)
        if r < tol or len(res) >= max_beats:
            break
        x = fx
        fx, rec = phi(x)
    ratios = [b / a for a, b in zip(res[:-1], res[1:]) if a > 0][-5:]
    lam = complex(float(np.exp(np.mean(np.log(ratios))))) if ratios else complex("nan")
    return FixedPointResult(x=x, fx=fx, residual=res[-1], residuals=res, beats=len(res), converged=res[-1] < tol,
                            record=rec, method="march", leading_eigenvalue=lam,
                            eigenvalue_source="ratio of successive residuals (last 5)", U_beats=Us)


def anderson_fixed_point(phi, x0, tol=DEFAULT_TOL, max_beats=200, depth=DEFAULT_DEPTH, cond_max=COND_MAX,
                         restart_growth=RESTART_GROWTH, eig_pairs=None, feasible=None, stall=None) -> FixedPointResult:
    """Anderson-accelerated fixed point of Φ (module docstring).  ``phi(x)``
    returns (Φ(x), BeatRecord); ``feasible(x)`` (optional, costs no beat)
    says whether an extrapolated x is an admissible hair state."""
    eig_pairs = eig_pairs or depth
    x = np.asarray(x0, dtype=float)
    fx, rec = phi(x)
    g = fx - x
    res = [float(np.abs(g).max())]
    Us = [rec.U]
    best = (float(np.linalg.norm(g)), x, fx, rec)
    dX, dG = collections.deque(maxlen=depth), collections.deque(maxlen=depth)
    eX, eF = collections.deque(maxlen=eig_pairs), collections.deque(maxlen=eig_pairs)
    restarts = 0
    stalls = 0
    pulled_back = 0
    stall_limit = stall if stall is not None else 2 * depth + 2
    since_best = 0  # beats since the best residual last fell by STALL_GAIN
    plain_left = 0  # plain (marching) beats still to take after a stall
    plain_run, restart_from = depth, None  # the last stall's march length and the iterate it started from
    while res[-1] >= tol and len(res) < max_beats:
        # the next iterate from the current (x, g) and the history
        if since_best >= stall_limit:
            # stagnation: forget the history and march a few beats from the
            # best iterate (progress at least at the marching rate), then mix
            # again.  If no better iterate was found since the last such
            # restart, starting from the same best iterate would replay the
            # same beats for ever (seen at Fm = 100 on the envs' swimmer: U
            # per beat repeating with period 2m + 2): march on from the
            # current iterate instead, twice as long each time.
            restarts += 1
            stalls += 1
            dX.clear(), dG.clear()
            since_best = 0
            if best[1] is restart_from:
                plain_run *= 2
            else:
                plain_run = depth
                restart_from = best[1]
                x, fx, g, rec = best[1], best[2], best[2] - best[1], best[3]
            plain_left = plain_run
        if plain_left > 0:
            plain_left -= 1
            x_new = fx
        elif dG:
            A = np.stack(dG, axis=1)
            B = np.stack(dX, axis=1) + A
            while True:
                Q, R = np.linalg.qr(A)
                d = np.abs(np.diag(R))
                if A.shape[1] == 1 or (d.min() > 0 and d.max() / d.min() < math.sqrt(cond_max) and np.linalg.cond(R) < cond_max):
                    break
                A, B = A[:, 1:], B[:, 1:]  # drop the oldest difference
            if np.abs(np.diag(R)).min() > 0:
                gamma = np.linalg.solve(R, Q.T @ g)
                step = B @ gamma
                x_new = fx - step
                # an extrapolated hair state that is not a body (hairs in
                # contact or crossed, stretched elements) is pulled back
                # towards the plain step Φ(x) before any beat is spent on it
                theta = 1.0
                while feasible is not None and not feasible(x_new):
                    theta *= 0.5
                    if theta < 0.1:
                        x_new = fx
                        pulled_back += 1
                        break
                    x_new = fx - theta * step
            else:
                x_new = fx
        else:
            x_new = fx
        try:
            fx_new, rec_new = phi(x_new)
            g_new = fx_new - x_new
            bad = not np.all(np.isfinite(g_new)) or np.linalg.norm(g_new) > restart_growth * best[0]
        except (SolverError, NearContactError):
            bad = True
        if bad and len(res) < max_beats:
            # safeguard: forget the history and take the plain step Φ(x) from
            # the current iterate (or from the best one, if the current one has
            # itself drifted far above it): a beat marched from a physical state
            restarts += 1
            dX.clear(), dG.clear()
            res.append(float("nan"))
            Us.append(float("nan"))
            starts = [fx, best[2]] if np.linalg.norm(g) <= 2.0 * best[0] else [best[2]]
            for k, x_new in enumerate(starts):
                try:
                    fx_new, rec_new = phi(x_new)
                    break
                except (SolverError, NearContactError):
                    if k == len(starts) - 1 or len(res) >= max_beats - 1:
                        raise
                    restarts += 1
                    res.append(float("nan"))
                    Us.append(float("nan"))
            g_new = fx_new - x_new
        elif bad:
            break
        else:
            dX.append(x_new - x), dG.append(g_new - g)
            eX.append(x_new - x), eF.append(fx_new - fx)
        x, fx, g, rec = x_new, fx_new, g_new, rec_new
        res.append(float(np.abs(g).max()))
        Us.append(rec.U)
        nrm = float(np.linalg.norm(g))
        since_best += 1
        if nrm < best[0]:
            if nrm < best[0] / STALL_GAIN:
                since_best = 0
            best = (nrm, x, fx, rec)
    lam = ritz_leading_eigenvalue(list(eX), list(eF))
    return FixedPointResult(x=x, fx=fx, residual=res[-1], residuals=res, beats=len(res), converged=res[-1] < tol,
                            record=rec, method="anderson", leading_eigenvalue=lam,
                            eigenvalue_source=f"Rayleigh-Ritz on the last {len(eX)} Anderson secant pairs",
                            restarts=restarts, U_beats=Us, pulled_back=pulled_back)
