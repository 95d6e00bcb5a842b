"""Red-black SOR of Horn-Schunck against known answers: Jacobi's solution, a known shift."""

import numpy as np
import pytest

from vspeed_ros.core.flow import make_flow_estimator
from vspeed_ros.core.flow.hs_kernels import hs_coefficients, hs_jacobi, hs_sor
from vspeed_ros.core.flow.synthetic import endpoint_error, shifted_pair

SHIFT = (0.6, -0.3)
INNER = (slice(10, -10), slice(10, -10))


@pytest.fixture(scope='module')
def system():
    """Return the coefficients of a texture moved by SHIFT, and Jacobi's converged flow."""
    e1, e2 = shifted_pair((60, 80), SHIFT)
    ax, ay, at = (np.empty_like(e1) for _ in range(3))
    zero = np.zeros_like(e1)
    hs_coefficients(e1, e2, zero, zero, 0.04 ** 2, False, ax, ay, at)
    u, v = hs_jacobi(ax, ay, at, zero.copy(), zero.copy(), np.empty_like(e1),
                     np.empty_like(e1), 20000)
    return ax, ay, at, u.copy(), v.copy()


@pytest.mark.parametrize('omega', [1.0, 1.5, 1.8])
def test_sor_converges_to_the_jacobi_solution(system, omega):
    ax, ay, at, ref_u, ref_v = system
    zero = np.zeros_like(ax)
    u, v = hs_sor(ax, ay, at, zero.copy(), zero.copy(), 400, omega)
    # The same discrete Horn-Schunck solution (eq. 3.8 at its fixed point)...
    assert np.abs(u - ref_u).max() < 1e-4 and np.abs(v - ref_v).max() < 1e-4
    # ...which is the known shift inside the frame.
    assert np.hypot(u - SHIFT[0], v - SHIFT[1])[INNER].mean() < 0.05


def test_sor_gets_closer_in_the_same_iterations(system):
    ax, ay, at, ref_u, ref_v = system
    zero = np.zeros_like(ax)
    ju, jv = hs_jacobi(ax, ay, at, zero.copy(), zero.copy(), np.empty_like(ax),
                       np.empty_like(ax), 10)
    su, sv = hs_sor(ax, ay, at, zero.copy(), zero.copy(), 10, 1.5)
    jacobi = np.hypot(ju - ref_u, jv - ref_v).mean()
    sor = np.hypot(su - ref_u, sv - ref_v).mean()
    # 10 red-black SOR sweeps are at least 20 times closer than 10 Jacobi sweeps.
    assert sor * 20 < jacobi


def test_omega_one_is_red_black_gauss_seidel_by_hand():
    # 3x3 system, one red then one black pass of eq. 3.8 written out in numpy.
    rng = np.random.default_rng(3)
    ax, ay, at = (rng.uniform(-0.5, 0.5, (3, 3)).astype(np.float32) for _ in range(3))
    u = rng.uniform(-1, 1, (3, 3)).astype(np.float32)
    v = rng.uniform(-1, 1, (3, 3)).astype(np.float32)
    expected_u, expected_v = u.astype(np.float64), v.astype(np.float64)
    weights = np.array([[1 / 12, 1 / 6, 1 / 12], [1 / 6, 0, 1 / 6], [1 / 12, 1 / 6, 1 / 12]])
    for colour in (0, 1):
        for i in range(3):
            for j in range(3):
                if (i + j) % 2 != colour:
                    continue
                rows = [max(i - 1, 0), i, min(i + 1, 2)]
                cols = [max(j - 1, 0), j, min(j + 1, 2)]
                ubar = (weights * expected_u[np.ix_(rows, cols)]).sum()
                vbar = (weights * expected_v[np.ix_(rows, cols)]).sum()
                p = ax[i, j] * ubar + ay[i, j] * vbar + at[i, j]
                expected_u[i, j] = ubar - ax[i, j] * p
                expected_v[i, j] = vbar - ay[i, j] * p
    hs_sor(ax, ay, at, u, v, 1, 1.0)
    np.testing.assert_allclose(u, expected_u, atol=1e-6)
    np.testing.assert_allclose(v, expected_v, atol=1e-6)


def test_pyramid_with_a_sor_finest_level_recovers_a_known_warp():
    e1, e2 = shifted_pair((120, 160), (1.3, -0.7))
    truth = np.zeros(e1.shape + (2,), np.float32)
    truth[..., 0], truth[..., 1] = 1.3, -0.7
    inner = np.zeros(e1.shape, bool)
    inner[16:-16, 16:-16] = True
    jacobi = make_flow_estimator('hs_pyramid', warm_start=False).compute(e1, e2)
    sor = make_flow_estimator('hs_pyramid', warm_start=False, fine_sor_omega=1.5,
                              iterations=5).compute(e1, e2)
    assert endpoint_error(sor, truth, inner) < 0.06
    assert abs(endpoint_error(sor, truth, inner) - endpoint_error(jacobi, truth, inner)) < 0.02


def test_relaxation_out_of_range_is_refused():
    with pytest.raises(ValueError, match='fine_sor_omega'):
        make_flow_estimator('hs_pyramid', fine_sor_omega=2.0)


def half_sweeps(ax, ay, at, u, v, iterations, omega):
    """Return red-black SOR by whole half sweeps over the frame, in numpy (float64)."""
    u, v = u.astype(np.float64), v.astype(np.float64)
    height, width = ax.shape
    rows = np.clip(np.arange(height)[:, None] + np.array([-1, 0, 1]), 0, height - 1)
    cols = np.clip(np.arange(width)[:, None] + np.array([-1, 0, 1]), 0, width - 1)
    weights = np.array([[1 / 12, 1 / 6, 1 / 12], [1 / 6, 0, 1 / 6], [1 / 12, 1 / 6, 1 / 12]])
    for _ in range(iterations):
        for colour in (0, 1):
            # Row by row (the corners of the colour above are read updated).
            for i in range(height):
                for j in range((colour + i) % 2, width, 2):
                    block = np.ix_(rows[i], cols[j])
                    ubar = (weights * u[block]).sum()
                    vbar = (weights * v[block]).sum()
                    p = ax[i, j] * ubar + ay[i, j] * vbar + at[i, j]
                    u[i, j] += omega * (ubar - ax[i, j] * p - u[i, j])
                    v[i, j] += omega * (vbar - ay[i, j] * p - v[i, j])
    return u, v


@pytest.mark.parametrize('shape', [(2, 2), (5, 4), (9, 13), (16, 11)])
@pytest.mark.parametrize('iterations', [1, 2, 3, 8, 11])
def test_sweeps_equal_whole_half_sweeps_written_in_numpy(shape, iterations):
    # Several sweeps of every size down to 2x2: the result is that of whole
    # red, then black, half sweeps, one after another, in float64.
    rng = np.random.default_rng(shape[0] * 100 + iterations)
    ax, ay, at = (rng.uniform(-0.5, 0.5, shape).astype(np.float32) for _ in range(3))
    u = rng.uniform(-1, 1, shape).astype(np.float32)
    v = rng.uniform(-1, 1, shape).astype(np.float32)
    expected_u, expected_v = half_sweeps(ax, ay, at, u, v, iterations, 1.6)
    hs_sor(ax, ay, at, u, v, iterations, 1.6)
    np.testing.assert_allclose(u, expected_u, atol=2e-5)
    np.testing.assert_allclose(v, expected_v, atol=2e-5)


def test_sweeps_at_once_equal_one_sweep_at_a_time(system):
    ax, ay, at, _, _ = system
    rng = np.random.default_rng(7)
    u = rng.uniform(-1, 1, ax.shape).astype(np.float32)
    v = rng.uniform(-1, 1, ax.shape).astype(np.float32)
    one_u, one_v = u.copy(), v.copy()
    for _ in range(13):
        hs_sor(ax, ay, at, one_u, one_v, 1, 1.5)
    hs_sor(ax, ay, at, u, v, 13, 1.5)
    np.testing.assert_array_equal(u, one_u)
    np.testing.assert_array_equal(v, one_v)
