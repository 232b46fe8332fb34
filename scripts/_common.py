"""Shared helpers for the figure and benchmark scripts."""
from __future__ import annotations

import functools
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
FIG_DIR = ROOT / "docs" / "figures"
sys.path.insert(0, str(ROOT))

from flagenv.physics import RigidBEM, SwimmerParams  # noqa: E402
from flagenv.physics.params import default_n_per_hair  # noqa: E402


@functools.lru_cache(maxsize=None)
def cycle_U(A=0.05, L=1.0, H=0.0, Nm=16, domain="finite", mode="paper", phases=16, n_per_wavelength=64,
            n_per_hair=None):
    """Cycle-averaged U [λ/T] of a rigid-hair swimmer (cached)."""
    if n_per_hair is None:
        n_per_hair = default_n_per_hair(H, Nm)
    p = SwimmerParams(A=A, L=L, H=H, Nm=Nm if H > 0 else 0, domain=domain, mode=mode, phases=phases,
                      n_per_wavelength=n_per_wavelength, n_per_hair=n_per_hair)
    return RigidBEM(p).cycle().U


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    FIG_DIR.mkdir(parents=True, exist_ok=True)
    return plt
