"""One set of defaults at three scales: 1:20 toy cars, cars and trucks (issue 15)."""

import numpy as np
import pytest
from tracking_scenes import blob_frames, Car, HEIGHT, K, WIDTH

from vspeed_ros.core.camera.camera import CameraModel
from vspeed_ros.core.pipeline.params import default_params
from vspeed_ros.core.tracking.speed import vehicle_speed
from vspeed_ros.core.tracking.tracking import Tracker

FPS = 30.0
#: The pipeline's tracking defaults, as the nodes and estimate pass them.
DEFAULTS = {name.split('.', 1)[1]: value for name, value in default_params().items()
            if name.startswith('tracking.')}


def camera_at(scale: float) -> CameraModel:
    """Return the test camera (8 m up, behind the road) scaled by ``scale``."""
    return CameraModel.looking_at([0.0, -10.0 * scale, 8.0 * scale],
                                  [0.0, 15.0 * scale, 0.0], K, WIDTH, HEIGHT)


def two_lanes(scale: float, length: float, width: float, height: float) -> list[Car]:
    """Return two vehicles of one size in adjacent lanes, both ways, at two speeds."""
    return [Car(-1.75 * scale, 3.0 * scale, 90.0, 15.0 * scale, length=length * scale,
                width=width * scale, height=height * scale),
            Car(1.75 * scale, 45.0 * scale, -90.0, 11.0 * scale, length=length * scale,
                width=width * scale, height=height * scale, t_start=0.2)]


def speeds(cars: list[Car], scale: float) -> list[float]:
    """Track the cars with the default parameters; return each track's speed, by first y."""
    camera = camera_at(scale)
    options = {k: v for k, v in DEFAULTS.items()
               if k in ('measure_point', 'point_height_m', 'point_height_footprints', 'gate',
                        'gate_footprints', 'meas_noise', 'meas_noise_footprints',
                        'accel_noise', 'accel_noise_footprints', 'min_hits')}
    tracker = Tracker(camera, **options)
    for i, (t, blobs) in enumerate(blob_frames(cars, FPS, 75, camera)):
        tracker.update(blobs, t, i)
    out = []
    for hist in sorted(tracker.finish(), key=lambda h: h.y[0]):
        a = hist.arrays()
        out.append(vehicle_speed(a['t'], a['x'], a['y'], a['measured']).speed)
    return out


def test_the_defaults_are_scale_free():
    # The defaults hold no metre: the centroid's height is a share of the
    # vehicle's own footprint, the gate and the noises too.
    assert DEFAULTS['point_height_m'] == 0.0
    assert DEFAULTS['gate'] == 0.0
    assert DEFAULTS['meas_noise'] == 0.0
    assert DEFAULTS['accel_noise'] == 0.0


@pytest.mark.parametrize('size', [(4.4, 1.8, 1.5), (12.0, 2.5, 3.8)], ids=['car', 'truck'])
def test_one_twentieth_scale_reads_one_twentieth_of_the_speed(size):
    # A 1:20 model of the scene (camera, road, vehicles and their speeds)
    # films the same images: the same defaults give the same tracks, every
    # speed a twentieth of the full-size one.
    full = speeds(two_lanes(1.0, *size), 1.0)
    toy = speeds(two_lanes(0.05, *size), 0.05)
    assert len(full) == 2 and len(toy) == 2
    assert np.allclose(np.array(toy) * 20.0, full, rtol=1e-6)


@pytest.mark.parametrize('scale, size, rel', [
    (0.05, (4.4, 1.8, 1.5), 0.05),     # 1:20 toy cars
    (1.0, (4.4, 1.8, 1.5), 0.05),      # cars
    (1.0, (12.0, 2.5, 3.8), 0.13),     # trucks
], ids=['toy', 'car', 'truck'])
def test_known_speeds_at_three_scales_with_the_defaults(scale, size, rel):
    # Exact boxes (no flow, so none of the spill the 0.09-footprint height
    # is measured on) read a car 2.5-3.6 % fast, a truck 8.6-12 % (measured;
    # the old 0.7 m height: cars 0.7 %, trucks 20 %, toys no track at all).
    # On rendered video: docs/accuracy.md.
    cars = two_lanes(scale, *size)
    got = speeds(cars, scale)
    truth = sorted(cars, key=lambda c: c.y0)
    assert len(got) == len(truth), got
    for car, speed in zip(truth, got):
        assert speed == pytest.approx(car.speed, rel=rel), (car, speed)
