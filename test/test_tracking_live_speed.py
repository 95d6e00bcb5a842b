"""
The live velocity of the vehicles table: a line fit of the recent measured positions.

Image space (pixels, 10 frames/s): a vehicle at exactly 50 px/s whose first two
blobs are 20 px off (a blob growing as the vehicle enters). Once the bad
frames are left out of the fit as outliers the table's speed is the exact one, while
the Kalman filter still carries the start; before five measured frames it is
the filter's.
"""

import math

import pytest
from tracking_scenes import centred_blob as blob

from vspeed_ros.core.tracking.tracking import Tracker

FPS = 10.0
SPEED = 50.0   # px/s along +u


def run(frames: int) -> tuple[Tracker, list]:
    """Track the vehicle for ``frames`` frames; return the tracker and every table."""
    tracker = Tracker(None, measure_point='centroid', gate=40.0, meas_noise=0.5)
    tables = []
    for k in range(frames):
        u = 20.0 + SPEED * k / FPS + (20.0 if k < 2 else 0.0)
        tables.append(tracker.update(blob(u), k / FPS, k))
    return tracker, tables


def test_the_table_speed_is_the_line_fit_of_the_last_second():
    tracker, tables = run(30)
    (track,) = tracker._tracks
    # Frame 29: the window (t >= 1.9 s) holds only exact positions.
    row = tables[-1][0]
    assert row['speed'] == pytest.approx(SPEED, abs=1e-3)
    assert (row['vx'], row['vy']) == pytest.approx((SPEED, 0.0), abs=1e-3)
    assert row['heading'] == pytest.approx(0.0, abs=1e-6)
    # The filter has not forgotten the start as fast: its speed is another number.
    assert abs(math.hypot(*track.s[2:4]) - SPEED) > 1e-2


def test_before_five_measured_frames_the_table_speed_is_the_filters():
    tracker, tables = run(4)
    (track,) = tracker._tracks
    row = tables[-1][0]
    assert row['speed'] == pytest.approx(math.hypot(*track.s[2:4]), rel=1e-6)
    hist = track.history
    # The history records what the table carried, frame by frame.
    assert hist.speed[-1] == pytest.approx(row['speed'], rel=1e-6)
