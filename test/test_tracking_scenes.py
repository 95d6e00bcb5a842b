"""Tracking and speeds on synthetic blob sequences with exact truth."""

import math

import numpy as np
import pytest
from tracking_scenes import (blob_frames, Car, merge_touching, road_camera, split_in_two,
                             with_gap)

from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.core.tracking.speed import vehicle_speed
from vspeed_ros.core.tracking.tracking import Tracker

FPS = 30.0


def run(frames, mapping=None, **options):
    """Track ``(stamp, blobs)`` frames; return [(history, estimate)] by id."""
    # Exact boxes: their bottom centre is the ground contact point.
    options.setdefault('measure_point', 'bottom_centre')
    tracker = Tracker(road_camera() if mapping is None else mapping, **options)
    for i, (t, blobs) in enumerate(frames):
        tracker.update(blobs, t, i)
    out = []
    for hist in sorted(tracker.finish(), key=lambda h: h.track_id):
        a = hist.arrays()
        out.append((hist, vehicle_speed(a['t'], a['x'], a['y'], a['measured'])))
    return out


def true_mean_speed(car, t0, t1):
    """Return a car's mean speed over [t0, t1] (uniform acceleration)."""
    return car.speed + car.accel * ((t0 + t1) / 2.0 - car.t_start)


def heading_error(a_deg, b_deg):
    return abs((a_deg - b_deg + 180.0) % 360.0 - 180.0)


def match(results, cars):
    """Pair each car with the track that starts nearest its first position."""
    pairs = []
    for car in cars:
        def distance(item):
            hist = item[0]
            x, y = car.position(hist.t[0])
            return math.hypot(hist.x[0] - x, hist.y[0] - y)
        pairs.append((car, min(results, key=distance)))
    return pairs


def check_speeds(results, cars, rel=0.01, heading_deg=5.0):
    assert len(results) == len(cars), [h.track_id for h, _ in results]
    assert len({h.track_id for h, _ in results}) == len(cars)
    for car, (hist, est) in match(results, cars):
        truth = true_mean_speed(car, est.first_stamp, est.last_stamp)
        assert est.speed == pytest.approx(truth, rel=rel), (hist.track_id, est)
        assert heading_error(math.degrees(est.heading), car.heading_deg) < heading_deg


def test_one_vehicle_one_id_speed_within_one_percent():
    car = Car(-2.0, 3.0, 90.0, 15.0)
    results = run(blob_frames([car], FPS, 60))
    check_speeds(results, [car], rel=0.01, heading_deg=1.0)
    hist, est = results[0]
    assert hist.frame == list(range(60))   # tracked from its first blob on
    assert est.method == 'fit'
    assert est.speed_path == pytest.approx(15.0, rel=0.01)


def test_several_vehicles_both_directions():
    cars = [Car(-3.5, 3.0, 90.0, 14.0), Car(-1.2, 8.0, 90.0, 20.0),
            Car(1.2, 45.0, 270.0, 11.0), Car(3.5, 38.0, 270.0, 16.0)]
    check_speeds(run(blob_frames(cars, FPS, 60)), cars)


def test_accelerating_vehicle_mean_speed():
    car = Car(1.5, 4.0, 88.0, 8.0, accel=3.0)
    results = run(blob_frames([car], FPS, 75))
    check_speeds(results, [car])
    hist, _ = results[0]
    # The filtered speed follows the acceleration: later faster than earlier.
    assert hist.speed[-1] > hist.speed[10] + 3.0 * (hist.t[-1] - hist.t[10]) * 0.8


def test_two_vehicles_passing_keep_their_ids_without_spike():
    cars = [Car(-0.8, 6.0, 90.0, 15.0), Car(0.8, 36.0, 270.0, 15.0)]
    frames = [(t, merge_touching(b)) for t, b in blob_frames(cars, FPS, 60)]
    assert any(len(b) == 1 for _, b in frames[5:55])    # they do merge
    results = run(frames)
    check_speeds(results, cars, rel=0.02)
    for hist, est in results:
        speeds = np.asarray(hist.speed[5:])
        assert np.all(np.abs(speeds - 15.0) < 0.15 * 15.0), hist.track_id
        assert not all(hist.measured)                   # merged frames not measured


def test_split_blob_is_merged_back():
    car = Car(-2.0, 4.0, 90.0, 12.0)
    frames = []
    for i, (t, blobs) in enumerate(blob_frames([car], FPS, 60)):
        frames.append((t, split_in_two(blobs) if 10 <= i < 40 and i % 3 else blobs))
    results = run(frames)
    check_speeds(results, [car], rel=0.02)


def test_vehicle_entering_and_leaving_is_measured_only_while_whole():
    car = Car(-20.0, 18.0, 0.0, 14.0)   # crosses the view from left to right
    frames = blob_frames([car], FPS, 100)
    clipped = [bool(b['clipped'][0]) for _, b in frames if len(b)]
    assert clipped[0] and clipped[-1] and not all(clipped)
    results = run(frames)
    # Crossing the view, the box's middle column is not the ground point's
    # (the roof corners spread wider in perspective): 1.2 % here.
    check_speeds(results, [car], rel=0.02)
    hist, est = results[0]
    a = hist.arrays()
    assert not a['measured'][0] and not a['measured'][-1]
    assert est.n_measured == int(np.sum(a['measured']))


def test_coasting_through_a_gap_keeps_the_id():
    car = Car(-2.0, 4.0, 90.0, 15.0)
    frames = blob_frames([car], FPS, 60)
    gap = with_gap(frames, 25, 31)
    results = run(gap, max_coast_s=0.5)
    check_speeds(results, [car])
    assert sum(not m for m in results[0][0].measured) == 6


def test_gap_longer_than_timeout_ends_the_track():
    car = Car(-2.0, 4.0, 90.0, 12.0)
    frames = blob_frames([car], FPS, 60)
    gap = with_gap(frames, 20, 40)
    results = run(gap, max_coast_s=0.3)
    assert [h.track_id for h, _ in results] == [1, 2]


def test_birth_needs_min_hits_consecutive_frames():
    car = Car(-2.0, 4.0, 90.0, 12.0)
    frames = blob_frames([car], FPS, 10)
    tracker = Tracker(road_camera(), min_hits=3)
    live = [len(tracker.update(b, t, i)) for i, (t, b) in enumerate(frames)]
    assert live == [0, 0] + [1] * 8
    # A blob seen twice only never becomes a vehicle.
    short = Tracker(road_camera(), min_hits=3)
    for i, (t, b) in enumerate(frames[:2] + [(f[0], np.zeros(0, BLOB_DTYPE))
                                             for f in frames[2:]]):
        short.update(b, t, i)
    assert short.finish() == []


def test_vehicle_table_rows():
    car = Car(-2.0, 4.0, 90.0, 15.0)
    tracker = Tracker(road_camera(), measure_point='bottom_centre')
    for i, (t, b) in enumerate(blob_frames([car], FPS, 30)):
        table = tracker.update(b, t, i)
    row = table[0]
    assert row['id'] == 1 and row['measured'] == 1
    assert row['speed'] == pytest.approx(15.0, rel=0.03)
    assert math.degrees(row['heading']) == pytest.approx(90.0, abs=3.0)
    x, y = car.position(29 / FPS)
    assert row['y'] == pytest.approx(y - car.length / 2, abs=0.6)   # near bumper
    assert row['age'] == pytest.approx(29 / FPS)
    assert row['distance'] == pytest.approx(15.0 * 29 / FPS, rel=0.05)


def test_image_space_tracking_in_pixels_per_second():
    # A blob moving 3 px/frame right and 1 px/frame down: 90 px/s, 30 px/s.
    frames = []
    for i in range(40):
        b = np.zeros(1, BLOB_DTYPE)
        b['x0'], b['y0'], b['w'], b['h'] = 100 + 3 * i, 200 + i, 30, 20
        b['u'], b['v'], b['area'] = b['x0'] + 14.5, b['y0'] + 9.5, 600
        frames.append((i / FPS, b))
    tracker = Tracker(None, gate=50.0, meas_noise=1.0)
    for i, (t, b) in enumerate(frames):
        tracker.update(b, t, i)
    (hist,) = tracker.finish()
    a = hist.arrays()
    est = vehicle_speed(a['t'], a['x'], a['y'], a['measured'])
    assert est.speed == pytest.approx(math.hypot(90.0, 30.0), rel=1e-9)
    # Image space: heading from +u toward +v (v points down).
    assert math.degrees(est.heading) == pytest.approx(math.degrees(math.atan2(30, 90)))


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match='measure point'):
        Tracker(None, measure_point='roof')
    with pytest.raises(ValueError, match='BLOB_DTYPE'):
        Tracker(None).update(np.zeros(3), 0.0, 0)
