"""Reproduce the rigid-mastigoneme parts of Namdeo et al. (2011) Figs. 3, 4a
(its inset drawn as a second panel) and 4b with the BEM solver, and find the
reversal threshold H*_c.

    python scripts/fig_rigid.py            # writes docs/figures/fig3.png, fig4a.png, fig4b.png

Prints H*_c (root of U(H*) at A* = 0.05, L* = 1, Nm = 16) next to the
paper's values (about 0.06 in simulation, 0.066 from envelope theory, Eq. 9).
"""
from __future__ import annotations

import argparse

import numpy as np
from scipy.optimize import brentq
from tqdm import tqdm

from _common import FIG_DIR, cycle_U, pyplot


def reversal_threshold(A=0.05, L=1.0, Nm=16, **kw):
    """H*_c where the cycle-averaged U changes sign (brentq on the solver)."""
    return brentq(lambda H: cycle_U(A=A, L=L, H=H, Nm=Nm, **kw), 1 / 32, 3 / 32, xtol=1e-5)


def envelope_threshold():
    # root of Eq. (9): -4π² H² - 4π H + 1 = 0
    return (-4 * np.pi + np.sqrt(16 * np.pi**2 + 16 * np.pi**2)) / (8 * np.pi**2)


def _finish(plt, fig, ax, xlabel, title, name, legend_size=8, **legend_kw):
    """The axes' zero line, labels and legend, then save docs/figures/NAME."""
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("U [λ/T]")
    ax.set_title(title)
    ax.legend(fontsize=legend_size, **legend_kw)
    fig.tight_layout()
    fig.savefig(FIG_DIR / name, dpi=120)
    plt.close(fig)


def fig3(plt, quick):
    Nms = [0, 2, 4, 8, 16, 24, 32] if not quick else [0, 4, 16]
    cases = [(0.05, 1 / 16), (0.05, 1 / 8), (0.1, 1 / 16), (0.1, 1 / 8)]
    fig, ax = plt.subplots(figsize=(5, 3.8))
    for A, H in tqdm(cases, desc="fig3"):
        U = [cycle_U(A=A, H=H if n else 0.0, Nm=n) for n in Nms]
        ax.plot(Nms, U, "o-", label=f"A*={A:g}, H*={H:g}")
    _finish(plt, fig, ax, "Nm (mastigonemes per wavelength)", "Fig. 3: U vs Nm (L*=1, rigid)", "fig3.png")


def fig4a(plt, quick):
    """U vs A* for five H*; the paper's inset (U normalised by the smooth
    swimmer's, against H*, with Eq. 9) sits in a panel of its own on the right
    so that it hides none of the curves."""
    As = np.array([0.0125, 0.025, 0.05, 0.075, 0.1]) if not quick else np.array([0.025, 0.05])
    Hs = [0.0, 1 / 32, 1 / 16, 3 / 32, 1 / 8]
    fig, (ax, ins) = plt.subplots(1, 2, figsize=(9, 4), gridspec_kw={"width_ratios": [1.25, 1]})
    for H in tqdm(Hs, desc="fig4a"):
        ax.plot(As, [cycle_U(A=a, H=H) for a in As], "o-", label=f"H*={H:.4g}")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("A* = A/λ")
    ax.set_ylabel("U [λ/T]")
    ax.set_title("Fig. 4a: U vs A* (L*=1, Nm=16)", fontsize=10)
    ax.legend(fontsize=8, loc="lower left")
    Hgrid = np.linspace(0, 0.125, 6)
    for A, L, m in [(0.025, 1.0, "o"), (0.05, 1.0, "s"), (0.1, 1.0, "^"), (0.05, 3.0, "x")]:
        if quick and L > 1:
            continue
        us = [cycle_U(A=A, L=L, H=h) / cycle_U(A=A, L=L) for h in Hgrid]
        ins.plot(Hgrid, us, m + "-", ms=5, lw=1, label=f"A*={A:g}, L*={L:g}")
    ins.plot(Hgrid, -4 * np.pi**2 * Hgrid**2 - 4 * np.pi * Hgrid + 1, "k--", lw=1, label="Eq. (9)")
    ins.axhline(0, color="k", lw=0.5)
    ins.set_xlabel("H* = H/λ")
    ins.set_ylabel("U* = U / U(H*=0)")
    ins.set_title("Fig. 4a inset: normalised U vs H* (Nm=16)", fontsize=10)
    ins.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(FIG_DIR / "fig4a.png", dpi=120)
    plt.close(fig)


def fig4b(plt, quick):
    Ls = [0.5, 1, 2, 3, 4, 6] if not quick else [1, 2]
    Hs = [0.0, 1 / 16, 1 / 8]
    fig, ax = plt.subplots(figsize=(6.6, 3.8))
    for H in tqdm(Hs, desc="fig4b"):
        ax.plot(Ls, [cycle_U(L=L, H=H) for L in Ls], "o-", label=f"H*={H:.4g}")
    sheet = cycle_U(domain="periodic")
    ax.axhline(sheet, color="C0", ls=":", label="periodic sheet (H*=0)")
    # the legend sits outside the axes, right of them: inside it hid H*=1/8 at L* > 4
    _finish(plt, fig, ax, "L* = L/λ", "Fig. 4b: U vs L* (A*=0.05, Nm=16)", "fig4b.png",
            loc="center left", bbox_to_anchor=(1.02, 0.5))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer points (for a smoke run)")
    args = ap.parse_args()
    plt = pyplot()
    fig3(plt, args.quick)
    fig4a(plt, args.quick)
    fig4b(plt, args.quick)
    Hc = reversal_threshold()
    print(f"reversal threshold H*_c = {Hc:.4f}  (A*=0.05, L*=1, Nm=16, default resolution)")
    print(f"paper: ~0.06 (simulation), envelope theory Eq. (9): {envelope_threshold():.4f}")
    print(f"figures in {FIG_DIR}")


if __name__ == "__main__":
    main()
