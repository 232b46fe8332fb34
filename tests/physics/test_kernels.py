import numpy as np
import pytest

from flagenv.physics.kernels import FreeSpaceKernel, PeriodicKernel, free_space

from .tolerances import KERNEL_IMAGE_SUM_RTOL


def image_sum(dx, dy, a, n_images):
    """Σ_n G(x - n a e_x) for |n| <= n_images, symmetric truncation."""
    n = np.arange(-n_images, n_images + 1)
    comps = free_space(dx - n * a, dy + 0.0 * n)
    return [c.sum() for c in comps]


@pytest.mark.parametrize("a", [1.0, 2.0])
def test_periodic_kernel_matches_image_sum_up_to_constants(a):
    # Differences between two field points cancel the divergent constants of
    # the image sum (Σ -ln|n a| in every diagonal entry, Σ 1 in K_xx).
    ker = PeriodicKernel(a)
    p0 = (0.13 * a, 0.07)
    pts = [(0.31 * a, -0.2), (-0.45 * a, 0.33), (0.05 * a, 0.9)]
    n_img = 200000
    ref0 = image_sum(*p0, a, n_img)
    k0 = ker.evaluate(np.array(p0[0]), np.array(p0[1]))
    for p in pts:
        ref = image_sum(*p, a, n_img)
        k = ker.evaluate(np.array(p[0]), np.array(p[1]))
        for c in range(3):
            expect = ref[c] - ref0[c]
            got = float(k[c] - k0[c])
            assert got == pytest.approx(expect, rel=KERNEL_IMAGE_SUM_RTOL, abs=KERNEL_IMAGE_SUM_RTOL)


def test_periodic_kernel_is_periodic_and_decays_in_y():
    ker = PeriodicKernel(1.0)
    x, y = np.array([0.2, 0.2 + 3.0]), np.array([0.3, 0.3])
    kxx, kxy, kyy = ker.evaluate(x, y)
    assert kxx[0] == pytest.approx(kxx[1]) and kyy[0] == pytest.approx(kyy[1])
    # far above the row: K_xy, K_yy -> 0 (no Stokes paradox in y), K_xx -> -k|y| + 1
    far = ker.evaluate(np.array([0.3]), np.array([400.0]))
    assert abs(far[1][0]) < 1e-12 and abs(far[2][0]) < 1e-9
    assert far[0][0] == pytest.approx(-2 * np.pi * 400.0 + 1.0, rel=1e-12)
    assert all(np.isfinite(c).all() for c in far)


def test_periodic_regular_part_is_smooth_at_the_origin():
    ker = PeriodicKernel(1.0)
    r = np.logspace(-9, -2, 8)
    for ang in (0.0, 0.7, 1.5):
        reg = ker.regular_part(r * np.cos(ang), r * np.sin(ang))
        for c, lim in zip(reg, (-np.log(2 * np.pi), 0.0, -np.log(2 * np.pi))):
            # the regular part tends to -ln(k) δ_ij (k = 2π/a) without blowing up
            assert np.all(np.abs(c - lim) < 1e-3)


def test_free_kernel_symmetry():
    k = FreeSpaceKernel()
    a = k.evaluate(np.array([0.3]), np.array([-0.4]))
    b = k.evaluate(np.array([-0.3]), np.array([0.4]))
    assert np.allclose(a, b)
    with pytest.raises(ValueError):
        PeriodicKernel(0.0)
