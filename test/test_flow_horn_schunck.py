"""Horn-Schunck flow against known answers: eq. 3.8 by hand, exact shifts, a vehicle."""

from flow_reference import AVERAGE, cube_derivatives, uniform
import numpy as np
import pytest
from scipy import ndimage

from vspeed_ros.core.flow import make_flow_estimator
from vspeed_ros.core.flow.synthetic import endpoint_error, shifted_pair, vehicle_pair


def reference_horn_schunck(e1, e2, alpha, iterations):
    """
    Compute the classic Horn-Schunck flow the straightforward way, float64.

    Parameters
    ----------
    e1, e2 : numpy.ndarray
        The two frames.
    alpha : float
        Smoothness weight.
    iterations : int
        Jacobi iterations.

    Returns
    -------
    tuple of numpy.ndarray
        u and v.

    """
    # Eq. 3.6: first differences averaged over the 2x2x2 cube.
    ix, iy, it = cube_derivatives(e1, e2)
    u = np.zeros_like(ix)
    v = np.zeros_like(ix)
    for _ in range(iterations):
        ubar = ndimage.convolve(u, AVERAGE, mode='nearest')
        vbar = ndimage.convolve(v, AVERAGE, mode='nearest')
        # Eq. 3.8.
        common = (ix * ubar + iy * vbar + it) / (alpha ** 2 + ix ** 2 + iy ** 2)
        u = ubar - ix * common
        v = vbar - iy * common
    return u, v


def test_classic_matches_equation_3_8():
    rng = np.random.default_rng(3)
    e1 = rng.random((24, 31)).astype(np.float32)
    e2 = np.roll(e1, 1, axis=1) + 0.01 * rng.random((24, 31)).astype(np.float32)
    est = make_flow_estimator('hs', alpha=0.3, iterations=40)
    flow = est.compute(e1, e2)
    u, v = reference_horn_schunck(e1, e2, 0.3, 40)
    assert flow.dtype == np.float32 and flow.shape == (24, 31, 2)
    scale = max(np.abs(u).max(), np.abs(v).max())
    np.testing.assert_allclose(flow[..., 0], u, rtol=0, atol=2e-6 * scale)
    np.testing.assert_allclose(flow[..., 1], v, rtol=0, atol=2e-6 * scale)


def test_classic_fails_on_large_motion():
    # Why the pyramid exists: single-scale Horn-Schunck cannot measure 2 px,
    # however many iterations it runs.
    prev, next_ = shifted_pair((120, 160), (2.0, 0.0), seed=4)
    truth = uniform((120, 160), (2.0, 0.0))
    classic = make_flow_estimator('hs', iterations=300).compute(prev, next_)
    pyramid = make_flow_estimator('hs_pyramid').compute(prev, next_)
    assert endpoint_error(classic, truth) > 0.2
    assert endpoint_error(pyramid, truth) <= 0.05


@pytest.mark.parametrize('shift', [(0.5, 0.0), (2.0, 0.0), (1.3, -0.7), (0.0, -2.0)])
def test_pyramid_exact_shift(shift):
    prev, next_ = shifted_pair((120, 160), shift, seed=1)
    flow = make_flow_estimator('hs_pyramid').compute(prev, next_)
    assert endpoint_error(flow, uniform((120, 160), shift)) <= 0.05


def test_pyramid_vehicle_over_static_road():
    prev, next_, truth = vehicle_pair((240, 320), box=(80, 90, 96, 60), speed=4)
    flow = make_flow_estimator('hs_pyramid').compute(prev, next_)
    car = truth[..., 0] > 0
    assert endpoint_error(flow, truth, car) <= 0.25
    assert endpoint_error(flow, truth, ~car) <= 0.25
    assert np.median(flow[car, 0]) == pytest.approx(4.0, abs=0.05)


@pytest.mark.parametrize('method', ['hs', 'hs_pyramid'])
def test_zero_motion_gives_zero_flow(method):
    prev, _ = shifted_pair((64, 80), (0.0, 0.0), seed=2)
    flow = make_flow_estimator(method).compute(prev, prev.copy())
    assert np.array_equal(flow, np.zeros_like(flow))


def test_warm_start_continues_and_reset_forgets():
    prev, next_ = shifted_pair((64, 80), (0.5, 0.25), seed=5)
    truth = uniform((64, 80), (0.5, 0.25))
    est = make_flow_estimator('hs', iterations=5, warm_start=True)
    first = est.compute(prev, next_)
    second = est.compute(prev, next_)
    # The second call starts where the first stopped: 10 iterations in all.
    assert endpoint_error(second, truth) < endpoint_error(first, truth)
    assert np.allclose(second, make_flow_estimator('hs', iterations=10).compute(prev, next_),
                       atol=1e-6)
    est.reset()
    assert np.array_equal(est.compute(prev, next_), first)


def test_uint8_colour_input_equals_mono():
    prev, next_ = shifted_pair((48, 64), (1.0, 0.0), seed=6)
    mono = [np.round(f * 255).astype(np.uint8) for f in (prev, next_)]
    colour = [np.repeat(m[:, :, None], 3, axis=2) for m in mono]
    est = make_flow_estimator('hs_pyramid')
    expected = est.compute(*mono)
    est.reset()
    np.testing.assert_allclose(est.compute(*colour), expected, atol=1e-4)


def test_options_report_defaults_and_overrides():
    est = make_flow_estimator('hs_pyramid', alpha=0.1, levels=3)
    assert est.options['alpha'] == 0.1 and est.options['levels'] == 3
    assert est.options['warm_start'] is True
