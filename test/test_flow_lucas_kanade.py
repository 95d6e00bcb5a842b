"""Lucas-Kanade and the OpenCV baselines against known answers."""

from flow_reference import uniform
import numpy as np
import pytest

from vspeed_ros.core.flow import fill_invalid, make_flow_estimator, valid_mask
from vspeed_ros.core.flow.synthetic import endpoint_error, shifted_pair, vehicle_pair


def test_lk_single_scale_small_shift():
    prev, next_ = shifted_pair((120, 160), (0.5, 0.0), seed=1)
    flow = make_flow_estimator('lk').compute(prev, next_)
    assert endpoint_error(flow, uniform((120, 160), (0.5, 0.0))) <= 0.03
    assert valid_mask(flow).mean() > 0.9


@pytest.mark.parametrize('shift', [(0.5, 0.0), (2.0, 0.0), (1.3, -0.7)])
def test_lk_pyramid_exact_shift(shift):
    prev, next_ = shifted_pair((120, 160), shift, seed=1)
    flow = make_flow_estimator('lk_pyramid').compute(prev, next_)
    assert endpoint_error(flow, uniform((120, 160), shift)) <= 0.1


def test_lk_pyramid_vehicle():
    prev, next_, truth = vehicle_pair((240, 320), box=(80, 90, 96, 60), speed=4)
    flow = make_flow_estimator('lk_pyramid').compute(prev, next_)
    car = truth[..., 0] > 0
    assert endpoint_error(flow, truth, car) <= 0.3


def test_lk_marks_flat_region_invalid():
    prev, next_ = shifted_pair((64, 96), (0.5, 0.0), seed=7)
    # A flat band: no gradient, the structure tensor is singular there.
    prev[:, 30:60] = 0.5
    next_[:, 30:60] = 0.5
    flow = make_flow_estimator('lk', min_eigenvalue=1e-4).compute(prev, next_)
    valid = valid_mask(flow)
    assert not valid[:, 40:50].any()
    assert valid[10:-10, 5:20].all()
    assert np.isnan(flow[:, 40:50]).all()
    assert not np.isnan(fill_invalid(flow)).any()


def test_lk_zero_motion():
    prev, _ = shifted_pair((64, 80), (0.0, 0.0), seed=2)
    flow = make_flow_estimator('lk_pyramid').compute(prev, prev.copy())
    assert np.array_equal(fill_invalid(flow), np.zeros_like(flow))


@pytest.mark.parametrize('method', ['farneback', 'dis'])
@pytest.mark.parametrize('shift', [(0.5, 0.0), (2.0, 0.0)])
def test_opencv_baselines_exact_shift(method, shift):
    prev, next_ = shifted_pair((120, 160), shift, seed=1)
    flow = make_flow_estimator(method).compute(prev, next_)
    assert flow.shape == (120, 160, 2) and flow.dtype == np.float32
    assert endpoint_error(flow, uniform((120, 160), shift)) <= 0.1


@pytest.mark.parametrize('method', ['farneback', 'dis'])
def test_opencv_baselines_vehicle(method):
    prev, next_, truth = vehicle_pair((240, 320), box=(80, 90, 96, 60), speed=4)
    flow = make_flow_estimator(method).compute(prev, next_)
    assert endpoint_error(flow, truth, truth[..., 0] > 0) <= 0.3
