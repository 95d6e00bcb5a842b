"""Per-vehicle speed and heading over the well-measured span (known answers)."""

import math

import numpy as np
import pytest

from vspeed_ros.core.tracking.speed import heading_degrees, vehicle_speed


def line(n=40, fps=25.0, vx=12.0, vy=-5.0, ax=0.0):
    t = np.arange(n) / fps
    return t, 3.0 + vx * t + 0.5 * ax * t ** 2, -1.0 + vy * t


def test_constant_velocity_exact():
    t, x, y = line()
    est = vehicle_speed(t, x, y, np.ones(len(t), bool))
    assert est.speed == pytest.approx(13.0, rel=1e-12)
    assert est.speed_path == pytest.approx(13.0, rel=1e-12)
    assert est.speed_fit == pytest.approx(13.0, rel=1e-12)
    assert est.method == 'fit'
    assert est.heading == pytest.approx(math.atan2(-5.0, 12.0))
    assert est.distance == pytest.approx(13.0 * t[-1])
    assert est.duration == pytest.approx(t[-1])
    assert est.n_measured == len(t)


def test_uniform_acceleration_gives_the_mean_speed():
    t, x, y = line(vx=10.0, vy=0.0, ax=4.0)
    est = vehicle_speed(t, x, y, np.ones(len(t), bool))
    mean = 10.0 + 4.0 * t[-1] / 2.0
    assert est.speed_path == pytest.approx(mean, rel=1e-9)
    assert est.speed_fit == pytest.approx(mean, rel=1e-9)


def test_only_measured_frames_count():
    t, x, y = line(n=50)
    measured = np.ones(50, bool)
    measured[:10] = measured[-5:] = False
    x = x.copy()
    x[:10] += 7.0            # clipped frames: wrong positions, ignored
    est = vehicle_speed(t, x, y, measured)
    assert est.speed == pytest.approx(13.0, rel=1e-12)
    assert est.first_stamp == pytest.approx(t[10])
    assert est.last_stamp == pytest.approx(t[44])
    assert est.n_measured == 35


def test_fit_resists_noise_and_an_outlier_where_the_path_does_not():
    rng = np.random.default_rng(3)
    t, x, y = line(n=60)
    x = x + rng.normal(0.0, 0.15, len(t))
    y = y + rng.normal(0.0, 0.15, len(t))
    x[30] += 5.0
    est = vehicle_speed(t, x, y, np.ones(len(t), bool))
    assert est.method == 'fit'
    assert est.speed == pytest.approx(13.0, rel=0.01)
    assert est.speed_path > 13.0 * 1.05      # noise lengthens the summed path


def test_turning_track_takes_the_path_estimate():
    # A quarter circle of radius 20 m at 10 m/s.
    t = np.linspace(0.0, math.pi / 2 * 20.0 / 10.0, 80)
    x, y = 20.0 * np.cos(t / 2.0), 20.0 * np.sin(t / 2.0)
    est = vehicle_speed(t, x, y, np.ones(len(t), bool))
    assert est.method == 'path'
    assert est.speed == pytest.approx(10.0, rel=1e-3)
    assert est.speed_fit < 9.8         # the chord of the arc over the time
    forced = vehicle_speed(t, x, y, np.ones(len(t), bool), method='fit')
    assert forced.method == 'fit' and forced.speed == pytest.approx(est.speed_fit)


def test_too_short_span_has_no_speed():
    t, x, y = line(n=4)
    est = vehicle_speed(t, x, y, np.ones(4, bool), min_frames=5)
    assert math.isnan(est.speed) and est.method == 'none' and est.n_measured == 4
    none = vehicle_speed(t, x, y, np.zeros(4, bool))
    assert none.n_measured == 0 and math.isnan(none.heading)


def test_bad_input_raises():
    t, x, y = line(n=10)
    with pytest.raises(ValueError, match='method'):
        vehicle_speed(t, x, y, np.ones(10, bool), method='median')
    with pytest.raises(ValueError, match='one length'):
        vehicle_speed(t, x[:5], y, np.ones(10, bool))
    with pytest.raises(ValueError, match='increase'):
        vehicle_speed(t[::-1], x, y, np.ones(10, bool))


def test_heading_degrees():
    assert heading_degrees(math.pi / 2) == pytest.approx(90.0)
    assert heading_degrees(-math.pi / 2) == pytest.approx(270.0)
    assert math.isnan(heading_degrees(float('nan')))
