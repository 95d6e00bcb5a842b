"""
The live speed's window: long for a steady vehicle, short for one that changes speed.

Known answers in image space (pixels, 30 frames/s): a vehicle at exactly 50
px/s whose measured point wanders on it by 3 px with a 1 s period (a blob that
grows and shrinks) is read within 2 % once three seconds are measured, where a
one-second line fit is off by more than 5 %; a vehicle accelerating at 20
px/s^2 is read with no more lag than the one-second window's; a coasting track
publishes the speed of its last measured frame.
"""

import math

import numpy as np
import pytest
from tracking_scenes import centred_blob as blob

from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.core.tracking.live_speed import acceleration, adaptive_velocity, window_velocity
from vspeed_ros.core.tracking.tracking import Tracker

FPS = 30.0


def track(position, frames: int, hidden_from: int | None = None) -> list:
    """Track one blob at ``position(t)``; return the vehicles table of every frame."""
    tracker = Tracker(None, measure_point='centroid', gate=40.0, meas_noise=0.5)
    tables = []
    for k in range(frames):
        t = k / FPS
        hidden = hidden_from is not None and k >= hidden_from
        blobs = np.zeros(0, BLOB_DTYPE) if hidden else blob(position(t))
        tables.append(tracker.update(blobs, t, k))
    return tables


def wandering(t: float) -> float:
    """Return the measured point of a 50 px/s vehicle that wanders 3 px, 1 s period."""
    return 20.0 + 50.0 * t + 3.0 * math.sin(2.0 * math.pi * t + 0.4)


def test_a_wandering_point_on_a_steady_vehicle_averages_out():
    tables = track(wandering, 120)
    speeds = np.array([table[0]['speed'] for table in tables[90:]])
    # From 3 s on (frame 90) the window holds three periods of the wander.
    assert np.all(np.abs(speeds - 50.0) <= 0.02 * 50.0)
    # A line through the last second alone is off by more than 5 % somewhere.
    t = np.arange(120) / FPS
    xy = np.column_stack([[wandering(s) for s in t], np.full(120, 60.0)])
    short = [window_velocity(t[k - 29:k + 1], xy[k - 29:k + 1], 0.25)[0][0]
             for k in range(90, 120)]
    assert np.max(np.abs(np.array(short) - 50.0)) > 0.05 * 50.0


def test_an_accelerating_vehicle_gets_the_short_window():
    accel, v0 = 20.0, 30.0
    tables = track(lambda t: 20.0 + v0 * t + 0.5 * accel * t * t, 120)
    for k in range(90, 120):
        true = v0 + accel * k / FPS
        # A line fit reads the speed at its window's mean stamp: the 1 s window
        # lags 0.5 s (10 px/s here), the 3 s one 1.5 s (30 px/s).
        assert abs(tables[k][0]['speed'] - true) <= 1.05 * accel * 0.5
    # The parabola of the longest window finds the acceleration exactly.
    t = np.arange(90) / FPS
    xy = np.column_stack([20.0 + v0 * t + 0.5 * accel * t * t, np.zeros(90)])
    a, var = acceleration(t, xy, 0.25)
    assert a == pytest.approx(accel, rel=1e-6)
    assert a * a > 16.0 * var
    v, _, span = adaptive_velocity(t, xy, 0.25, float(t[-1]))
    assert span == 1.0
    assert v[0] == pytest.approx(v0 + accel * (t[-1] - 0.5 * (1.0 - 1.0 / FPS)), rel=1e-6)


def test_a_steady_vehicle_gets_the_longest_window():
    t = np.arange(90) / FPS
    xy = np.column_stack([20.0 + 50.0 * t, np.full(90, 60.0)])
    v, cov, span = adaptive_velocity(t, xy, 0.25, float(t[-1]))
    assert span == 3.0
    assert v == pytest.approx((50.0, 0.0), abs=1e-9)
    # The covariance of a 90-point line fit, not of a 30-point one.
    _, cov_short = window_velocity(t[-30:], xy[-30:], 0.25)
    assert cov[0, 0] < 0.1 * cov_short[0, 0]


def test_a_coasting_track_publishes_its_last_measured_speed():
    tables = track(wandering, 70, hidden_from=60)
    speeds = [table[0]['speed'] for table in tables[59:]]
    sigmas = [table[0]['speed_sigma'] for table in tables[59:]]
    assert not any(table[0]['measured'] for table in tables[60:])
    assert speeds[1:] == pytest.approx([speeds[0]] * (len(speeds) - 1), rel=1e-12)
    assert np.all(np.diff(sigmas) > 0.0)
