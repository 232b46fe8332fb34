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
