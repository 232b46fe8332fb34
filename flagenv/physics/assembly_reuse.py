"""Reusing the blocks of the single layer that a phase does not move.

The prescribed wave y = A sin(ωt − kX) (paper Eq. (1)) travels at λ/T along
the body frame's x axis, and the rigid hairs ride on it.  At a phase Δt
later, the body frame's shape is the earlier one translated by (Δt λ, 0),
except near the two ends: a node at X that meets an earlier node at X − Δt λ
sits at that node's position translated.  The single-layer kernel depends on
x − y only, so the matrix entry of a target and a node column is the same
integral as that of their earlier images (quadrature.py's rules: the touching
/ near / far class and the panels follow from translation-invariant
quantities), as long as

* the target maps onto an earlier node (its row), and
* the column's node maps, with every element at it mapping onto an element at
  its image (the column is the integral over the node's hat function's
  support).

Everything else (the rows of the nodes that entered at one end, the columns
at the ends whose support changed) is integrated anew.  The map is found
numerically (``translation_map``: every node matched to an earlier one within
``TOL`` λ after the translation), so a scene without the symmetry simply
maps nothing and is assembled in full.  Copied entries equal the ones a full
assembly would give to round-off in the node positions (|Δx| ≲ 1e-15 λ), and
the integrated ones are summed in the full assembly's order
(``_assembly_numba.assemble_numba_update``).

Only the free-space kernel is reused (periodic domains wrap elements across
the cell, which a translation does not preserve); ``channel.ChannelBEM`` has
its own system and does not use this.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TOL = 1e-11  # [λ] a node matches an earlier one translated when within this distance
MIN_MAPPED = 0.5  # fraction of nodes that must map for a reuse to be planned


@dataclass
class ReusePlan:
    """How to build the new matrix from the old one (indices into the old).

    node_src: (n,) the old node each new node maps onto, or -1.
    col_src: (n,) the old node whose column is copied, or -1 (integrated).
    dirty_elems: the elements touching an integrated column (ascending).
    d: the translation [λ] from old to new positions.
    """

    node_src: np.ndarray
    col_src: np.ndarray
    dirty_elems: np.ndarray
    d: np.ndarray

    @property
    def n_mapped(self) -> int:
        return int((self.node_src >= 0).sum())

    @property
    def n_dirty_cols(self) -> int:
        return int((self.col_src < 0).sum())


def translation_map(pos_old: np.ndarray, pos_new: np.ndarray, d, tol: float = TOL) -> np.ndarray:
    """(n_new,) index of the old node at pos_new[i] − d (within ``tol`` λ), or -1."""
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(pos_old).query(pos_new - np.asarray(d, dtype=float)[None, :], k=1,
                                       distance_upper_bound=tol)
    return np.where(np.isfinite(dist), idx, -1).astype(np.int64)


class ShiftReuse:
    """Plans the reuse of an earlier phase's single layer (module docstring)
    for a fixed topology (``geometry.Topology``; element lists do not change
    between phases)."""

    def __init__(self, topo):
        self.topo = topo
        self.enabled = topo.period is None
        e = topo.elems
        n = topo.n_nodes
        self.n = n
        self.deg = np.bincount(e.ravel(), minlength=n)
        self._edge_keys = np.sort(np.concatenate([e[:, 0] * n + e[:, 1], e[:, 1] * n + e[:, 0]]))

    def _is_edge(self, u, v):
        k = u * self.n + v
        pos = np.searchsorted(self._edge_keys, k)
        pos = np.minimum(pos, self._edge_keys.size - 1)
        return self._edge_keys[pos] == k

    def plan(self, pos_old: np.ndarray, pos_new: np.ndarray, shifts) -> ReusePlan | None:
        """The plan for the translation among ``shifts`` ((k, 2) candidate d
        [λ]) that maps most nodes, or None when none maps ``MIN_MAPPED`` of them."""
        if not self.enabled or pos_old.shape != pos_new.shape:
            return None
        best = None
        for d in np.atleast_2d(shifts):
            src = translation_map(pos_old, pos_new, d)
            if best is None or (src >= 0).sum() > (best[0] >= 0).sum():
                best = (src, np.asarray(d, dtype=float))
        src, d = best
        if (src >= 0).sum() < MIN_MAPPED * self.n:
            return None
        e = self.topo.elems
        # an element maps when both ends map onto the two ends of an old element
        s0, s1 = src[e[:, 0]], src[e[:, 1]]
        ok = (s0 >= 0) & (s1 >= 0)
        ok[ok] = self._is_edge(s0[ok], s1[ok])
        # a column is clean when its node maps, keeps its degree and all its elements map
        bad = np.zeros(self.n, dtype=bool)
        np.logical_or.at(bad, e[~ok].ravel(), True)
        clean = (src >= 0) & ~bad
        clean[clean] = self.deg[clean] == self.deg[src[clean]]
        col_src = np.where(clean, src, -1)
        dirty_nodes = ~clean
        dirty_elems = np.nonzero(dirty_nodes[e[:, 0]] | dirty_nodes[e[:, 1]])[0].astype(np.int64)
        return ReusePlan(node_src=src, col_src=col_src.astype(np.int64), dirty_elems=dirty_elems, d=d)
