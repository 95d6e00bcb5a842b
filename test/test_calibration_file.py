"""Calibration file: the three modes, ctod, save/load and every refusal, with exact truth."""

import copy

import numpy as np
import pytest
from vspeed_ros.core.camera.calibration import (calibration_from_dict, check_image_size,
                                                load_calibration, save_calibration)
from vspeed_ros.core.camera.camera import CameraModel
import yaml

WIDTH, HEIGHT = 640, 480
K = np.array([[536.0, 0.0, 342.0], [0.0, 536.0, 236.0], [0.0, 0.0, 1.0]])
DIST = [-0.2, 0.05, 0.001, -0.0005, 0.0]
# Lane-marking corners over 4 lanes and 40 m of road ahead of the camera.
WORLD = np.array([[-4.0, 10.0], [4.0, 10.0], [-4.0, 25.0], [4.0, 25.0],
                  [0.0, 15.0], [-2.0, 35.0], [3.0, 40.0], [-3.5, 18.0]])


def truth_camera(dist=DIST) -> CameraModel:
    """Return the camera every file in this module describes: 8 m up, looking 30 m ahead."""
    return CameraModel.looking_at([1.0, -2.0, 8.0], [0.0, 28.0, 0.0], K, WIDTH, HEIGHT,
                                  dist_coeffs=dist)


def block(matrix) -> dict:
    """Return a ROS {rows, cols, data} block."""
    m = np.atleast_2d(np.asarray(matrix, dtype=float))
    return {'rows': m.shape[0], 'cols': m.shape[1], 'data': m.ravel().tolist()}


def base_dict(camera: CameraModel, *, intrinsics=True, extrinsics=True, points=True,
              world=WORLD) -> dict:
    """Build a calibration dictionary of `camera` with the chosen blocks."""
    d = {'image_width': WIDTH, 'image_height': HEIGHT, 'camera_name': 'road_cam'}
    if intrinsics:
        d.update({'camera_matrix': block(camera.K), 'distortion_model': 'plumb_bob',
                  'distortion_coefficients': block(camera.dist)})
    if extrinsics:
        d['extrinsics'] = {'rotation': block(camera.R), 'translation': camera.t.tolist()}
    if points:
        pixels = camera.project(np.column_stack([WORLD, np.zeros(len(WORLD))]))
        d['ground_points'] = [{'pixel': p.tolist(), 'world': w.tolist()}
                              for p, w in zip(pixels, world)]
    return d


def test_extrinsics_mode_maps_like_the_camera():
    camera = truth_camera()
    cal = calibration_from_dict(base_dict(camera, points=False))
    assert cal.mode == 'extrinsics'
    assert cal.reprojection_error_px is None and cal.scale == 1.0
    assert (cal.width, cal.height, cal.camera_name) == (WIDTH, HEIGHT, 'road_cam')
    u, v = camera.road_to_image(WORLD[:, 0], WORLD[:, 1], 1.2)
    x, y = cal.mapping.image_to_road(u, v, height=1.2)
    np.testing.assert_allclose(np.column_stack([x, y]), WORLD, atol=1e-9)


def test_extrinsics_with_points_reports_reprojection_error():
    cal = calibration_from_dict(base_dict(truth_camera()))
    assert cal.mode == 'extrinsics'
    assert cal.reprojection_error_px == pytest.approx(0.0, abs=1e-9)


def test_pose_from_points_recovers_the_pose():
    camera = truth_camera()
    cal = calibration_from_dict(base_dict(camera, extrinsics=False))
    assert cal.mode == 'pose_from_points'
    assert cal.reprojection_error_px < 1e-6
    np.testing.assert_allclose(cal.camera.R, camera.R, atol=1e-6)
    np.testing.assert_allclose(cal.camera.t, camera.t, atol=1e-6)
    np.testing.assert_allclose(cal.camera.camera_center, [1.0, -2.0, 8.0], atol=1e-6)


def test_homography_mode_from_points_alone():
    camera = truth_camera(dist=None)
    cal = calibration_from_dict(base_dict(camera, intrinsics=False, extrinsics=False))
    assert cal.mode == 'homography' and cal.camera is None
    assert cal.reprojection_error_px < 1e-6
    u, v = camera.road_to_image(2.0, 20.0)
    x, y = cal.mapping.image_to_road(u, v)
    assert (x, y) == pytest.approx((2.0, 20.0), abs=1e-6)


@pytest.mark.parametrize('mode', ['extrinsics', 'pose_from_points', 'homography'])
def test_reference_distance_corrects_a_wrong_unit(mode):
    # The ground points were written in feet (world unit wrong by 1/0.3048);
    # a reference of two pixels 10 m apart on the road restores metres exactly
    # (ctod = d_manual / d_calculated, eq. 5.1).
    factor = 1.0 / 0.3048
    true_camera = truth_camera(dist=None if mode == 'homography' else DIST)
    # The same view, described in feet: every length multiplied by `factor`.
    feet_camera = CameraModel(true_camera.K, true_camera.dist, true_camera.R,
                              true_camera.t * factor, WIDTH, HEIGHT)
    d = base_dict(feet_camera, intrinsics=mode != 'homography',
                  extrinsics=mode == 'extrinsics', points=mode != 'extrinsics',
                  world=WORLD)
    if mode != 'extrinsics':
        for entry, w in zip(d['ground_points'], WORLD * factor):
            entry['world'] = w.tolist()
        pixels = feet_camera.project(np.column_stack([WORLD * factor, np.zeros(len(WORLD))]))
        for entry, p in zip(d['ground_points'], pixels):
            entry['pixel'] = p.tolist()
    a, b = true_camera.road_to_image(np.array([-1.0, 5.0]), np.array([12.0, 20.0]))
    d['reference_distance'] = {'pixels': [[a[0], b[0]], [a[1], b[1]]],
                               'meters': float(np.hypot(6.0, 8.0))}
    cal = calibration_from_dict(d)
    assert cal.mode == mode
    assert cal.scale == pytest.approx(0.3048, rel=1e-9)
    u, v = true_camera.road_to_image(WORLD[:, 0], WORLD[:, 1])
    x, y = cal.mapping.image_to_road(u, v)
    np.testing.assert_allclose(np.column_stack([x, y]), WORLD, atol=1e-6)


def test_save_and_load_round_trip(tmp_path):
    camera = truth_camera()
    d = base_dict(camera, extrinsics=False)
    a, b = camera.road_to_image(np.array([0.0, 0.0]), np.array([10.0, 22.0]))
    d['reference_distance'] = {'pixels': [[a[0], b[0]], [a[1], b[1]]], 'meters': 12.0}
    cal = calibration_from_dict(d)
    path = tmp_path / 'road.yaml'
    save_calibration(cal, path)
    loaded = load_calibration(path)
    assert loaded.mode == 'pose_from_points'
    assert loaded.scale == pytest.approx(cal.scale, rel=1e-12)
    u, v = np.array([100.0, 300.0, 500.0]), np.array([300.0, 400.0, 450.0])
    np.testing.assert_allclose(loaded.mapping.image_to_road(u, v),
                               cal.mapping.image_to_road(u, v), atol=1e-9)
    text = yaml.safe_load(path.read_text())
    assert text['camera_matrix']['data'] == pytest.approx(K.ravel().tolist())
    assert text['distortion_model'] == 'plumb_bob'
    assert len(text['ground_points']) == len(WORLD)
    # An extrinsics calibration keeps its pose.
    cal = calibration_from_dict(base_dict(camera, points=False))
    save_calibration(cal, path)
    assert load_calibration(path).mode == 'extrinsics'


def test_example_file_loads(repo_root):
    cal = load_calibration(repo_root / 'config' / 'example_road.yaml')
    assert cal.mode == 'pose_from_points'
    assert cal.reprojection_error_px < 0.1
    check_image_size(cal, cal.width, cal.height)


def test_check_image_size_names_the_field():
    cal = calibration_from_dict(base_dict(truth_camera(), points=False))
    check_image_size(cal, WIDTH, HEIGHT)
    with pytest.raises(ValueError, match='image_width'):
        check_image_size(cal, 320, 240)


def _looking_up() -> dict:
    camera = CameraModel.looking_at([0.0, 0.0, 8.0], [0.0, 10.0, 30.0], K, WIDTH, HEIGHT)
    return base_dict(camera, points=False)


def _below_road() -> dict:
    camera = CameraModel.looking_at([0.0, 0.0, -3.0], [0.0, 10.0, -10.0], K, WIDTH, HEIGHT)
    return base_dict(camera, points=False)


def _in_road() -> dict:
    camera = CameraModel.looking_at([0.0, 0.0, 0.0], [0.0, 10.0, -1.0], K, WIDTH, HEIGHT)
    return base_dict(camera, points=False)


def _edit(path: list, value, **blocks):
    """Return a function that sets d[path...] = value on a fresh calibration dict."""
    def make() -> dict:
        d = base_dict(truth_camera(), **blocks)
        target = d
        for key in path[:-1]:
            target = target[key]
        if value is _DELETE:
            del target[path[-1]]
        else:
            target[path[-1]] = copy.deepcopy(value)
        return d
    return make


_DELETE = object()
_NOPOSE = {'extrinsics': False}
_ROT_BAD = {'rows': 3, 'cols': 3, 'data': [1, 0, 0, 0, 1, 0, 0, 0, 2]}
_FLAT = [{'pixel': [100.0 + 10 * i, 300.0 + 5 * i], 'world': [float(i), 2.0 * i]}
         for i in range(5)]

REFUSALS = [
    ('nan camera_matrix', _edit(['camera_matrix', 'data', 0], float('nan')), 'camera_matrix'),
    ('singular camera_matrix', _edit(['camera_matrix', 'data', 4], 0.0), 'camera_matrix'),
    ('camera_matrix size', _edit(['camera_matrix', 'data'], [1.0, 2.0]), 'camera_matrix'),
    ('inf translation', _edit(['extrinsics', 'translation', 2], float('inf')),
     'extrinsics.translation'),
    ('not a rotation', _edit(['extrinsics', 'rotation'], _ROT_BAD), 'extrinsics.rotation'),
    ('camera below road', _below_road, 'extrinsics'),
    ('camera in road plane', _in_road, 'extrinsics'),
    ('road behind camera', _looking_up, 'extrinsics'),
    ('extrinsics without intrinsics',
     _edit(['camera_matrix'], _DELETE, points=False), 'extrinsics'),
    ('nothing locates the road', _edit(['extrinsics'], _DELETE, points=False),
     'cannot locate the road plane'),
    ('three points', _edit(['ground_points'], _FLAT[:3], **_NOPOSE), 'ground_points'),
    ('collinear points', _edit(['ground_points'], _FLAT, **_NOPOSE), 'ground_points'),
    ('nan ground point', _edit(['ground_points', 0, 'pixel', 0], float('nan'), **_NOPOSE),
     'ground_points'),
    ('ground point world z', _edit(['ground_points', 0, 'world'], [1.0, 2.0, 3.0],
                                   **_NOPOSE), r'ground_points\[0\]\.world'),
    ('left-handed points', lambda: _left_handed(), 'ground_points'),
    ('collinear road points', lambda: _collinear_world(), 'ground_points: the world'),
    ('dist size', _edit(['distortion_coefficients', 'data'], [0.1, 0.2]),
     'distortion_coefficients'),
    ('dist model', _edit(['distortion_model'], 'fisheye'), 'distortion_model'),
    ('missing width', _edit(['image_width'], _DELETE), 'image_width'),
    ('bad height', _edit(['image_height'], -480), 'image_height'),
    ('negative reference', _edit(['reference_distance'],
                                 {'pixels': [[300, 400], [340, 300]], 'meters': -1.0}),
     'reference_distance.meters'),
    ('reference above horizon', _edit(['reference_distance'],
                                      {'pixels': [[300, 0], [340, 5]], 'meters': 5.0}),
     'reference_distance.pixels'),
    ('reference one pixel', _edit(['reference_distance'],
                                  {'pixels': [[300, 400], [300, 400]], 'meters': 5.0}),
     'reference_distance.pixels'),
    ('homography with distortion', _edit(['camera_matrix'], _DELETE, **_NOPOSE),
     'distortion_coefficients'),
]


def _left_handed() -> dict:
    d = base_dict(truth_camera(), extrinsics=False)
    for entry in d['ground_points']:
        entry['world'] = [entry['world'][1], entry['world'][0]]   # x <-> y: a mirror
    return d


def _collinear_world() -> dict:
    d = base_dict(truth_camera(), extrinsics=False)
    for i, entry in enumerate(d['ground_points']):
        entry['world'] = [float(i), 2.0 * i]   # pixels span an area, road points a line
    return d


@pytest.mark.parametrize('make, field', [r[1:] for r in REFUSALS],
                         ids=[r[0] for r in REFUSALS])
def test_refusals_name_the_field(make, field):
    with pytest.raises(ValueError, match=field):
        calibration_from_dict(make())


def test_load_names_the_file(tmp_path):
    path = tmp_path / 'broken.yaml'
    path.write_text('image_width: 640\nimage_height: [\n')
    with pytest.raises(ValueError, match='broken.yaml.*YAML'):
        load_calibration(path)
    path.write_text(yaml.safe_dump(_looking_up()))
    with pytest.raises(ValueError, match='broken.yaml: extrinsics'):
        load_calibration(path)
    with pytest.raises(ValueError, match='missing.yaml'):
        load_calibration(tmp_path / 'missing.yaml')
