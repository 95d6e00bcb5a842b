"""
The live speed's standard deviation, its stable flag and the report's 95 % interval.

Known answers: a vehicle at exactly 50 px/s in image space (its sigma falls as
measured frames fill the window, rises while it coasts); a uniform vehicle
crossing a calibrated road (stable turns on once and stays on while it is
measured, the truth within two sigmas); the same scene at 1:20 (toy cars),
full size and with trucks on the same defaults (scale-free tracking); a noisy
straight track whose 95 % interval holds the true speed.
"""

import math

import numpy as np
import pytest
from tracking_scenes import blob_frames, Car, centred_blob as blob, K, road_camera

from vspeed_ros.core.camera.camera import CameraModel
from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.core.output.report import build_report, validate_report, vehicle_record
from vspeed_ros.core.tracking.speed import vehicle_speed
from vspeed_ros.core.tracking.tracking import Tracker

FPS = 10.0
SPEED = 50.0   # px/s along +u


def test_sigma_shrinks_while_measured_and_grows_while_coasting():
    tracker = Tracker(None, measure_point='centroid')
    tables = []
    for k in range(35):
        # Frames 30-34: no blob (the vehicle hidden), the track coasts.
        blobs = blob(20.0 + SPEED * k / FPS) if k < 30 else np.zeros(0, BLOB_DTYPE)
        tables.append(tracker.update(blobs, k / FPS, k))
    (hist,) = tracker.live_histories
    sigma = np.asarray(hist.speed_sigma)
    # Measured: the window fills (5 frames at frame 4), the sigma falls.
    assert sigma[10] < sigma[6] < sigma[4] < sigma[1]
    assert np.max(sigma[10:30]) < sigma[6]
    assert hist.speed[29] == pytest.approx(SPEED, rel=1e-6)
    # Coasting: it rises on every frame.
    assert not any(hist.measured[30:])
    assert np.all(np.diff(sigma[29:35]) > 0.0)
    # The vehicles table carries the same numbers.
    row = tables[-1][0]
    assert row['speed_sigma'] == pytest.approx(sigma[-1], rel=1e-6)
    assert row['stable'] == int(hist.stable[-1])
    assert 0.0 < row['heading_sigma'] < 0.1


def stable_runs(flags):
    """Return the number of False -> True switches of a flag sequence."""
    flags = [bool(f) for f in flags]
    return sum(1 for a, b in zip(flags, flags[1:]) if b and not a)


def test_stable_never_flickers_on_a_uniform_vehicle():
    car = Car(-20.0, 18.0, 0.0, 14.0)   # crosses the view from left to right
    tracker = Tracker(road_camera(), measure_point='bottom_centre')
    for i, (t, blobs) in enumerate(blob_frames([car], 30.0, 100)):
        tracker.update(blobs, t, i)
    (hist,) = tracker.finish()
    a = hist.arrays()
    assert stable_runs(a['stable']) == 1
    # Once stable it stays so while measured, and from within 1 s of its first
    # measured frame.
    first = int(np.argmax(a['stable']))
    measured = np.flatnonzero(a['measured'])
    assert a['stable'][first:measured[-1] + 1].all()
    assert a['t'][first] - a['t'][measured[0]] <= 1.0
    # The truth (14 m/s) lies within two sigmas on every stable frame.
    stable = a['stable']
    assert np.all(np.abs(a['speed'][stable] - 14.0) <= 2.0 * a['speed_sigma'][stable])


def scaled_scene(scale: float, cars: list) -> tuple[CameraModel, list]:
    """Return the test camera and cars with every length times ``scale``."""
    camera = CameraModel.looking_at([0.0, -10.0 * scale, 8.0 * scale],
                                    [0.0, 15.0 * scale, 0.0], K, 640, 480)
    return camera, [Car(c.x0 * scale, c.y0 * scale, c.heading_deg, c.speed * scale,
                        length=c.length * scale, width=c.width * scale,
                        height=c.height * scale) for c in cars]


@pytest.mark.parametrize('scale, kind', [(0.05, 'toy 1:20'), (1.0, 'car'), (1.0, 'truck')])
def test_same_defaults_at_three_scales(scale, kind):
    size = {'length': 11.0, 'width': 2.5, 'height': 3.5} if kind == 'truck' else {}
    # Four lanes of 3.5 m, two each way.
    base = [Car(-5.25, 3.0, 90.0, 14.0, **size), Car(-1.75, 20.0, 90.0, 20.0, **size),
            Car(1.75, 45.0, 270.0, 11.0, **size), Car(5.25, 30.0, 270.0, 16.0, **size)]
    camera, cars = scaled_scene(scale, base)
    tracker = Tracker(camera, measure_point='bottom_centre', stitch_s=2.0)
    for i, (t, blobs) in enumerate(blob_frames(cars, 30.0, 60, camera)):
        tracker.update(blobs, t, i)
    hists = tracker.finish()
    assert len(hists) == len(cars) == len({h.track_id for h in hists})
    for car in cars:
        hist = min(hists, key=lambda h: math.hypot(h.x[0] - car.position(h.t[0])[0],
                                                   h.y[0] - car.position(h.t[0])[1]))
        a = hist.arrays()
        est = vehicle_speed(a['t'], a['x'], a['y'], a['measured'])
        assert est.speed == pytest.approx(car.speed, rel=0.01), (kind, car)


def test_speed_interval_covers_the_truth_on_noisy_tracks():
    rng = np.random.default_rng(7)
    t = np.arange(60) / 30.0
    covered = []
    for _ in range(200):
        x = 15.0 * t + rng.normal(0.0, 0.2, t.size)
        y = 2.0 + rng.normal(0.0, 0.2, t.size)
        est = vehicle_speed(t, x, y, np.ones(t.size, bool))
        low, high = est.interval
        assert low < est.speed < high
        assert high - low < 0.2 * 15.0
        covered.append(low <= 15.0 <= high)
    assert np.mean(covered) >= 0.9


def test_report_points_carry_what_was_published():
    car = Car(-2.0, 3.0, 90.0, 15.0)
    tracker = Tracker(road_camera(), measure_point='bottom_centre')
    published = {}
    for i, (t, blobs) in enumerate(blob_frames([car], 30.0, 60)):
        for row in tracker.update(blobs, t, i):
            published[i] = (float(row['speed']), float(row['speed_sigma']), bool(row['stable']))
    (hist,) = tracker.finish()
    a = hist.arrays()
    entry = vehicle_record(hist, vehicle_speed(a['t'], a['x'], a['y'], a['measured']))
    validate_report(build_report('scene', 30.0, 60, None, [entry]))
    low, high = entry['speed_interval_mps']
    assert low <= 15.0 <= high and low <= entry['speed_mps'] <= high
    for point in entry['trajectory']:
        if point['frame'] in published:
            speed, sigma, stable = published[point['frame']]
            assert point['speed_mps'] == pytest.approx(speed, abs=1e-3)
            assert point['speed_sigma_mps'] == pytest.approx(sigma, abs=1e-3)
            assert point['stable'] is stable
    assert entry['trajectory'][-1]['stable'] is True


def crossing_results(scale: float) -> list:
    """Track a vehicle leaving the view on the right as another enters there in the next lane."""
    base = [Car(-20.0, 18.0, 0.0, 14.0), Car(24.0, 21.5, 180.0, 12.0, t_start=2.9)]
    camera, cars = scaled_scene(scale, base)
    cars[1].t_start = 2.9
    tracker = Tracker(camera, measure_point='bottom_centre', stitch_s=2.0)
    for i, (t, blobs) in enumerate(blob_frames(cars, 30.0, 150, camera)):
        tracker.update(blobs, t, i)
    out = []
    for hist in sorted(tracker.finish(), key=lambda h: h.frame[0]):
        a = hist.arrays()
        est = vehicle_speed(a['t'], a['x'], a['y'], a['measured'])
        out.append((est.speed / scale, math.degrees(est.heading) % 360.0))
    return out


def test_a_vehicle_leaving_is_not_continued_onto_one_entering_beside_it():
    # With a car-world 5 m gate the leaving track takes the new vehicle's blob
    # (one track); gates in footprints keep two, the same at 1:20 as full size.
    toy, car = crossing_results(0.05), crossing_results(1.0)
    assert len(toy) == len(car) == 2
    for (speed, heading), (true_speed, true_heading) in zip(car, [(14.0, 0.0), (12.0, 180.0)]):
        # Crossing the view, the box's middle column is not the ground point's: 1.4 %.
        assert speed == pytest.approx(true_speed, rel=0.02)
        assert abs((heading - true_heading + 180.0) % 360.0 - 180.0) < 1.0
    np.testing.assert_allclose(np.array(toy), np.array(car), rtol=1e-6)
