"""Validation tables for the rigid-hair BEM (the README's numbers).

    python scripts/validation.py            # prints Markdown, writes docs/validation.md

1. Taylor's swimming sheet (periodic domain): U/(½(kA)²) against an
   independent spectral stream-function solution, and the fitted
   fourth-order coefficient c4 in U/c = ½ε²(1 + c4 ε² + c6 ε⁴), ε = kA.
2. Mesh convergence on the reference scene (A*=0.05, L*=1, H*=1/8, Nm=16):
   U as elements per wavelength double (hair elements scale with them),
   observed order from successive differences, error of the default.
3. Phase convergence: error of the cycle average vs phases per cycle.
4. Rotating circle: torque error vs elements (closed-form 4πμa²Ω).
"""
from __future__ import annotations

import sys

import numpy as np

from _common import ROOT, cycle_U

sys.path.insert(0, str(ROOT))
from tests.physics.analytical import sheet_speed_spectral  # noqa: E402
from tests.physics.test_bem import rotating_circle  # noqa: E402

K = 2 * np.pi


def taylor_table():
    eps = np.array([0.05, 0.1, 0.15, 0.2, 0.25, 0.3])
    bem = np.array([cycle_U(A=e / K, domain="periodic", phases=2, n_per_wavelength=128) for e in eps])
    spec = np.array([sheet_speed_spectral(e) for e in eps])
    ratio = -bem / (0.5 * eps**2)
    c = np.polyfit(eps**2, ratio, 2)  # ratio = 1 + c4 ε² + c6 ε⁴
    c_spec = np.polyfit(eps**2, -spec / (0.5 * eps**2), 2)
    lines = ["| kA | U_BEM/c | U_spectral/c | −U_BEM/(½(kA)²) | BEM vs spectral |", "|---|---|---|---|---|"]
    for e, b, s, r in zip(eps, bem, spec, ratio):
        lines.append(f"| {e:.2f} | {b:.6e} | {s:.6e} | {r:.6f} | {abs(b/s-1):.1e} |")
    lines.append("")
    lines.append(f"Fit −U/(½ε²) = c0 + c4 ε² + c6 ε⁴ (ε ≤ 0.3): BEM c0 = {c[2]:.5f}, c4 = {c[1]:.4f}, c6 = {c[0]:.3f}; "
                 f"spectral c0 = {c_spec[2]:.5f}, c4 = {c_spec[1]:.4f}, c6 = {c_spec[0]:.3f}.")
    lines.append(f"At kA = 0.05 the BEM is {abs(ratio[0]-1)*100:.2f} % below ½(kA)² (issue bound: 0.5 %).")
    return "\n".join(lines), c


def mesh_table():
    ns = [32, 64, 128, 256, 512]
    us = [cycle_U(H=0.125, n_per_wavelength=n, n_per_hair=max(3, n // 16), phases=8) for n in ns]
    us_s = [cycle_U(H=0.0, n_per_wavelength=n, phases=8) for n in ns]
    ref, ref_s = us[-1], us_s[-1]
    lines = ["| n/λ | n/hair | U (H*=1/8) | error vs finest | U (smooth) | error vs finest |", "|---|---|---|---|---|---|"]
    for i, n in enumerate(ns):
        e = "(reference)" if i == len(ns) - 1 else f"{abs(us[i]/ref - 1):.1e}"
        es = "(reference)" if i == len(ns) - 1 else f"{abs(us_s[i]/ref_s - 1):.1e}"
        lines.append(f"| {n} | {max(3, n//16)} | {us[i]:.7f} | {e} | {us_s[i]:.7f} | {es} |")
    errs = np.abs(np.array(us[:-1]) / ref - 1)
    orders = np.log2(errs[1:-1] / errs[2:])  # from n = 64 on (n = 32 uses 3 elements per hair, not 2)
    err_default = errs[1]
    errs_s = np.abs(np.array(us_s[:-1]) / ref_s - 1)
    order_s = -np.polyfit(np.log(ns[:-1]), np.log(errs_s), 1)[0]
    lines.append("")
    lines.append(f"Observed order of the error (H*=1/8, n/λ 64→128→256): {', '.join(f'{x:.2f}' for x in orders)}. "
                 f"Smooth flagellum: fitted order {order_s:.2f} (the traction is singular at the free ends), "
                 f"error at most {errs_s.max():.1e}.")
    lines.append(f"Default resolution (n/λ = 64, n/hair = 4): relative error in U = {err_default*100:.2f} % "
                 "against n/λ = 512.")
    return "\n".join(lines), orders, err_default


def phase_table():
    ref = cycle_U(H=0.125, phases=64)
    lines = ["| phases | U (H*=1/8) | relative error vs 64 phases |", "|---|---|---|"]
    for ph in (2, 4, 8, 16, 32):
        u = cycle_U(H=0.125, phases=ph)
        lines.append(f"| {ph} | {u:.9f} | {abs(u/ref-1):.1e} |")
    lines.append("")
    lines.append("The cycle average is the trapezoid rule on a periodic function: the error falls spectrally "
                 "(exponentially) in the phase count.")
    return "\n".join(lines)


def circle_table():
    ns = [16, 32, 64, 128]
    errs = []
    lines = ["| elements | torque error | u_θ error (r = 2a, 3a) |", "|---|---|---|"]
    for n in ns:
        T, u, T_ref, u_ref = rotating_circle(n)
        errs.append(abs(T - T_ref) / T_ref)
        lines.append(f"| {n} | {errs[-1]:.2e} | {np.max(np.abs(u-u_ref)/u_ref):.2e} |")
    order = -np.polyfit(np.log(ns), np.log(errs), 1)[0]
    lines.append("")
    lines.append(f"Observed order of the torque error: {order:.2f}.")
    return "\n".join(lines)


def trends_table():
    """The paper's rigid-hair trends, as numbers (A*=0.05, L*=1, Nm=16, default mesh, 16 phases)."""
    from fig_rigid import reversal_threshold

    U0 = cycle_U()
    lines = ["| paper's claim | flagenv |", "|---|---|"]
    Hc = reversal_threshold()
    lines.append(f"| reversal for H* above ≈ 0.06 (simulation), 0.066 (envelope Eq. 9) | H*_c = {Hc:.4f} |")
    us = [cycle_U(A=a, H=0.125) / cycle_U(A=a) for a in (0.025, 0.05, 0.1)]
    lines.append("| U* = U/U_f nearly independent of A* (Fig. 4a inset) | U*(H*=1/8) = "
                 + ", ".join(f"{u:.3f}" for u in us) + " at A* = 0.025, 0.05, 0.1 |")
    Hs = np.array([1 / 32, 1 / 16, 3 / 32, 1 / 8])
    ust = np.array([cycle_U(H=h) / U0 for h in Hs])
    slope, icpt = np.polyfit(Hs, ust, 1)
    resid = np.max(np.abs(ust - (slope * Hs + icpt)))
    lines.append(f"| U* linear in H* | U* = {icpt:.3f} {slope:+.2f} H* over H* ∈ [1/32, 1/8], max residual {resid:.3f} |")
    for H in (0.0, 0.125):
        sl = np.log(cycle_U(A=0.025, H=H) / cycle_U(A=0.0125, H=H)) / np.log(2)
        lines.append(f"| U ∝ A² at small A* (H* = {H:g}) | d ln U / d ln A* = {sl:.3f} (A* = 0.0125 → 0.025) |")
    un = [cycle_U(H=0.125, Nm=n) for n in (4, 8, 16, 24, 32)]
    lines.append("| U saturates in Nm (by Nm ≈ 16) | U(H*=1/8) at Nm = 4, 8, 16, 24, 32: "
                 + ", ".join(f"{u:.4f}" for u in un) + f" (16 vs 32: {abs(un[2]/un[4]-1):.1%}) |")
    sheet = cycle_U(domain="periodic")
    ul = [cycle_U(L=L) / sheet for L in (1.0, 2.0, 4.0, 6.0)]
    lines.append("| smooth flagellum tends to the infinite sheet as L* grows | U/U_sheet at L* = 1, 2, 4, 6: "
                 + ", ".join(f"{u:.3f}" for u in ul) + " |")
    return "\n".join(lines)


def main():
    t, c = taylor_table()
    m, o, e = mesh_table()
    out = ["# Validation of the rigid-hair BEM", "", "Generated by `python scripts/validation.py`.", "",
           "## Taylor's swimming sheet (periodic domain, n/λ = 128)", "", t, "",
           "## Mesh convergence (finite domain, A*=0.05, L*=1, Nm=16, 8 phases)", "", m, "",
           "## Phase convergence (default mesh)", "", phase_table(), "",
           "## Rotating circle (a = 0.3, closed polygon)", "", circle_table(), "",
           "## The paper's rigid-hair trends (A*=0.05, L*=1, Nm=16 unless stated; default mesh, 16 phases)", "",
           trends_table(), ""]
    text = "\n".join(out)
    print(text)
    (ROOT / "docs" / "validation.md").write_text(text)


if __name__ == "__main__":
    main()
