"""Positivity of the discrete drag: the check behind ``DiscreteDragError``.

Stokes flow dissipates: for any velocities u of the boundary the force the
fluid exerts, F = D u, does negative work, uᵀ D u > 0.  The boundary
element discretisation (paper Eqs. (A10)–(A11)) gives nodal tractions
t = G⁻¹ u and nodal forces (M ⊗ I) t, so its drag matrix is
D = (M ⊗ I) G⁻¹ [μ] and its dissipation uᵀ D u = uᵀ S u with S the symmetric
part of D.  While the mesh resolves the flow between the elements S is
positive definite; when a hair comes within a fraction of an element of
another element (a floppy hair folding round the flagellum's free end) the
quadrature of G no longer resolves the gap and S can acquire negative
eigenvalues.  The FSI step's equations then lose the viscous damping that
makes them well posed: Newton fails, and halving the step does not help.

``drag_positivity`` evaluates S's extreme eigenvalues at one geometry
(one assembly of G, one LU, one symmetric eigensolve: a few ms at
N ≈ 130 nodes).  The integrator (``fsi_integrator.FSIStepper``) calls it
only after a step has failed past its halvings, to tell a discretisation
that no longer resolves the geometry from a Newton solve that merely did
not converge, and after a step whose dissipated power came out
non-positive; ``drag_error`` is the ``DiscreteDragError`` it then raises,
one line with the remedy.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .errors import DiscreteDragError

# S counts as not positive when its smallest eigenvalue is below
# -NEGATIVE_RTOL times its largest (rounding of a positive definite S of
# N ≈ 1e2–1e3 in double precision stays far inside this)
NEGATIVE_RTOL = 1e-8


@dataclass
class DragPositivity:
    """S = sym((M ⊗ I) G⁻¹) at one geometry: its smallest and largest
    eigenvalues [μ, the 2-D viscosity], and where the smallest one's
    eigenvector lives (``nodes``: the node ids carrying 90 % of its weight,
    heaviest first; ``flag_nodes`` and ``hairs`` the flagellum nodes and the
    hair indices among them)."""

    lam_min: float
    lam_max: float
    nodes: np.ndarray
    flag_nodes: np.ndarray
    hairs: np.ndarray
    free_end: bool  # the mode includes a flagellum end node (first or last of the flagellum)

    @property
    def positive(self) -> bool:
        return bool(self.lam_min > -NEGATIVE_RTOL * abs(self.lam_max))

    def where(self) -> str:
        """Where the non-dissipating mode lives, in words."""
        parts = []
        if self.flag_nodes.size:
            end = " (an end of the flagellum)" if self.free_end else ""
            parts.append(f"flagellum node{'s' if self.flag_nodes.size > 1 else ''} "
                         f"{', '.join(map(str, self.flag_nodes[:4]))}{end}")
        if self.hairs.size:
            parts.append(f"hair{'s' if self.hairs.size > 1 else ''} {', '.join(map(str, self.hairs[:4]))}")
        return " and ".join(parts) or "no node"


def drag_spectrum(G: np.ndarray, Mb, topo) -> DragPositivity:
    """The positivity of the discrete drag of single-layer matrix ``G``
    (2N × 2N, interleaved x, y per node) and mass operator ``Mb`` (N × N,
    anything with ``@``) on topology ``topo``."""
    n2 = G.shape[0]
    Ginv = sla.lu_solve(sla.lu_factor(G), np.eye(n2))
    D = np.empty_like(Ginv)  # (M ⊗ I) G⁻¹
    D[0::2] = Mb @ Ginv[0::2]
    D[1::2] = Mb @ Ginv[1::2]
    S = 0.5 * (D + D.T)
    w, V = np.linalg.eigh(S)
    v = V[:, 0]
    weight = v[0::2] ** 2 + v[1::2] ** 2  # per node
    order = np.argsort(weight)[::-1]
    k = int(np.searchsorted(np.cumsum(weight[order]), 0.9 * weight.sum())) + 1
    nodes = order[:k]
    flag = np.asarray(topo.flag_nodes)
    in_flag = np.isin(nodes, flag)
    hair_of = np.full(topo.n_nodes, -1)
    hn = np.asarray(topo.hair_nodes)
    for h in range(hn.shape[0]):
        hair_of[hn[h, :, 1:].ravel()] = h  # (index 0 of each side is the root, a flagellum node)
    hairs = np.unique(hair_of[nodes[~in_flag]])
    hairs = hairs[hairs >= 0]
    ends = {int(flag[0]), int(flag[-1])} if topo.period is None else set()
    return DragPositivity(lam_min=float(w[0]), lam_max=float(w[-1]), nodes=nodes, flag_nodes=nodes[in_flag],
                          hairs=hairs, free_end=bool(ends & set(map(int, nodes[in_flag]))))


def drag_positivity(problem, pos_geo: np.ndarray, t: float) -> DragPositivity:
    """``drag_spectrum`` of FSI problem ``problem`` (``fsi_problem.FSIProblem``)
    at fluid geometry ``pos_geo`` [λ] of the step to time t [T]."""
    G, _, Mb = problem.fluid(pos_geo, t)
    return drag_spectrum(G, Mb, problem.topo)


def drag_error(problem, t: float, what: str, d: DragPositivity, *, power: float = float("nan")) -> DiscreteDragError:
    """The ``DiscreteDragError`` of a step to time t [T] of ``problem``:
    ``what`` went wrong there, the drag's spectrum ``d``, where its
    non-dissipating mode lives, and the settings to try (twice the contact
    range, which keeps a folding hair further off the element; twice the
    elements per wavelength), in one line.  Neither is a guarantee: a
    finer flagellum under hairs of the same elements can lose positivity
    by itself (``scripts/bench_fsi.py --drag``)."""
    n_wl = problem.params.n_per_wavelength
    delta = problem.contact.delta if problem.contact is not None else None
    widen = (f"widen the contact range (contact_delta = {2 * delta:.3g} λ, twice the {delta:.3g} λ in use) or "
             if delta is not None else "")
    cause = ("a hair folds round the flagellum's end, closer to it than the mesh resolves" if d.free_end and d.hairs.size
             else "the mesh does not resolve the flow round those nodes")
    return DiscreteDragError(
        f"the discrete drag is no longer positive at t={t:.6g} T ({what}): the smallest eigenvalue of the symmetric "
        f"part of the drag M G⁻¹ is {d.lam_min:.3g} μ (largest {d.lam_max:.3g} μ), its mode on {d.where()}; {cause}, "
        f"and the step's equations lose their viscous damping: {widen}refine the mesh "
        f"(n_per_wavelength = {2 * n_wl}, twice the {n_wl} in use)",
        t=t, lam_min=d.lam_min, lam_max=d.lam_max, power=power, Fm=problem.Fm, params=problem.params,
        n_per_wavelength=n_wl, contact_delta=delta,
        remedy={**({} if delta is None else {"contact_delta": 2 * delta}), "n_per_wavelength": 2 * n_wl})
