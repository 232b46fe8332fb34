"""Compiled corotational beam elements: the same formulas as
``beam.element_state`` (paper Eqs. (A2)–(A8)), element by element, without
the numpy temporaries.  A Newton step of the FSI evaluates the hair forces
five to ten times and the tangent about twice; on the reference scene the
numpy version cost about 1 ms of a ~9 ms step.
``tests/physics/test_beam.py`` checks this kernel against the numpy
reference to round-off."""
from __future__ import annotations

import math

import numba as nb
import numpy as np

_TWO_PI = 2.0 * math.pi


@nb.njit(cache=True, inline="always")
def _wrap(a):
    """a mapped to (−π, π], as ``beam.wrap_angle``."""
    x = math.pi - a
    return math.pi - (x - _TWO_PI * math.floor(x / _TWO_PI))


@nb.njit(cache=True)
def element_state_numba(p1, p2, th1, th2, l0, beta0, th10, th20, EA, EI, tangent, f, K, P_out):
    """Fill f (m, 6), K (m, 6, 6) (if ``tangent``) and P_out (m,) for the
    elements; all arrays (m,)-shaped or (m, 2) (positions).  Returns −1, or
    the index of an element of zero length."""
    m = l0.size
    B = np.empty((3, 6))
    Kq = np.empty((3, 3))
    for e in range(m):
        dx = p2[e, 0] - p1[e, 0]
        dy = p2[e, 1] - p1[e, 1]
        l = math.hypot(dx, dy)
        if not l > 0.0:
            return e
        c = dx / l
        s = dy / l
        rot = _wrap(math.atan2(dy, dx) - beta0[e])
        ph1 = _wrap(th1[e] - th10[e] - rot)
        ph2 = _wrap(th2[e] - th20[e] - rot)
        le0 = l0[e]
        eps = (l - le0) / le0 + (2.0 * ph1 * ph1 - ph1 * ph2 + 2.0 * ph2 * ph2) / 30.0
        P = EA[e] * eps
        g0 = 1.0 / le0
        g1 = (4.0 * ph1 - ph2) / 30.0
        g2 = (4.0 * ph2 - ph1) / 30.0
        kb = EI[e] / le0
        M1 = kb * (4.0 * ph1 + 2.0 * ph2)
        M2 = kb * (2.0 * ph1 + 4.0 * ph2)
        fq0 = P
        fq1 = P * le0 * g1 + M1
        fq2 = P * le0 * g2 + M2
        # B = ∂q/∂d: row 0 r, rows 1, 2 −z/l plus the nodal rotations
        r0, r1, r3, r4 = -c, -s, c, s
        z0, z1, z3, z4 = s, -c, -s, c
        for j in range(6):
            B[0, j] = 0.0
            B[1, j] = 0.0
            B[2, j] = 0.0
        B[0, 0] = r0
        B[0, 1] = r1
        B[0, 3] = r3
        B[0, 4] = r4
        for i in (1, 2):
            B[i, 0] = -z0 / l
            B[i, 1] = -z1 / l
            B[i, 3] = -z3 / l
            B[i, 4] = -z4 / l
        B[1, 2] += 1.0
        B[2, 5] += 1.0
        for j in range(6):
            f[e, j] = B[0, j] * fq0 + B[1, j] * fq1 + B[2, j] * fq2
        P_out[e] = P
        if not tangent:
            continue
        g = (g0, g1, g2)
        eal = EA[e] * le0
        for i in range(3):
            for j in range(3):
                Kq[i, j] = eal * g[i] * g[j]
        geo = P * le0 / 30.0
        Kq[1, 1] += 4.0 * kb + 4.0 * geo
        Kq[1, 2] += 2.0 * kb - geo
        Kq[2, 1] += 2.0 * kb - geo
        Kq[2, 2] += 4.0 * kb + 4.0 * geo
        z = (z0, z1, 0.0, z3, z4, 0.0)
        rr = (r0, r1, 0.0, r3, r4, 0.0)
        a_zz = fq0 / l
        a_rz = (fq1 + fq2) / (l * l)
        for i in range(6):
            for j in range(6):
                acc = 0.0
                for a in range(3):
                    ba = B[a, i]
                    if ba != 0.0:
                        for b in range(3):
                            acc += ba * Kq[a, b] * B[b, j]
                K[e, i, j] = acc + a_zz * z[i] * z[j] + a_rz * (rr[i] * z[j] + z[i] * rr[j])
    return -1


def element_state_compiled(p1, p2, th1, th2, l0, beta0, th10, th20, EA, EI, tangent=True):
    """``beam.element_state`` (f, K or None, P) from the compiled kernel."""
    m = l0.size
    f = np.empty((m, 6))
    K = np.empty((m, 6, 6)) if tangent else np.empty((0, 6, 6))
    P = np.empty(m)
    as1 = np.ascontiguousarray
    bad = element_state_numba(as1(p1, dtype=float), as1(p2, dtype=float), as1(th1, dtype=float), as1(th2, dtype=float),
                              as1(l0, dtype=float), as1(beta0, dtype=float), as1(th10, dtype=float), as1(th20, dtype=float),
                              as1(np.broadcast_to(EA, (m,)), dtype=float), as1(np.broadcast_to(EI, (m,)), dtype=float),
                              bool(tangent), f, K, P)
    if bad >= 0:
        raise ValueError("a beam element has collapsed to zero length")
    return f, (K if tangent else None), P
