"""Exceptions raised by the physics core.

Each carries enough of the state in its message (and attributes) to reproduce
the failure; none is ever swallowed into a silent result.
"""
from __future__ import annotations


class NearContactError(ValueError):
    """Two elements that are not neighbours come closer than the quadrature can
    integrate accurately (or an element has collapsed)."""


class SolverError(RuntimeError):
    """A solve produced non-finite numbers or an ill-conditioned system."""

    def __init__(self, message: str, **state):
        super().__init__(message)
        self.state = state


class ConvergenceError(SolverError):
    """An iteration (Newton, cycle-to-cycle) did not reach its tolerance."""


class BeatBudgetError(ConvergenceError):
    """A periodic-state solve reached its beat budget (``max_beats``) before
    the hair state became periodic.  ``state["result"]`` is the cycle result
    of the last beat (not converged); the message is one line with the
    beats, the last U and the state residual."""


class DiscreteDragError(SolverError):
    """The discretised fluid no longer dissipates at a step's geometry: the
    discrete drag (M ⊗ I) G⁻¹ has lost positivity (``fsi_drag``), or the
    step's dissipated power came out non-positive.  Typically a hair is
    closer to an element than the mesh resolves (a floppy hair folding round the
    flagellum's free end); the remedy is resolution (more elements per
    wavelength) or a wider contact range, not more Newton iterations.
    ``state`` holds ``t`` [T], ``lam_min`` and ``lam_max`` (the extreme
    eigenvalues of the drag's symmetric part [μ]), ``power`` (NaN where the
    step did not converge), ``n_per_wavelength`` and ``contact_delta`` [λ]
    (the values in use; None without contact) and ``remedy`` (twice each:
    the settings to try)."""
