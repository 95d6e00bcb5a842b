"""Which image point of a blob gives the better speeds (exact boxes, known answers)."""

import numpy as np
import pytest
from tracking_scenes import blob_frames, Car, road_camera

from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.core.tracking.measure_point import (DEFAULT_MEASURE_POINT, map_points,
                                                    measure_points)
from vspeed_ros.core.tracking.speed import vehicle_speed
from vspeed_ros.core.tracking.tracking import Tracker

CARS = [Car(-2.0, 3.0, 90.0, 15.0), Car(2.0, 45.0, 270.0, 12.0), Car(4.0, 8.0, 80.0, 10.0)]


def speed_errors(measure_point, height=0.75):
    frames = blob_frames(CARS, 30.0, 70)
    tracker = Tracker(road_camera(), measure_point=measure_point, point_height_m=height)
    for i, (t, blobs) in enumerate(frames):
        tracker.update(blobs, t, i)
    errors = []
    for hist in sorted(tracker.finish(), key=lambda h: h.track_id):
        a = hist.arrays()
        errors.append(vehicle_speed(a['t'], a['x'], a['y'], a['measured']).speed)
    return np.abs(np.array(errors) / np.array([c.speed for c in CARS]) - 1.0)


def test_ground_points_beat_the_seed_centroid():
    centroid = speed_errors('centroid')
    bottom = speed_errors('bottom_centre')
    at_height = speed_errors('centroid_at_height')
    # The centroid 0.75 m up, mapped onto the road from 8 m: 8 / 7.25 - 1 = 10 %.
    assert np.all(centroid == pytest.approx(8.0 / 7.25 - 1.0, abs=0.003))
    assert np.all(bottom < 0.005)
    assert np.all(at_height < 0.001)


def test_default_is_the_centroid_at_height():
    assert DEFAULT_MEASURE_POINT == 'centroid_at_height'


def test_measure_points_of_a_box():
    blob = np.zeros(1, BLOB_DTYPE)
    blob['x0'], blob['y0'], blob['w'], blob['h'] = 10, 20, 11, 5
    blob['u'], blob['v'] = 15.2, 21.0
    u, v = measure_points(blob, 'bottom_centre')
    assert (u[0], v[0]) == (15.0, 24.5)
    u, v = measure_points(blob, 'centroid')
    assert (u[0], v[0]) == pytest.approx((15.2, 21.0))
    with pytest.raises(ValueError, match='measure point'):
        measure_points(blob, 'top')


def test_map_points_at_height_inverts_the_projection():
    camera = road_camera()
    u, v = camera.road_to_image(np.array([1.0, -2.0]), np.array([10.0, 30.0]), 0.7)
    x, y = map_points(camera, u, v, 'centroid_at_height', 0.7)
    assert x == pytest.approx([1.0, -2.0], abs=1e-9)
    assert y == pytest.approx([10.0, 30.0], abs=1e-9)
    x0, _ = map_points(None, u, v)
    assert x0 == pytest.approx(u)
