"""Flow interface: bad input and bad options are refused with a clear ValueError."""

import numpy as np
import pytest

from vspeed_ros.core.flow import (FLOW_METHODS, flow_to_complex, magnitude_squared,
                                  make_flow_estimator, to_intensity)

GOOD = np.zeros((16, 20), np.uint8)


@pytest.fixture(scope='module')
def estimator():
    """Return a default pyramid Horn-Schunck estimator."""
    return make_flow_estimator('hs_pyramid')


@pytest.mark.parametrize('prev, next_, message', [
    (GOOD, np.zeros((16, 21), np.uint8), 'differ in size'),
    (np.zeros((0, 20), np.uint8), GOOD, 'empty'),
    (GOOD, np.zeros((16, 20), np.int32), 'unsupported dtype int32'),
    (GOOD, np.zeros((16, 20), bool), 'unsupported dtype bool'),
    (np.full((16, 20), np.nan, np.float32), GOOD.astype(np.float32), 'NaN'),
    (GOOD, np.zeros((16, 20, 4), np.uint8), 'expected shape'),
    (GOOD, [[0, 1], [2, 3]], 'numpy array'),
])
def test_bad_frames_are_refused(estimator, prev, next_, message):
    with pytest.raises(ValueError, match=message):
        estimator.compute(prev, next_)


@pytest.mark.parametrize('method, options, message', [
    ('horn', {}, 'unknown flow method'),
    ('hs', {'beta': 1.0}, 'unknown option'),
    ('hs_pyramid', {'alpha': -1.0}, 'below the minimum'),
    ('hs_pyramid', {'levels': 2.5}, 'integer'),
    ('hs_pyramid', {'alpha': float('nan')}, 'finite'),
    ('hs_pyramid', {'median': 4}, 'median'),
    ('lk', {'window': 8}, 'odd'),
    ('dis', {'preset': 'slow'}, 'expected one of'),
    ('farneback', {'warm_start': 'yes'}, 'true/false'),
])
def test_bad_options_are_refused(method, options, message):
    with pytest.raises(ValueError, match=message):
        make_flow_estimator(method, **options)


@pytest.mark.parametrize('method', FLOW_METHODS)
def test_every_method_returns_float32_flow(method):
    rng = np.random.default_rng(0)
    frame = (rng.random((24, 32)) * 255).astype(np.uint8)
    flow = make_flow_estimator(method).compute(frame, frame)
    assert flow.shape == (24, 32, 2) and flow.dtype == np.float32


def test_bt601_intensity():
    bgr = np.zeros((2, 3, 3), np.uint8)
    bgr[0, 0] = (255, 0, 0)      # blue
    bgr[0, 1] = (0, 255, 0)      # green
    bgr[0, 2] = (0, 0, 255)      # red
    bgr[1, :] = 255
    intensity = to_intensity(bgr)
    np.testing.assert_allclose(intensity[0], [0.114, 0.587, 0.299], atol=1e-6)
    np.testing.assert_allclose(intensity[1], 1.0, atol=1e-6)
    np.testing.assert_allclose(to_intensity(np.full((2, 2), 65535, np.uint16)), 1.0)


def test_magnitude_and_complex():
    flow = np.zeros((2, 2, 2), np.float32)
    flow[0, 1] = (3.0, -4.0)
    flow[1, 0] = (np.nan, 1.0)
    mag2 = magnitude_squared(flow)
    assert mag2.dtype == np.float32 and mag2[0, 1] == 25.0 and mag2[0, 0] == 0.0
    assert np.isnan(mag2[1, 0])
    complex_v = flow_to_complex(flow)
    assert complex_v.shape == (2, 2) and complex_v[0, 1] == 3.0 - 4.0j
    with pytest.raises(ValueError, match='expected shape'):
        magnitude_squared(np.zeros((2, 2), np.float32))


def test_an_interrupt_numba_wrapped_in_system_error_comes_out_as_the_interrupt(monkeypatch):
    # What CPython makes of a KeyboardInterrupt raised while numba boxes a
    # kernel's result (seen on Ctrl-C in flow_node): a SystemError caused by it.
    estimator = make_flow_estimator('hs_pyramid')

    def interrupted(first, second, initial):
        raise SystemError('CPUDispatcher(hs_jacobi) returned a result with an exception '
                          'set') from KeyboardInterrupt()

    monkeypatch.setattr(estimator, '_compute', interrupted)
    with pytest.raises(KeyboardInterrupt):
        estimator.compute(GOOD, GOOD)


def test_any_other_system_error_stays_one(monkeypatch):
    estimator = make_flow_estimator('hs_pyramid')

    def broken(first, second, initial):
        raise SystemError('a bug') from ValueError('cause')

    monkeypatch.setattr(estimator, '_compute', broken)
    with pytest.raises(SystemError, match='a bug'):
        estimator.compute(GOOD, GOOD)
