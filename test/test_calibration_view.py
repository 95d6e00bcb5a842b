"""What `calibrate page` draws, against rendered scenes' exact cameras."""

from calibrate_page_scene import intrinsics, scene_and_camera, truth_points
import numpy as np
import pytest
from vspeed_ros.core.camera.calibration import solve_ground_calibration
from vspeed_ros.core.camera.calibration_view import (camera_pose, check_points, grid_runs,
                                                     horizon_runs)
from vspeed_ros.core.render import load_preset, scene_camera
from vspeed_ros.core.render.calibration_files import ground_points


def _pose_calibration(pixels=None, world=None):
    scene, _ = scene_and_camera()
    if pixels is None:
        pixels, world = truth_points()
    return solve_ground_calibration(pixels, world, intrinsics=intrinsics())


def _homography_scene():
    scene = load_preset('demo')  # no lens distortion: the homography is exact
    camera = scene_camera(scene)
    points = ground_points(scene, camera, 12)
    pixels = np.array([p['pixel'] for p in points])
    world = np.array([p['world'] for p in points])
    return scene, camera, solve_ground_calibration(pixels, world,
                                                   size=(scene.width, scene.height),
                                                   self_calibrate=False)


def test_camera_height_and_pitch_are_the_scenes():
    scene, _ = scene_and_camera()
    pose = camera_pose(_pose_calibration())
    position, target = np.array(scene.camera.position), np.array(scene.camera.target)
    # Pitch of the line of sight from the camera position to its target.
    drop = position[2] - target[2]
    truth_pitch = np.degrees(np.arctan2(drop, np.hypot(*(target - position)[:2])))
    assert pose['height_m'] == pytest.approx(position[2], abs=1e-6)
    assert pose['pitch_deg'] == pytest.approx(truth_pitch, abs=1e-6)
    np.testing.assert_allclose(pose['center_m'], position, atol=1e-6)


def test_reference_distance_scales_the_camera_height():
    pixels, world = truth_points()
    _, camera = scene_and_camera()
    ends = camera.road_to_image(np.array([0.0, 0.0]), np.array([5.0, 15.0]))
    reference = {'pixels': np.column_stack(ends).tolist(), 'meters': 20.0}  # truth: 10 m
    cal = solve_ground_calibration(pixels, world, intrinsics=intrinsics(), reference=reference)
    assert cal.scale == pytest.approx(2.0, rel=1e-9)
    assert camera_pose(cal)['height_m'] == pytest.approx(13.0, abs=1e-5)


def test_homography_has_no_pose():
    assert camera_pose(_homography_scene()[2]) is None


@pytest.mark.parametrize('case', ['pose_with_distortion', 'homography'])
def test_horizon_is_where_rays_run_parallel_to_the_road(case):
    if case == 'homography':
        _, camera, cal = _homography_scene()
    else:
        _, camera = scene_and_camera()
        cal = _pose_calibration()
    runs = horizon_runs(cal)
    assert runs
    points = np.vstack(runs)
    assert np.any((points[:, 0] >= 0) & (points[:, 0] < cal.width))
    # The true camera's ray through each horizon pixel: d = R^T [x', y', 1]
    # has no vertical component (it meets the road at infinity).
    xn, yn = camera.undistort_normalized(points[:, 0], points[:, 1])
    rays = np.column_stack([xn, yn, np.ones_like(xn)]) @ camera.R
    assert np.max(np.abs(rays[:, 2]) / np.linalg.norm(rays, axis=1)) < 1e-6


def test_grid_lines_lie_on_their_road_coordinate():
    _, camera = scene_and_camera()
    cal = _pose_calibration()
    lines = grid_runs(cal)
    majors = [line for line in lines if line['major']]
    assert len(majors) >= 6
    for line in majors:
        axis, value = line['label'].split('=')
        value = float(value.split()[0])
        for run in line['runs']:
            x, y = camera.image_to_road(run[:, 0], run[:, 1])
            # Put the point back on its line and reproject: the pixel distance
            # is how far the drawn line is from the true one.
            x, y = (np.full_like(x, value), y) if axis == 'x' else (x, np.full_like(y, value))
            u, v = camera.road_to_image(x, y)
            assert np.nanmax(np.hypot(u - run[:, 0], v - run[:, 1])) < 1e-6


def test_exact_points_agree():
    check = check_points(_pose_calibration())
    assert np.max(check.errors_px) < 1e-6 and np.max(check.left_out_px) < 1e-6
    assert not np.any(check.disagrees)


@pytest.mark.parametrize('case, index', [('pose_with_distortion', 1), ('pose_with_distortion', 2),
                                         ('pose_with_distortion', 10), ('homography', 5)])
def test_a_point_clicked_8_px_off_disagrees_alone(case, index):
    if case == 'homography':
        scene, camera, _ = _homography_scene()
        points = ground_points(scene, camera, 12)
        pixels = np.array([p['pixel'] for p in points])
        world = np.array([p['world'] for p in points])
    else:
        pixels, world = truth_points()
    pixels = pixels.copy()
    pixels[index] += [4.8, -6.4]  # 8 px off
    if case == 'homography':
        cal = solve_ground_calibration(pixels, world, size=(scene.width, scene.height),
                                       self_calibrate=False)
    else:
        cal = _pose_calibration(pixels, world)
    check = check_points(cal, tolerance_px=2.0)
    # Its neighbours, pulled by it in the fit, are not blamed.
    assert np.flatnonzero(check.disagrees).tolist() == [index]
    # Measured against the exact others, the point's error is the 8 px.
    assert check.left_out_px[index] == pytest.approx(8.0, abs=1e-6)
    assert np.max(np.delete(check.left_out_px, index)) < 1e-6


def test_two_bad_points_are_both_found():
    pixels, world = truth_points()
    pixels = pixels.copy()
    pixels[1] += [0.0, 8.0]
    pixels[6] += [6.0, 0.0]
    check = check_points(_pose_calibration(pixels, world), tolerance_px=2.0)
    assert np.flatnonzero(check.disagrees).tolist() == [1, 6]
    np.testing.assert_allclose(check.left_out_px[[1, 6]], [8.0, 6.0], atol=1e-6)


def test_a_small_error_under_the_tolerance_is_not_marked():
    pixels, world = truth_points()
    pixels = pixels.copy()
    pixels[3] += [1.5, 0.0]
    check = check_points(_pose_calibration(pixels, world), tolerance_px=2.0)
    assert not np.any(check.disagrees)
    assert check.left_out_px[3] == pytest.approx(1.5, abs=1e-6)


def test_solve_needs_a_size_or_intrinsics_and_matching_points():
    pixels, world = truth_points()
    with pytest.raises(ValueError, match='image size'):
        solve_ground_calibration(pixels, world)
    with pytest.raises(ValueError, match='ground_points: expected'):
        solve_ground_calibration(pixels, world[:3], size=(640, 360))
    with pytest.raises(ValueError, match='at least 4'):
        solve_ground_calibration([], [], size=(640, 360))
