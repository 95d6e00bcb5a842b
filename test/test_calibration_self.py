"""Ground points alone give a full camera (issue 14): known cameras recovered, refusals."""

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from vspeed_ros.cli.calibrate import main as calibrate_main
from vspeed_ros.cli.estimate import main as estimate_main
from vspeed_ros.cli.simulate import main as simulate_main
from vspeed_ros.core.camera.calibration import calibration_from_dict, load_calibration
from vspeed_ros.core.camera.camera import CameraModel
from vspeed_ros.core.camera.self_calibration import (camera_geometry,
                                                     focal_squared_from_homography, image_centre,
                                                     self_calibrate)
from vspeed_ros.core.pipeline.params import validate_params
from vspeed_ros.core.render import load_preset
from vspeed_ros.core.render.calibration_files import ground_points
from vspeed_ros.core.render.render import scene_camera
from vspeed_ros.core.tracking.measure_point import road_plane_fallback
import yaml

# The targets.
EXACT_FOCAL_REL = 0.01
EXACT_POSE_DEG = 0.2
NOISY_FOCAL_REL = 0.05

# The traffic scenes of the renderer (urban and robust_urban without their
# lens distortion: a homography has none).
PRESETS = ('highway', 'urban', 'hd', 'demo', 'robust_highway', 'robust_urban')


def preset_points(name: str, count: int = 16) -> tuple:
    """Return a preset's distortion-free camera and its exact ground points."""
    scene = load_preset(name)
    camera = scene_camera(scene)
    camera = CameraModel(camera.K, None, camera.R, camera.t, camera.width, camera.height)
    points = ground_points(scene, camera, count=count)
    pixels = np.array([p['pixel'] for p in points])
    world = np.array([p['world'] for p in points])
    return camera, pixels, world


def rotation_error_deg(R: np.ndarray, R_true: np.ndarray) -> float:
    """Return the angle of the rotation between two orientations, degrees."""
    return math.degrees(float(np.linalg.norm(cv2.Rodrigues(R @ R_true.T)[0])))


def looking_camera(focal: float, height: float, pitch_deg: float, yaw_deg: float = 15.0,
                   roll_deg: float = 0.0, size=(640, 480)) -> CameraModel:
    """Return a camera `height` m up, pitched down, principal point at the centre."""
    w, h = size
    cx, cy = image_centre(w, h)
    K = np.array([[focal, 0.0, cx], [0.0, focal, cy], [0.0, 0.0, 1.0]])
    distance = height / math.tan(math.radians(pitch_deg))
    target = [distance * math.sin(math.radians(yaw_deg)),
              distance * math.cos(math.radians(yaw_deg)), 0.0]
    return CameraModel.looking_at([0.0, 0.0, height], target, K, w, h,
                                  roll=math.radians(roll_deg))


def image_points(camera: CameraModel, count: int, rng: np.random.Generator) -> tuple:
    """Return `count` road points seen in the lower 60 % of the image, and their pixels."""
    world = []
    while len(world) < count:
        u = rng.uniform(0.05, 0.95) * camera.width
        v = rng.uniform(0.4, 0.95) * camera.height
        x, y = camera.image_to_road(u, v)
        if np.isfinite(x):
            world.append([float(x), float(y)])
    world = np.array(world)
    pixels = camera.project(np.column_stack([world, np.zeros(len(world))]))
    return pixels, world


@pytest.mark.parametrize('name', PRESETS)
def test_exact_points_recover_the_rendered_camera(name):
    camera, pixels, world = preset_points(name)
    fit = self_calibrate(pixels, world, camera.width, camera.height)
    assert fit.observable, fit.reason
    assert fit.focal_px == pytest.approx(camera.K[0, 0], rel=EXACT_FOCAL_REL)
    assert rotation_error_deg(fit.rotation, camera.R) < EXACT_POSE_DEG
    truth = camera_geometry(camera.K, camera.R, camera.t)
    found = camera_geometry(fit.camera_matrix, fit.rotation, fit.translation)
    assert found.height_m == pytest.approx(truth.height_m, rel=1e-3)
    assert found.horizon_v == pytest.approx(truth.horizon_v, abs=0.1)
    assert fit.rms_px < 1e-6
    # Machine precision in fact, far inside the targets.
    assert fit.focal_px == pytest.approx(camera.K[0, 0], rel=1e-8)


@pytest.mark.parametrize('pitch', [8.0, 20.0, 45.0, 70.0])
def test_exact_points_random_cameras(pitch):
    rng = np.random.default_rng(int(pitch))
    for _ in range(5):
        focal = rng.uniform(400.0, 1500.0)
        camera = looking_camera(focal, rng.uniform(4.0, 15.0), pitch, rng.uniform(-40, 40),
                                rng.uniform(-4.0, 4.0))
        pixels, world = image_points(camera, 6, rng)
        fit = self_calibrate(pixels, world, camera.width, camera.height)
        assert fit.observable, fit.reason
        assert fit.focal_px == pytest.approx(focal, rel=EXACT_FOCAL_REL)
        assert rotation_error_deg(fit.rotation, camera.R) < EXACT_POSE_DEG
        np.testing.assert_allclose(-fit.rotation.T @ fit.translation, camera.camera_center,
                                   atol=1e-3 * camera.camera_center[2])


def test_closed_form_alone_is_exact():
    camera = looking_camera(800.0, 9.0, 20.0, 25.0, 2.0)
    f2 = focal_squared_from_homography(camera.ground_homography(),
                                       image_centre(camera.width, camera.height))
    assert math.sqrt(f2) == pytest.approx(800.0, rel=1e-9)


@pytest.mark.parametrize('name', PRESETS)
def test_half_pixel_noise_on_six_points(name):
    camera, pixels, world = preset_points(name)
    rng = np.random.default_rng(14)
    errors = []
    for _ in range(20):
        pick = rng.choice(len(pixels), 6, replace=False)
        noisy = pixels[pick] + rng.normal(0.0, 0.5, (6, 2))
        fit = self_calibrate(noisy, world[pick], camera.width, camera.height)
        assert fit.observable, fit.reason
        errors.append(abs(fit.focal_px / camera.K[0, 0] - 1.0))
        # The printed uncertainty is of the size of the error.
        assert fit.focal_sigma_px < 0.05 * camera.K[0, 0]
    assert max(errors) < NOISY_FOCAL_REL


@pytest.mark.parametrize('pitch', [90.0, 88.0])
def test_top_down_view_leaves_the_focal_length_unobservable(pitch):
    camera = looking_camera(700.0, 12.0, pitch, 0.0)
    rng = np.random.default_rng(3)
    pixels, world = image_points(camera, 8, rng)
    fit = self_calibrate(pixels + rng.normal(0.0, 0.3, pixels.shape), world,
                         camera.width, camera.height)
    assert not fit.observable
    assert 'top-down' in fit.reason
    assert fit.camera_matrix is None and fit.homography.shape == (3, 3)


def test_left_handed_road_frame_is_refused():
    camera = looking_camera(700.0, 8.0, 25.0)
    pixels, world = image_points(camera, 6, np.random.default_rng(5))
    with pytest.raises(ValueError, match='left-handed'):
        self_calibrate(pixels, world[:, ::-1], camera.width, camera.height)


# --------------------------------------------------------------------------- files
def self_calibrated_dict(camera: CameraModel, pixels, world) -> dict:
    """Write the file `calibrate road` writes for a self-calibrated camera."""
    fit = self_calibrate(pixels, world, camera.width, camera.height)
    K = fit.camera_matrix
    return {'image_width': camera.width, 'image_height': camera.height,
            'camera_matrix': {'rows': 3, 'cols': 3, 'data': K.ravel().tolist()},
            'extrinsics': {'rotation': {'rows': 3, 'cols': 3,
                                        'data': fit.rotation.ravel().tolist()},
                           'translation': fit.translation.tolist()},
            'ground_points': [{'pixel': p.tolist(), 'world': w.tolist()}
                              for p, w in zip(pixels, world)],
            'self_calibration': {'method': 'ground_points', 'focal_px': float(K[0, 0])}}


def test_self_calibration_block_round_trip_and_auto_mode(tmp_path):
    camera, pixels, world = preset_points('highway')
    d = self_calibrated_dict(camera, pixels, world)
    cal = calibration_from_dict(d)
    assert cal.mode == 'extrinsics' and cal.self_calibration['method'] == 'ground_points'
    d['self_calibration']['method'] = 'auto'
    cal = calibration_from_dict(d)
    assert cal.mode == 'auto'
    out = yaml.safe_load(yaml.safe_dump(cal.to_dict()))
    assert out['self_calibration']['method'] == 'auto' and 'extrinsics' in out
    assert calibration_from_dict(out).mode == 'auto'


@pytest.mark.parametrize('edit, message', [
    (lambda d: d.update(self_calibration=[1, 2]), 'self_calibration: expected a mapping'),
    (lambda d: d['self_calibration'].update(method='guess'), 'self_calibration.method'),
    (lambda d: d.pop('extrinsics'), 'self_calibration: describes a camera'),
])
def test_bad_self_calibration_block_is_refused(edit, message):
    camera, pixels, world = preset_points('demo')
    d = self_calibrated_dict(camera, pixels, world)
    edit(d)
    with pytest.raises(ValueError, match=message):
        calibration_from_dict(d)


def test_road_plane_fallback_replaces_only_a_point_above_the_road():
    values = validate_params({})
    same, warning = road_plane_fallback(values, heights_known=True)
    assert warning is None and same['tracking.measure_point'] == 'centroid_at_height'
    changed, warning = road_plane_fallback(values, heights_known=False)
    assert changed['tracking.measure_point'] == 'centroid' and 'homography' in warning
    assert values['tracking.measure_point'] == 'centroid_at_height'   # not modified
    on_road = validate_params({'tracking.measure_point': 'bottom_centre'})
    assert road_plane_fallback(on_road, heights_known=False)[1] is None


# ----------------------------------------------------------------------------- CLI
def write_points(path: Path, pixels, world) -> None:
    """Write a points CSV (u, v, x, y) at full precision."""
    rows = [','.join(repr(float(c)) for c in (*p, *w)) for p, w in zip(pixels, world)]
    path.write_text('u,v,x,y\n' + '\n'.join(rows) + '\n')


def test_calibrate_road_without_intrinsics_writes_the_camera(tmp_path, capsys):
    camera, pixels, world = preset_points('hd', count=8)
    write_points(tmp_path / 'points.csv', pixels, world)
    rc = calibrate_main(['road', '--points', str(tmp_path / 'points.csv'), '--size',
                         f'{camera.width}x{camera.height}', '-o', str(tmp_path / 'road.yaml')])
    assert rc == 0
    out = capsys.readouterr().out
    truth = camera_geometry(camera.K, camera.R, camera.t)
    assert f'focal length {camera.K[0, 0]:.2f} +- ' in out
    assert f'height {truth.height_m:.3f} +- ' in out and f'pitch {truth.pitch_deg:.2f}' in out
    assert f'horizon at row {truth.horizon_v:.1f}' in out
    cal = load_calibration(tmp_path / 'road.yaml')
    assert cal.mode == 'extrinsics' and cal.camera is not None
    assert cal.self_calibration['method'] == 'ground_points'
    assert len(cal.ground_pixels) == len(pixels)
    np.testing.assert_allclose(cal.camera.K, camera.K, rtol=1e-8, atol=1e-6)
    np.testing.assert_allclose(cal.camera.camera_center, camera.camera_center, atol=1e-5)
    # Heights map as with the true camera.
    u, v = camera.road_to_image(np.array([3.0, -5.0]), np.array([40.0, 60.0]), 1.0)
    x, y = cal.mapping.image_to_road(u, v, height=1.0)
    np.testing.assert_allclose(np.column_stack([x, y]), [[3.0, 40.0], [-5.0, 60.0]],
                               atol=1e-5)


def test_calibrate_road_top_down_keeps_the_homography(tmp_path, capsys):
    camera = looking_camera(700.0, 12.0, 90.0, 0.0)
    rng = np.random.default_rng(8)
    pixels, world = image_points(camera, 8, rng)
    write_points(tmp_path / 'points.csv', pixels + rng.normal(0.0, 0.3, pixels.shape), world)
    rc = calibrate_main(['road', '--points', str(tmp_path / 'points.csv'), '--size',
                         '640x480', '-o', str(tmp_path / 'road.yaml')])
    assert rc == 0
    out = capsys.readouterr().out
    assert 'focal length unobservable' in out and 'plane-only homography' in out
    assert load_calibration(tmp_path / 'road.yaml').mode == 'homography'


def test_calibrate_road_plane_only_option(tmp_path, capsys):
    camera, pixels, world = preset_points('demo', count=6)
    write_points(tmp_path / 'points.csv', pixels, world)
    rc = calibrate_main(['road', '--points', str(tmp_path / 'points.csv'), '--size',
                         '640x480', '--plane-only', '-o', str(tmp_path / 'road.yaml')])
    assert rc == 0
    assert load_calibration(tmp_path / 'road.yaml').mode == 'homography'
    rc = calibrate_main(['road', '--points', str(tmp_path / 'points.csv'), '--size',
                         '640x480', '--noise', '0', '-o', str(tmp_path / 'r.yaml')])
    err = capsys.readouterr().err
    assert rc == 1 and '--noise: must be a positive number' in err


# ------------------------------------------------------------------ estimate, speeds
# One toy car at 18.90 cm/s (Table 1, run 1), 160x120 at 15 fps; its centroid
# is at half the toy's 0.065 m height. The dissertation's scene runs its method
# (config/vspeed_seed.yaml; the motion evidence reads this slow toy of a short
# clip 9 % slow, a finding in docs/accuracy.md).
RUN = 'replica_single_1'
TOY_PARAMS = ('/**:\n  ros__parameters:\n    segmentation: {mode: seed}\n'
              '    tracking: {point_height_m: 0.0325, confirm_whole: false, '
              'confirm_travel: 0.0}\n')


@pytest.fixture(scope='module')
def replica(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp('self_calibration_replica')
    assert simulate_main([RUN, '-o', str(out)]) == 0
    points = yaml.safe_load((out / 'calibration_homography.yaml').read_text())
    write_points(out / 'points.csv', [p['pixel'] for p in points['ground_points']],
                 [p['world'] for p in points['ground_points']])
    assert calibrate_main(['road', '--points', str(out / 'points.csv'), '--size', '160x120',
                           '-o', str(out / 'self.yaml')]) == 0
    (out / 'params.yaml').write_text(TOY_PARAMS)
    return out


def run_estimate(replica: Path, calibration: str, capsys, params=True) -> tuple:
    report = replica / f'report_{calibration}.json'
    args = [str(replica / 'video.avi'), '--calibration', str(replica / calibration),
            '--report', str(report), '--quiet', '--force']
    if params:
        args += ['--params', str(replica / 'params.yaml')]
    capsys.readouterr()
    rc = estimate_main(args)
    err = capsys.readouterr().err
    assert rc == 0, err
    speeds = [v['speed_mps'] for v in json.loads(report.read_text())['vehicles']
              if v['speed_mps'] is not None]
    return speeds, err


def test_self_calibrated_speeds_match_the_full_calibration(replica, capsys):
    assert load_calibration(replica / 'self.yaml').mode == 'extrinsics'
    full, _ = run_estimate(replica, 'calibration_extrinsics.yaml', capsys)
    found, err = run_estimate(replica, 'self.yaml', capsys)
    assert 'WARNING' not in err
    assert len(full) == len(found) == 1
    assert found[0] == pytest.approx(full[0], rel=1e-3)
    assert found[0] == pytest.approx(0.189, rel=0.015)


def test_homography_runs_estimate_with_the_defaults_and_warns(replica, capsys):
    assert load_calibration(replica / 'calibration_homography.yaml').mode == 'homography'
    speeds, err = run_estimate(replica, 'calibration_homography.yaml', capsys, params=False)
    assert 'WARNING' in err and 'centroid on the road plane' in err
    assert 'Traceback' not in err
    assert len(speeds) >= 1
