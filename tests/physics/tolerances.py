"""Tolerances for the physics tests, in one place (PyElastica style)."""

KERNEL_IMAGE_SUM_RTOL = 1e-4  # periodic kernel vs truncated image sum
QUADRATURE_RTOL = 1e-7  # closed-form / composite rules vs adaptive scipy.quad
BACKEND_ATOL = 1e-10  # numba vs numpy assembly of the same matrix
CIRCLE_MIN_ORDER = 1.5  # observed order of the rotating-circle torque error
TAYLOR_SHEET_RTOL = 5e-3  # |U|/(½(kA)²) - 1 at kA = 0.05 (issue 2)
SPECTRAL_MATCH_RTOL = 1e-4  # periodic BEM vs independent spectral sheet solution
NM_SATURATION_RTOL = 0.05  # U(Nm=16) vs U(Nm=32)
U_STAR_A_REL_SPREAD = 0.15  # (max-min)/|mean| of U* over A* in [0.025, 0.1] at H* = 1/8
QUADRATIC_SLOPE_TOL = 0.06  # |d ln U / d ln A - 2| at A* ~ 0.0125-0.025
# channel walls (issue 12)
CHANNEL_CONSTANT_RTOL = 1e-10  # answer vs the kernel's K_xx constant (exact up to round-off)
CHANNEL_PROXY_RTOL = 1e-6  # proxy (interpolated wall kernel) vs direct Schur complement, relative to |U|
CHANNEL_FLUX_RTOL = 1e-4  # reciprocal-theorem flux vs a cross-section integral of the field
CHANNEL_SYMMETRY_ATOL = 1e-12  # V, Ω on the centre line [λ/T, rad/T]: round-off
FAXEN_RTOL = 2e-4  # BEM cylinder drag vs Faxén's series, a/l ≤ 0.3 (series truncation ~1e-4 at 0.3)
SHEET_WALL_SPECTRAL_RTOL = 1e-4  # periodic BEM sheet + walls vs the spectral gap solution
LUBRICATION_RTOL = 5e-3  # sheet at kh = 0.2 vs lubrication; the gap to it falls like (kh)²
