"""`calibrate auto` (issue 14): the camera from the traffic, known answers and each refusal."""

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from vspeed_ros.cli.calibrate import main as calibrate_main
from vspeed_ros.cli.simulate import simulate
from vspeed_ros.core.camera.auto_calibration import (AutoCalibrationError, calibrate_from_traffic,
                                                     estimate_distortion, fit_vehicle_box,
                                                     fold_radius, lane_spacing, MIN_TRACKS,
                                                     MIN_VEHICLES, Observations, observe_traffic,
                                                     within_fold)
from vspeed_ros.core.camera.calibration import load_calibration
from vspeed_ros.core.camera.camera import CameraModel
from vspeed_ros.core.camera.self_calibration import camera_geometry, image_centre
from vspeed_ros.core.render.presets import preset_dict
from vspeed_ros.core.render.render import scene_camera
from vspeed_ros.core.render.scene import scene_from_dict

# The targets.
FOCAL_REL = 0.05
PITCH_DEG = 1.0

WIDTH, HEIGHT = 640, 480


def true_camera(focal=600.0, position=(-8.0, -14.0, 11.0), target=(28.0, 0.0, 0.0),
                roll_deg=0.0) -> CameraModel:
    """Return a camera over a road along +x, principal point at the centre."""
    cx, cy = image_centre(WIDTH, HEIGHT)
    K = np.array([[focal, 0.0, cx], [0.0, focal, cy], [0.0, 0.0, 1.0]])
    return CameraModel.looking_at(position, target, K, WIDTH, HEIGHT,
                                  roll=math.radians(roll_deg))


def box_hull(camera: CameraModel, x: float, y: float, size=(4.4, 1.8, 1.45)) -> np.ndarray:
    """Return the image outline (convex hull) of a box on the road along +x, centre x, y."""
    length, width, height = size
    corners = np.array([(x + sx * length, y + sy * width, sz * height)
                        for sx in (-0.5, 0.5) for sy in (-0.5, 0.5) for sz in (0.0, 1.0)])
    u, v = camera.road_to_image(corners[:, 0], corners[:, 1], corners[:, 2])
    return cv2.convexHull(np.column_stack([u, v]).astype(np.float32)).reshape(-1, 2)


def synthetic_observations(camera: CameraModel, rng: np.random.Generator, n_vehicles=30,
                           noise_px=0.2, curved=False, edges=True,
                           blobs_of=0, travel=12.0) -> Observations:
    """
    Project the features and edges of box vehicles driving along +x.

    Each vehicle gives 6 feature tracks (points on its body at random
    heights, 20 frames) and edges across the road (y) and vertical (z), with
    Gaussian pixel noise; ``curved`` bends the tracks (a circular road). The
    first ``blobs_of`` vehicles (4.4 x 1.8 x 1.45 m cars) give their image
    outline every 2nd of 20 frames. Each track covers ``travel`` metres.
    """
    obs = Observations(width=camera.width, height=camera.height, seconds=20.0, frames=600)
    segments = []
    for k in range(n_vehicles):
        lane_y = rng.choice([-5.25, -1.75, 1.75, 5.25])
        x0 = rng.uniform(5.0, 50.0)
        t = 20.0 * k / n_vehicles
        for _ in range(6):
            dy, dz = rng.uniform(-0.9, 0.9), rng.uniform(0.2, 1.5)
            s = np.linspace(0.0, travel, 20)
            x = x0 + s
            y = np.full_like(x, lane_y + dy) + (0.02 * s * s if curved else 0.0)
            u, v = camera.road_to_image(x, y, np.full_like(x, dz))
            p = np.column_stack([u, v]) + rng.normal(0.0, noise_px, (20, 2))
            inside = (p[:, 0] > 0) & (p[:, 0] < WIDTH) & (p[:, 1] > 0) & (p[:, 1] < HEIGHT)
            if np.count_nonzero(inside) >= 10:
                obs.tracks.append(p[inside])
                obs.track_times.append(t)
        for step in range(10 if k < blobs_of else 0):
            hull = box_hull(camera, x0 + 1.2 * step, lane_y)
            if np.all((hull > 1) & (hull < np.array([WIDTH - 2, HEIGHT - 2]))):
                hull = hull + rng.normal(0.0, noise_px, hull.shape)
                obs.blobs.append((int(30 * t) + 2 * step, hull))
        if not edges:
            continue
        for _ in range(12):
            x = x0 + rng.uniform(0.0, 12.0)
            y, z = lane_y + rng.uniform(-0.9, 0.9), rng.uniform(0.1, 1.4)
            if rng.random() < 0.6:
                a, b = (x, lane_y - 0.8, z), (x, lane_y + 0.8, z)     # across
            else:
                a, b = (x, y, 0.1), (x, y, 1.4)                        # vertical
            ua, va = camera.road_to_image(*a)
            ub, vb = camera.road_to_image(*b)
            seg = np.array([ua, va, ub, vb], dtype=float) + rng.normal(0.0, noise_px, 4)
            segments.append(np.append(seg, t))
    obs.segments = np.array(segments).reshape(-1, 5)
    return obs


def reference_cue(camera: CameraModel) -> tuple[dict, float]:
    """Return a --reference cue: two road pixels 20 m apart along the road."""
    u, v = camera.road_to_image(np.array([10.0, 30.0]), np.array([0.0, 0.0]))
    return {'reference': [[float(u[0]), float(v[0])], [float(u[1]), float(v[1])]],
            'meters': 20.0}, 20.0


@pytest.mark.parametrize('focal, position, target, roll', [
    (600.0, (-8.0, -14.0, 11.0), (28.0, 0.0, 0.0), 0.0),     # the highway preset's view
    (1100.0, (-12.0, -6.0, 12.0), (35.0, 0.0, 0.0), 0.0),    # hd: nearly along the road
    (450.0, (-2.0, -12.0, 7.0), (20.0, 3.0, 0.0), 2.0),      # wide lens, rolled 2 deg
])
def test_synthetic_traffic_recovers_the_camera(focal, position, target, roll):
    camera = true_camera(focal, position, target, roll)
    obs = synthetic_observations(camera, np.random.default_rng(1))
    cue, _ = reference_cue(camera)
    found = calibrate_from_traffic(obs, cue)
    truth = camera_geometry(camera.K, camera.R, camera.t)
    g = camera_geometry(found.camera.K, found.camera.R, found.camera.t)
    assert found.camera.K[0, 0] == pytest.approx(focal, rel=0.01)
    assert g.pitch_deg == pytest.approx(truth.pitch_deg, abs=0.2)
    assert g.roll_deg == pytest.approx(truth.roll_deg, abs=0.2)
    assert g.height_m == pytest.approx(truth.height_m, rel=0.01)
    # Road distances are the true ones (any frame: compare a distance).
    u, v = camera.road_to_image(np.array([15.0, 40.0]), np.array([-3.0, 4.0]))
    x, y = found.camera.image_to_road(u, v)
    assert math.hypot(x[1] - x[0], y[1] - y[0]) == pytest.approx(math.hypot(25.0, 7.0),
                                                                 rel=0.01)
    assert found.n_tracks >= MIN_TRACKS and found.focal_sigma_px < 0.02 * focal


def test_too_few_tracks_is_refused_with_the_seconds_needed():
    camera = true_camera()
    obs = synthetic_observations(camera, np.random.default_rng(2), n_vehicles=1)
    with pytest.raises(AutoCalibrationError, match=r'too few tracks: \d+ straight vehicle '
                       r'tracks in 20.0 s .* give about \d+ s of this traffic'):
        calibrate_from_traffic(obs, reference_cue(camera)[0])


def test_curved_tracks_are_refused():
    camera = true_camera()
    obs = synthetic_observations(camera, np.random.default_rng(3), curved=True)
    with pytest.raises(AutoCalibrationError, match='tracks not straight'):
        calibrate_from_traffic(obs, reference_cue(camera)[0])


def test_no_edges_across_the_motion_is_refused():
    camera = true_camera()
    obs = synthetic_observations(camera, np.random.default_rng(4), edges=False)
    with pytest.raises(AutoCalibrationError, match='no second vanishing point'):
        calibrate_from_traffic(obs, reference_cue(camera)[0])


@pytest.mark.parametrize('size', [(4.4, 1.8, 1.45), (11.0, 2.5, 3.5)])
def test_a_vehicle_box_from_its_outline(size):
    # The found camera's frame: y along the motion; the road frame of
    # true_camera() has the motion along x: the same camera with the axes
    # turned (x_auto = -y, y_auto = x) sees the same box.
    camera = true_camera()
    turn = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    auto = CameraModel(camera.K, None, camera.R @ turn, camera.t, WIDTH, HEIGHT)
    box = fit_vehicle_box(auto, box_hull(camera, 30.0, -1.75, size).astype(float))
    assert box['length'] == pytest.approx(size[0], rel=1e-4)
    assert box['width'] == pytest.approx(size[1], rel=1e-4)
    assert box['height'] == pytest.approx(size[2], rel=1e-4)
    assert (box['x'], box['y']) == pytest.approx((1.75, 30.0), abs=1e-3)


def test_vehicle_length_cue_gives_the_height():
    camera = true_camera()
    obs = synthetic_observations(camera, np.random.default_rng(6), blobs_of=30)
    found = calibrate_from_traffic(obs, {'vehicle_length_m': 4.4})
    assert found.camera.camera_center[2] == pytest.approx(11.0, rel=0.01)
    assert found.scale_cue['vehicles_measured'] >= 20
    # Told the cars are 10 % longer, the camera is 10 % higher.
    longer = calibrate_from_traffic(obs, {'vehicle_length_m': 4.84})
    assert longer.camera.camera_center[2] == pytest.approx(12.1, rel=0.01)


def test_too_few_vehicles_for_the_length_is_refused():
    camera = true_camera()
    obs = synthetic_observations(camera, np.random.default_rng(7), blobs_of=MIN_VEHICLES - 1)
    with pytest.raises(AutoCalibrationError, match=rf'vehicle length: {MIN_VEHICLES - 1} '
                       rf'vehicles measured in 20.0 s .* at least {MIN_VEHICLES} vehicles'):
        calibrate_from_traffic(obs, {'vehicle_length_m': 4.4})


def test_lens_distortion_from_the_tracks_curvature():
    # plumb_bob k1 = -0.5 at f = 600 px is k1 (s / f)^2 = -0.222 at s = 400 px
    # (half the diagonal of 640x480): the tracks bend, and are straightened.
    pinhole = true_camera(600.0)
    camera = CameraModel(pinhole.K, [-0.5, 0.0, 0.0, 0.0, 0.0], pinhole.R, pinhole.t,
                         WIDTH, HEIGHT)
    obs = synthetic_observations(camera, np.random.default_rng(8), travel=40.0)
    found = estimate_distortion(obs)
    assert found['applied'] and found['k1_half_diagonal'] == pytest.approx(-0.5 / 2.25,
                                                                           abs=0.02)
    cal = calibrate_from_traffic(obs, reference_cue(camera)[0])
    assert cal.camera.K[0, 0] == pytest.approx(600.0, rel=0.02)
    assert cal.distortion['k1'] == pytest.approx(-0.5, abs=0.04)
    assert cal.camera.camera_center[2] == pytest.approx(11.0, rel=0.02)
    # Without distortion none is applied.
    plain = estimate_distortion(synthetic_observations(pinhole, np.random.default_rng(8),
                                                       travel=40.0))
    assert not plain['applied'] and plain['k1_half_diagonal'] == 0.0


def test_barrel_lens_read_on_the_tracks_inside_its_fold():
    # urban's lens (k1 -0.28, k2 0.08 at f = 380 px) with tracks out to the
    # image's edges. A barrel k1 has no inverse beyond its fold radius (k1 =
    # -0.2 at half the diagonal: 0.86 of it); read on all tracks, those near
    # the edges bend at random there and pull k1 back (-0.155); searched
    # again on the tracks inside the fold of twice that k1, it is the lens's
    # best single k1 over the tracks (least squares of the radial factor).
    pinhole = true_camera(380.0, position=(-4.0, -10.0, 6.5), target=(16.0, 0.0, 0.0))
    camera = CameraModel(pinhole.K, [-0.28, 0.08, 0.0, 0.0, 0.0], pinhole.R, pinhole.t,
                         WIDTH, HEIGHT)
    rng = np.random.default_rng(8)
    obs = synthetic_observations(camera, rng, travel=40.0)
    for k in range(40):
        y, x0, z = rng.uniform(-16.0, 12.0), rng.uniform(-10.0, 30.0), rng.uniform(0.2, 1.5)
        x = x0 + np.linspace(0.0, 30.0, 30)
        u, v = camera.road_to_image(x, np.full_like(x, y), np.full_like(x, z))
        p = np.column_stack([u, v]) + rng.normal(0.0, 0.2, (30, 2))
        inside = (p[:, 0] > 0) & (p[:, 0] < WIDTH) & (p[:, 1] > 0) & (p[:, 1] < HEIGHT)
        if np.count_nonzero(inside) >= 10:
            obs.tracks.append(p[inside])
            obs.track_times.append(20.0 * k / 40)
    points = np.concatenate(obs.tracks)
    half = 0.5 * math.hypot(WIDTH, HEIGHT)
    assert np.max(np.linalg.norm(points - image_centre(WIDTH, HEIGHT), axis=1)) > \
        fold_radius(WIDTH, HEIGHT, -0.2) > 0.85 * half
    x, y = camera.undistort_normalized(points[:, 0], points[:, 1])
    r2 = (x * x + y * y) * (380.0 / half) ** 2
    k1, k2 = -0.28 * (half / 380.0) ** 2, 0.08 * (half / 380.0) ** 4
    best = float(np.sum(r2 * r2 * (k1 + k2 * r2)) / np.sum(r2 * r2))     # -0.271
    found = estimate_distortion(obs)
    assert found['applied'] and found['k1_half_diagonal'] == pytest.approx(best, abs=0.04)


def test_fold_radius():
    # r (1 + k1 r^2) is largest at r = 1 / sqrt(-3 k1): the fold radius.
    half = 0.5 * math.hypot(WIDTH, HEIGHT)
    r = np.linspace(0.0, 3.0, 300001)
    for k1 in (-0.1, -0.2, -0.45):
        assert fold_radius(WIDTH, HEIGHT, k1) == pytest.approx(
            half * float(np.max(r * (1.0 + k1 * r * r))), rel=1e-9)
    assert fold_radius(WIDTH, HEIGHT, 0.0) == math.inf
    tracks = [np.array([[320.0, 240.0], [500.0, 240.0]]), np.array([[0.0, 0.0], [320.0, 240.0]])]
    assert list(within_fold(tracks, WIDTH, HEIGHT, -0.2)) == [True, False]


def painted_road(camera: CameraModel) -> np.ndarray:
    """Return the empty road along +x as the camera sees it: solid lines every 3.5 m."""
    background = np.full((camera.height, camera.width, 3), 80, np.uint8)
    u, v = np.meshgrid(np.arange(camera.width, dtype=float),
                       np.arange(camera.height, dtype=float))
    x, y = camera.image_to_road(u.ravel(), v.ravel())
    x, y = np.nan_to_num(x, nan=-1e3), np.nan_to_num(y, nan=1e3)
    r = (y + 7.0) % 3.5
    on = ((r < 0.08) | (r > 3.5 - 0.08)) & (np.abs(y) <= 7.1) & (x > 0.0) & (x < 150.0)
    background.reshape(-1, 3)[on] = 230
    return background


def test_lens_guard_keeps_k1_zero_when_the_road_lines_are_straight():
    # Tracks bent as a k1 = +0.4 lens bends them (what shake and a curved
    # road did on robust_shake and highway_cctv), but the road's lines are
    # straight (a pinhole camera): no distortion is applied, and the report
    # says why. Without the road lines the tracks alone are read as a lens.
    pinhole = true_camera(600.0)
    bent = CameraModel(pinhole.K, [0.4, 0.0, 0.0, 0.0, 0.0], pinhole.R, pinhole.t,
                       WIDTH, HEIGHT)
    obs = synthetic_observations(bent, np.random.default_rng(8), travel=40.0)
    assert estimate_distortion(obs)['applied']
    obs.background = painted_road(pinhole)
    found = estimate_distortion(obs)
    assert found['evidence'] == 'road lines' and found['road_lines'] >= 8
    assert not found['applied'] and found['k1_half_diagonal'] == 0.0
    assert found['lines_ratio'] > 0.9 and 'not taken for the lens' in found['reason']
    cal = calibrate_from_traffic(obs, reference_cue(pinhole)[0])
    assert cal.distortion['k1'] == 0.0 and not cal.distortion['applied']


def test_lens_distortion_confirmed_by_the_road_lines():
    # A k1 = -0.5 lens bends the tracks and the road lines alike: applied,
    # the road lines give k1 (-0.5 at f = 600 px is -0.222 at half the diagonal).
    pinhole = true_camera(600.0)
    camera = CameraModel(pinhole.K, [-0.5, 0.0, 0.0, 0.0, 0.0], pinhole.R, pinhole.t,
                         WIDTH, HEIGHT)
    obs = synthetic_observations(camera, np.random.default_rng(8), travel=40.0)
    obs.background = painted_road(camera)
    found = estimate_distortion(obs)
    assert found['applied'] and found['evidence'] == 'road lines'
    assert found['k1_half_diagonal'] == pytest.approx(-0.5 / 2.25, abs=0.03)
    assert found['lines_ratio'] < 0.5 and found['residual_ratio'] < 0.9
    cal = calibrate_from_traffic(obs, reference_cue(camera)[0])
    assert cal.camera.K[0, 0] == pytest.approx(600.0, rel=0.03)


def test_no_lane_markings_is_refused():
    camera = true_camera()
    obs = synthetic_observations(camera, np.random.default_rng(5))
    obs.background = np.full((HEIGHT, WIDTH, 3), 90, np.uint8)
    with pytest.raises(AutoCalibrationError, match='found 0 lane markings'):
        calibrate_from_traffic(obs, {'lane_width_m': 3.5})


def test_lane_spacing_of_painted_lines():
    # A camera 9 m up looking along the road (+y), lines along y every 3.5 m.
    position, target = np.array([4.0, -20.0, 9.0]), np.array([0.0, 10.0, 0.0])
    camera = true_camera(600.0, position, target)
    background = np.full((HEIGHT, WIDTH, 3), 80, np.uint8)
    u, v = np.meshgrid(np.arange(WIDTH, dtype=float), np.arange(HEIGHT, dtype=float))
    x, _ = camera.image_to_road(u.ravel(), v.ravel())
    x = np.nan_to_num(x, nan=1e3)
    r = (x + 7.0) % 3.5
    on = ((r < 0.075) | (r > 3.5 - 0.075)) & (np.abs(x) <= 7.1)
    background.reshape(-1, 3)[on] = 230
    # The same camera at unit height finds the spacing 3.5 / 9.
    unit = true_camera(600.0, position / 9.0, target / 9.0)
    lanes = lane_spacing(background, unit)
    assert lanes['spacing'] * 9.0 == pytest.approx(3.5, rel=0.02)
    assert lanes['count'] >= 3


def test_lane_lines_leave_out_a_kerb_beside_them():
    # Lane lines every 3.5 m (x = -7 ... 3.5) and a kerb 1.5 m beyond the
    # outermost, nearest the camera's foot (highway_cctv's shoulder edge):
    # the kerb is a marking but not a lane line (no gap of a lane width to
    # it), so the road frame's x = 0 goes on the 3.5 m line, not on the kerb.
    position, target = np.array([5.2, -20.0, 9.0]), np.array([0.0, 10.0, 0.0])
    camera = true_camera(600.0, position, target)
    background = np.full((HEIGHT, WIDTH, 3), 80, np.uint8)
    u, v = np.meshgrid(np.arange(WIDTH, dtype=float), np.arange(HEIGHT, dtype=float))
    x, _ = camera.image_to_road(u.ravel(), v.ravel())
    x = np.nan_to_num(x, nan=1e3)
    r = (x + 7.0) % 3.5
    lines = ((r < 0.075) | (r > 3.5 - 0.075)) & (x >= -7.1) & (x <= 3.6)
    kerb = np.abs(x - 5.0) < 0.075
    background.reshape(-1, 3)[lines | kerb] = 230
    unit = true_camera(600.0, position / 9.0, target / 9.0)
    lanes = lane_spacing(background, unit)
    assert lanes['spacing'] * 9.0 == pytest.approx(3.5, rel=0.02)
    marks, lane = np.array(lanes['markings']) * 9.0, np.array(lanes['lane_markings']) * 9.0
    assert np.min(np.abs(marks - 5.0)) < 0.1 and np.min(np.abs(lane - 5.0)) > 1.0
    assert len(lane) == 4 and lane[-1] == pytest.approx(3.5, abs=0.1)


def test_a_faint_kerb_is_no_lane_line():
    # highway_oncoming's near road: one 3.1 m lane between two painted lines
    # and, 3.5 m beyond the left one, a kerb 20 grey levels over the road
    # (the lines: 150). The gaps 3.1 and 3.5 m tie; the kerb is no marking.
    position, target = np.array([4.0, -20.0, 9.0]), np.array([0.0, 10.0, 0.0])
    camera = true_camera(600.0, position, target)
    background = np.full((HEIGHT, WIDTH, 3), 80, np.uint8)
    u, v = np.meshgrid(np.arange(WIDTH, dtype=float), np.arange(HEIGHT, dtype=float))
    x, _ = camera.image_to_road(u.ravel(), v.ravel())
    x = np.nan_to_num(x, nan=1e3)
    background.reshape(-1, 3)[(np.abs(x) < 0.075) | (np.abs(x - 3.1) < 0.075)] = 230
    background.reshape(-1, 3)[np.abs(x + 3.5) < 0.1] = 100
    unit = true_camera(600.0, position / 9.0, target / 9.0)
    lanes = lane_spacing(background, unit)
    assert lanes['spacing'] * 9.0 == pytest.approx(3.1, rel=0.02)
    assert np.min(np.abs(np.array(lanes['markings']) * 9.0 + 3.5)) > 1.0


def test_lane_spacing_of_two_lanes_with_a_dashed_separator():
    # robust_urban's street: two 3.3 m lanes between solid edge lines, the
    # separator dashed (3 m dash, 9 m gap), seen from 6.5 m up at f = 380 px.
    # The spacing is one lane (the window along the road holds the dashes),
    # not the two lanes between the edge lines.
    w, h = 640, 360
    K = np.array([[380.0, 0.0, (w - 1) / 2.0], [0.0, 380.0, (h - 1) / 2.0], [0.0, 0.0, 1.0]])
    # The road along +y (the frame of calibrate auto), x across.
    position, target = np.array([-9.0, -4.0, 6.5]), np.array([0.0, 18.0, 0.0])
    camera = CameraModel.looking_at(position, target, K, w, h)
    background = np.full((h, w, 3), 75, np.uint8)
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    x, y = camera.image_to_road(u.ravel(), v.ravel())
    x, y = np.nan_to_num(x, nan=-1e3), np.nan_to_num(y, nan=1e3)
    solid = (np.abs(np.abs(x) - 3.3) < 0.06) & (y > -5.0)
    dashed = (np.abs(x) < 0.06) & (np.mod(y, 12.0) < 3.0) & (y > -5.0)
    background.reshape(-1, 3)[solid | dashed] = 235
    unit = CameraModel.looking_at(position / 6.5, target / 6.5, K, w, h)
    lanes = lane_spacing(background, unit)
    assert lanes['spacing'] * 6.5 == pytest.approx(3.3, rel=0.02)
    assert len(lanes['markings']) == 3 and lanes['lane_markings'] == lanes['markings']


# ----------------------------------------------------------------- rendered scene, CLI
def short_highway() -> dict:
    """Return the highway preset (640x480, f = 560 px), 6 s, traffic on every lane at once."""
    d = preset_dict('highway')
    d.update(frames=180, supersample=2, name='auto_highway')
    kmh = 1.0 / 3.6
    d['vehicles'] = []
    for k in range(22):
        forward = k % 2 == 0
        wave = k // 14           # a second wave enters at 2.5 s
        rank = (k % 14) // 2
        x0 = (-10.0 + 9.0 * rank if forward else 110.0 - 9.0 * rank) if wave == 0 \
            else (-30.0 - 8.0 * rank if forward else 150.0 + 8.0 * rank)
        d['vehicles'].append({'id': k + 1, 'speed_mps': (70 + 3 * k) * kmh,
                              'direction': 'forward' if forward else 'backward',
                              'x0': x0, 't0': 2.5 * wave, 'lane': rank % 2,
                              'kind': 'van' if k % 5 == 0 else 'car'})
    return d


def calibrate_auto(video, options, out, capsys):
    """
    Run ``calibrate auto`` on a video, check it succeeds and read what it wrote.

    Parameters
    ----------
    video : pathlib.Path
        The video.
    options : list of str
        The scale cue and any other options.
    out : pathlib.Path
        The calibration file to write.
    capsys : pytest.CaptureFixture
        Captures the command's output.

    Returns
    -------
    tuple
        The calibration read back and the command's standard output.

    """
    rc = calibrate_main(['auto', str(video), *options, '-o', str(out)])
    stdout, err = capsys.readouterr()
    assert rc == 0, err
    return load_calibration(out), stdout


@pytest.fixture(scope='module')
def rendered(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp('auto_highway')
    simulate(scene_from_dict(short_highway()), out, progress=False)
    return out


def test_calibrate_auto_on_a_rendered_scene(rendered, capsys):
    out = rendered / 'auto.yaml'
    cal, stdout = calibrate_auto(rendered / 'video.avi', ['--lane-width', '3.5'], out, capsys)
    assert cal.mode == 'auto' and cal.self_calibration['cue']['lane_width_m'] == 3.5
    truth_camera = scene_camera(scene_from_dict(short_highway()))
    truth = camera_geometry(truth_camera.K, truth_camera.R, truth_camera.t)
    g = camera_geometry(cal.camera.K, cal.camera.R, cal.camera.t)
    assert cal.camera.K[0, 0] == pytest.approx(560.0, rel=FOCAL_REL)
    assert g.pitch_deg == pytest.approx(truth.pitch_deg, abs=PITCH_DEG)
    assert g.height_m == pytest.approx(truth.height_m, rel=0.05)
    assert 'focal length' in stdout and '+-' in stdout and 'horizon at row' in stdout
    assert (rendered / 'auto.png').is_file()


def test_calibrate_auto_reference_cue(rendered, capsys):
    truth_camera = scene_camera(scene_from_dict(short_highway()))
    u, v = truth_camera.road_to_image(np.array([10.0, 40.0]), np.array([-3.0, -3.0]))
    ref = f'{u[0]:.3f},{v[0]:.3f},{u[1]:.3f},{v[1]:.3f},30'
    cal, _ = calibrate_auto(rendered / 'video.avi',
                            ['--reference', ref, '--check', str(rendered / 'ref_check.png')],
                            rendered / 'ref.yaml', capsys)
    assert cal.scale == pytest.approx(1.0, abs=1e-6)
    assert cal.camera.camera_center[2] == pytest.approx(11.0, rel=0.05)


def test_calibrate_auto_vehicle_length_cue(rendered, capsys):
    # The scene's cars are 4.4 m long (5 of its 22 vehicles are 5.2 m vans:
    # the median vehicle is a car).
    out = rendered / 'length.yaml'
    cal, stdout = calibrate_auto(rendered / 'video.avi', ['--vehicle-length', '4.4'], out,
                                 capsys)
    cue = cal.self_calibration['cue']
    assert cal.mode == 'auto' and cue['vehicle_length_m'] == 4.4
    assert cue['vehicles_measured'] >= 15 and 'vehicles_measured' in stdout
    assert cal.camera.K[0, 0] == pytest.approx(560.0, rel=FOCAL_REL)
    assert cal.camera.camera_center[2] == pytest.approx(11.0, rel=0.03)


def test_calibrate_auto_distortion_off(tmp_path, capsys):
    # The short highway through a barrel-distorting lens: by default the
    # distortion is estimated and written; --distortion off writes none and says so.
    d = short_highway()
    d.update(frames=150, supersample=1)
    d['camera']['dist_coeffs'] = [-0.3, 0.0, 0.0, 0.0, 0.0]
    simulate(scene_from_dict(d), tmp_path, progress=False)
    video = tmp_path / 'video.avi'
    cal, stdout = calibrate_auto(video, ['--lane-width', '3.5'], tmp_path / 'auto.yaml', capsys)
    assert cal.self_calibration['distortion']['applied']
    assert cal.self_calibration['distortion']['estimate'] == 'auto'
    assert cal.camera.dist[0] < 0.0 and 'radial distortion k1' in stdout
    cal, stdout = calibrate_auto(video, ['--lane-width', '3.5', '--distortion', 'off'],
                                 tmp_path / 'off.yaml', capsys)
    block = cal.self_calibration['distortion']
    assert block == {'estimate': 'off', 'k1': 0.0, 'residual_ratio': 1.0, 'applied': False}
    assert not np.any(cal.camera.dist)
    assert 'radial distortion not estimated (--distortion off)' in stdout
    assert 'radial distortion k1' not in stdout


def test_calibrate_auto_refuses_a_clip_without_traffic(tmp_path, capsys):
    d = short_highway()
    d.update(frames=40, vehicles=[])
    simulate(scene_from_dict(d), tmp_path, progress=False)
    rc = calibrate_main(['auto', str(tmp_path / 'video.avi'), '--lane-width', '3.5',
                         '-o', str(tmp_path / 'a.yaml')])
    err = capsys.readouterr().err
    assert rc == 1 and 'too few tracks: 0 straight vehicle tracks' in err
    assert len([line for line in err.splitlines() if 'error' in line]) == 1
    assert not (tmp_path / 'a.yaml').exists()


@pytest.mark.parametrize('args, message', [
    (['--lane-width', '3.5', '--vehicle-length', '4.5'], 'exactly one scale cue'),
    ([], 'exactly one scale cue'),
    (['--lane-width', '-1'], '--lane-width: must be a positive length'),
    (['--reference', '1,2,3,4'], '--reference: expected 5 values'),
    (['--lane-width', '3.5', '--seconds', '0'], '--seconds: must be positive'),
])
def test_calibrate_auto_bad_arguments(tmp_path, capsys, args, message):
    video = tmp_path / 'clip.avi'
    video.write_bytes(b'not a video')
    rc = calibrate_main(['auto', str(video), *args, '-o', str(tmp_path / 'a.yaml')])
    err = capsys.readouterr().err
    assert rc == 1 and message in err and 'Traceback' not in err


def test_calibrate_auto_unreadable_video(tmp_path, capsys):
    video = tmp_path / 'clip.avi'
    video.write_bytes(b'not a video')
    rc = calibrate_main(['auto', str(video), '--lane-width', '3.5', '-o',
                         str(tmp_path / 'a.yaml')])
    assert rc == 1 and 'not a readable video' in capsys.readouterr().err


def test_vehicle_regions_only_when_asked():
    # The colour model of the vehicles' outlines (the vehicle-length cue) is
    # skipped on request; tracks, edges and background are the same.
    rng = np.random.default_rng(3)
    road = rng.integers(60, 120, (240, 320, 3)).astype(np.uint8)
    road = cv2.GaussianBlur(road, (5, 5), 0)

    def frames():
        for k in range(60):
            image = road.copy()
            x = 10 + 4 * k
            cv2.rectangle(image, (x, 100), (x + 40, 130), (200, 60, 40), -1)
            cv2.rectangle(image, (x + 8, 104), (x + 30, 112), (30, 30, 30), -1)
            yield image

    both = observe_traffic(frames(), 30.0)
    plain = observe_traffic(frames(), 30.0, vehicle_regions=False)
    assert len(both.blobs) > 0 and plain.blobs == []
    assert len(plain.tracks) == len(both.tracks) > 0
    assert all(np.array_equal(a, b) for a, b in zip(plain.tracks, both.tracks))
    assert np.array_equal(plain.segments, both.segments)
    assert np.array_equal(plain.background, both.background)
