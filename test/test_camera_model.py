"""Camera model, homography and scaled mapping against synthetic cameras with exact truth."""

import numpy as np
import pytest
from vspeed_ros.core.camera.camera import CameraModel, HomographyMapping, ScaledMapping
from vspeed_ros.core.camera.road_fit import fit_homography, solve_pose

WIDTH, HEIGHT = 640, 480


def random_camera(rng: np.random.Generator, distortion: str | None) -> CameraModel:
    """
    Draw a pole camera: height 3-15 m, pitch 5-60 deg, random yaw and roll.

    Distortion, when asked for, stays monotonic over the whole image (a real
    lens calibration does), so every pixel has one undistorted preimage.
    """
    h = rng.uniform(3.0, 15.0)
    pitch = np.radians(rng.uniform(5.0, 60.0))
    yaw = rng.uniform(-np.pi, np.pi)
    f = rng.uniform(500.0, 1200.0)
    K = [[f, 0.0, WIDTH / 2 + rng.uniform(-10, 10)],
         [0.0, f * rng.uniform(0.98, 1.02), HEIGHT / 2 + rng.uniform(-10, 10)],
         [0.0, 0.0, 1.0]]
    position = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), h])
    ahead = h / np.tan(pitch)
    target = position + [ahead * np.cos(yaw), ahead * np.sin(yaw), -h]
    dist = None
    model = 'plumb_bob'
    if distortion == 'plumb_bob':
        dist = [rng.uniform(-0.2, 0.05), rng.uniform(0.0, 0.05), rng.uniform(-1e-3, 1e-3),
                rng.uniform(-1e-3, 1e-3), 0.0]
    elif distortion == 'rational_polynomial':
        model = distortion
        dist = [rng.uniform(-0.2, 0.05), rng.uniform(0.0, 0.05), rng.uniform(-1e-3, 1e-3),
                rng.uniform(-1e-3, 1e-3), 0.0, rng.uniform(0.0, 0.05), 0.0, 0.0]
    return CameraModel.looking_at(position, target, K, WIDTH, HEIGHT, dist_coeffs=dist,
                                  roll=rng.uniform(-0.1, 0.1), distortion_model=model)


def visible_road_points(camera: CameraModel, rng: np.random.Generator, n: int,
                        z: float = 0.0) -> np.ndarray:
    """Return n road points (x, y, z) seen inside the image, from random pixels."""
    u = rng.uniform(0, WIDTH - 1, 20 * n)
    v = rng.uniform(0, HEIGHT - 1, 20 * n)
    x, y = camera.image_to_road(u, v, height=z)
    # Keep points within 80 m of the camera (the far field near the horizon
    # is not where vehicles are measured).
    c = camera.camera_center
    ok = np.isfinite(x) & (np.hypot(x - c[0], y - c[1]) < 80.0)
    pts = np.column_stack([x[ok], y[ok], np.full(ok.sum(), z)])[:n]
    assert len(pts) == n
    return pts


@pytest.mark.parametrize('distortion', [None, 'plumb_bob', 'rational_polynomial'])
def test_round_trip_random_cameras(distortion):
    rng = np.random.default_rng(42)
    for _ in range(25):
        camera = random_camera(rng, distortion)
        for z in (0.0, 1.5):
            # Road points drawn independently of image_to_road: a grid ahead.
            pts = visible_road_points(camera, rng, 50, z)
            x_true = pts[:, 0] + rng.uniform(-0.3, 0.3, len(pts))
            y_true = pts[:, 1] + rng.uniform(-0.3, 0.3, len(pts))
            u, v = camera.road_to_image(x_true, y_true, z)
            inside = (u >= 0) & (u < WIDTH) & (v >= 0) & (v < HEIGHT)
            x, y = camera.image_to_road(u[inside], v[inside], height=z)
            np.testing.assert_allclose(x, x_true[inside], atol=1e-6, rtol=0)
            np.testing.assert_allclose(y, y_true[inside], atol=1e-6, rtol=0)


def test_undistortion_is_exact_to_1e9_px():
    rng = np.random.default_rng(3)
    camera = random_camera(rng, 'plumb_bob')
    u, v = np.meshgrid(np.linspace(0, WIDTH - 1, 30), np.linspace(0, HEIGHT - 1, 30))
    xn, yn = camera.undistort_normalized(u, v)
    # Re-distort with the camera itself: a point at depth 1 on the ray.
    C = camera.camera_center
    rays = np.stack([xn.ravel(), yn.ravel(), np.ones(xn.size)], axis=1) @ camera.R
    pixels = camera.project(C + rays)
    np.testing.assert_allclose(pixels[:, 0], u.ravel(), atol=1e-9, rtol=0)
    np.testing.assert_allclose(pixels[:, 1], v.ravel(), atol=1e-9, rtol=0)


def test_looking_at_geometry():
    K = [[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]]
    camera = CameraModel.looking_at([0.0, 0.0, 10.0], [0.0, 20.0, 0.0], K, WIDTH, HEIGHT)
    np.testing.assert_allclose(camera.camera_center, [0.0, 0.0, 10.0], atol=1e-12)
    # The target is on the optical axis: the principal point.
    u, v = camera.road_to_image(0.0, 20.0)
    assert u == pytest.approx(320.0, abs=1e-9) and v == pytest.approx(240.0, abs=1e-9)
    # Looking along +y: road +x is image right, nearer road is image down.
    u_right, _ = camera.road_to_image(1.0, 20.0)
    _, v_near = camera.road_to_image(0.0, 15.0)
    assert u_right > 320.0 and v_near > 240.0
    # Ground plane homography agrees with projection (no distortion).
    H = camera.ground_homography()
    w = H @ [3.0, 12.0, 1.0]
    assert w[2] > 0
    u3, v3 = camera.road_to_image(3.0, 12.0)
    np.testing.assert_allclose(w[:2] / w[2], [u3, v3], atol=1e-9)
    # A point straight below the camera's back is behind it.
    assert np.all(np.isnan(camera.project([[0.0, -5.0, 10.0]])))


def test_looking_straight_down():
    K = [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]
    camera = CameraModel.looking_at([2.0, 3.0, 20.0], [2.0, 3.0, 0.0], K, WIDTH, HEIGHT)
    x, y = camera.image_to_road(320.0 + 50.0, 240.0)
    # Image x is road +x; 50 px at f = 500 and 20 m is 2 m.
    assert x == pytest.approx(4.0, abs=1e-9) and y == pytest.approx(3.0, abs=1e-9)


def test_image_to_road_above_horizon_is_nan():
    K = [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]
    # Pitch atan(5/50): the horizon is 50 px above the principal point.
    camera = CameraModel.looking_at([0.0, 0.0, 5.0], [0.0, 50.0, 0.0], K, WIDTH, HEIGHT)
    x, y = camera.image_to_road([320.0, 320.0], [100.0, 300.0])
    assert np.isnan(x[0]) and np.isnan(y[0])
    assert np.isfinite(x[1]) and np.isfinite(y[1])
    # Broadcasting: a row of u against a column of v.
    x, _ = camera.image_to_road(np.arange(3.0)[None, :], np.array([[300.0], [400.0]]))
    assert x.shape == (2, 3)


def test_pose_from_exact_points_recovers_pose():
    rng = np.random.default_rng(7)
    for distortion in (None, 'plumb_bob', 'rational_polynomial'):
        for _ in range(10):
            camera = random_camera(rng, distortion)
            pts = visible_road_points(camera, rng, 8)
            pixels = camera.project(pts)
            fit = solve_pose(pixels, pts[:, :2], camera.K, camera.dist)
            np.testing.assert_allclose(fit.rotation, camera.R, atol=1e-6)
            np.testing.assert_allclose(fit.translation, camera.t, atol=1e-6)
            assert fit.rms_px < 1e-6


def test_pose_from_noisy_points_maps_within_bound():
    # 0.5 px noise on 8 points spread over the image: road points inside the
    # region the ground points cover map within 2% of their distance from
    # the camera's foot (measured worst case about 1%).
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(20):
        camera = random_camera(rng, 'plumb_bob')
        pts = visible_road_points(camera, rng, 8)
        pixels = camera.project(pts) + rng.normal(0.0, 0.5, (8, 2))
        fit = solve_pose(pixels, pts[:, :2], camera.K, camera.dist)
        solved = CameraModel(camera.K, camera.dist, fit.rotation, fit.translation,
                             WIDTH, HEIGHT)
        probe = visible_road_points(camera, rng, 200)
        lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
        probe = probe[np.all((probe[:, :2] >= lo) & (probe[:, :2] <= hi), axis=1)]
        u, v = camera.road_to_image(probe[:, 0], probe[:, 1])
        x, y = solved.image_to_road(u, v)
        foot = camera.camera_center[:2]
        rel = np.hypot(x - probe[:, 0], y - probe[:, 1]) / np.hypot(*(probe[:, :2] - foot).T)
        worst = max(worst, float(np.max(rel)))
    assert worst < 0.02


def test_homography_mapping_matches_camera_without_distortion():
    rng = np.random.default_rng(5)
    camera = random_camera(rng, None)
    pts = visible_road_points(camera, rng, 6)
    fit = fit_homography(camera.project(pts), pts[:, :2])
    assert fit.rms_px < 1e-6
    mapping = HomographyMapping(fit.homography, WIDTH, HEIGHT)
    u, v = np.meshgrid(np.linspace(0, WIDTH - 1, 20), np.linspace(0, HEIGHT - 1, 20))
    x_cam, y_cam = camera.image_to_road(u, v)
    x_h, y_h = mapping.image_to_road(u, v)
    # Same NaN pattern (above the horizon) and same road points below it.
    np.testing.assert_array_equal(np.isnan(x_cam), np.isnan(x_h))
    ok = np.isfinite(x_cam)
    np.testing.assert_allclose(x_h[ok], x_cam[ok], atol=1e-6)
    np.testing.assert_allclose(y_h[ok], y_cam[ok], atol=1e-6)
    ub, vb = mapping.road_to_image(x_h[ok], y_h[ok])
    np.testing.assert_allclose(ub, u[ok], atol=1e-6)
    np.testing.assert_allclose(vb, v[ok], atol=1e-6)
    with pytest.raises(ValueError, match='height'):
        mapping.image_to_road(100.0, 300.0, height=1.0)
    with pytest.raises(ValueError, match='z'):
        mapping.road_to_image(1.0, 2.0, z=0.5)


def test_scaled_mapping_multiplies_road_coordinates():
    K = [[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]]
    camera = CameraModel.looking_at([0.0, 0.0, 6.0], [0.0, 30.0, 0.0], K, WIDTH, HEIGHT)
    scaled = ScaledMapping(camera, 2.5)
    x0, y0 = camera.image_to_road(400.0, 350.0)
    x1, y1 = scaled.image_to_road(400.0, 350.0)
    assert (x1, y1) == pytest.approx((2.5 * x0, 2.5 * y0), abs=1e-12)
    u, v = scaled.road_to_image(x1, y1)
    assert (u, v) == pytest.approx((400.0, 350.0), abs=1e-9)
    # Heights are in corrected metres: h = 2.5 is z = 1 of the inner camera.
    x2, y2 = scaled.image_to_road(400.0, 350.0, height=2.5)
    x3, y3 = camera.image_to_road(400.0, 350.0, height=1.0)
    assert (x2, y2) == pytest.approx((2.5 * x3, 2.5 * y3), abs=1e-12)
    with pytest.raises(ValueError, match='scale'):
        ScaledMapping(camera, 0.0)


@pytest.mark.parametrize('kwargs, field', [
    ({'camera_matrix': [[0, 0, 320], [0, 500, 240], [0, 0, 1]]}, 'camera_matrix'),
    ({'camera_matrix': [[500, 0, 320], [0, 500, 240], [0, 1, 1]]}, 'camera_matrix'),
    ({'camera_matrix': [[np.nan, 0, 320], [0, 500, 240], [0, 0, 1]]}, 'camera_matrix'),
    ({'rotation': np.diag([1.0, 1.0, 1.1])}, 'rotation'),
    ({'rotation': np.diag([1.0, 1.0, -1.0])}, 'rotation'),
    ({'translation': [0, 0, np.inf]}, 'translation'),
    ({'dist_coeffs': [0.1, 0.0, 0.0]}, 'distortion_coefficients'),
    ({'distortion_model': 'fisheye'}, 'distortion_model'),
])
def test_camera_model_refuses_bad_numbers(kwargs, field):
    args = {'camera_matrix': [[500, 0, 320], [0, 500, 240], [0, 0, 1]], 'dist_coeffs': None,
            'rotation': np.eye(3), 'translation': [0, 0, 5], 'width': WIDTH,
            'height': HEIGHT}
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        CameraModel(**args)
