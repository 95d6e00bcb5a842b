"""Tests of the ``simulate`` command: outputs, calibration round trip, errors."""

import csv
import json
import os
from pathlib import Path
import subprocess
import sys

import cv2
import numpy as np
import pytest
from vspeed_ros.cli.simulate import main
from vspeed_ros.core.camera.calibration import load_calibration
from vspeed_ros.core.render import load_preset
import yaml


def _ground_points(path: Path) -> tuple:
    """
    Read the ground points of a calibration file.

    Parameters
    ----------
    path : pathlib.Path
        Calibration YAML.

    Returns
    -------
    tuple of numpy.ndarray
        ``(pixels (N, 2), world (N, 2))``.

    """
    points = yaml.safe_load(path.read_text())['ground_points']
    return (np.array([p['pixel'] for p in points]), np.array([p['world'] for p in points]))


@pytest.fixture(scope='module')
def replica_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Render 40 frames of the first Table 1 replica run into a directory."""
    out = tmp_path_factory.mktemp('replica')
    assert main(['replica_single_1', '-o', str(out), '--frames', '40']) == 0
    return out


def test_outputs_are_written_and_video_reads_back(replica_run: Path) -> None:
    for name in ('video.avi', 'calibration_extrinsics.yaml', 'calibration_points.yaml',
                 'calibration_homography.yaml', 'truth.json', 'truth.csv', 'scene.yaml'):
        assert (replica_run / name).is_file(), name
    capture = cv2.VideoCapture(str(replica_run / 'video.avi'))
    frames = []
    while True:
        ok, image = capture.read()
        if not ok:
            break
        frames.append(image)
    assert len(frames) == 40
    assert frames[0].shape == (120, 160, 3)
    assert capture.get(cv2.CAP_PROP_FPS) == pytest.approx(15.0)


def test_truth_files_hold_the_table_speed(replica_run: Path) -> None:
    truth = json.loads((replica_run / 'truth.json').read_text())
    header = (truth['width'], truth['height'], truth['fps'], truth['frames'])
    assert header == (160, 120, 15.0, 40)
    vehicle, = truth['vehicles']
    assert vehicle['speed_mps'] == pytest.approx(0.1890)
    assert vehicle['heading_deg'] == 0.0
    frames = vehicle['frames']
    assert [f['frame'] for f in frames] == list(range(vehicle['first_frame'],
                                                      vehicle['last_frame'] + 1))
    # Constant speed: x advances 0.189 m/s / 15 fps per frame.
    steps = np.diff([f['x'] for f in frames])
    np.testing.assert_allclose(steps, 0.1890 / 15.0, atol=1e-12)
    rows = list(csv.DictReader((replica_run / 'truth.csv').open()))
    assert len(rows) == 1 and float(rows[0]['speed_kmh']) == pytest.approx(0.1890 * 3.6)


@pytest.mark.parametrize('variant, mode', [('extrinsics', 'extrinsics'),
                                           ('points', 'pose_from_points'),
                                           ('homography', 'homography')])
def test_calibration_files_round_trip_ground_points(replica_run: Path, variant: str,
                                                    mode: str) -> None:
    calibration = load_calibration(replica_run / f'calibration_{variant}.yaml')
    assert calibration.mode == mode
    pixels, world = _ground_points(replica_run / 'calibration_points.yaml')
    assert len(world) >= 4
    x, y = calibration.mapping.image_to_road(pixels[:, 0], pixels[:, 1])
    assert np.max(np.hypot(x - world[:, 0], y - world[:, 1])) < 1e-6


def test_distorted_scene_calibrations_round_trip(tmp_path: Path) -> None:
    assert main(['urban', '-o', str(tmp_path), '--frames', '2']) == 0
    pixels, world = _ground_points(tmp_path / 'calibration_points.yaml')
    for variant in ('extrinsics', 'points'):
        calibration = load_calibration(tmp_path / f'calibration_{variant}.yaml')
        x, y = calibration.mapping.image_to_road(pixels[:, 0], pixels[:, 1])
        assert np.max(np.hypot(x - world[:, 0], y - world[:, 1])) < 1e-6, variant
    calibration = load_calibration(tmp_path / 'calibration_extrinsics.yaml')
    np.testing.assert_allclose(calibration.camera.dist, [-0.28, 0.08, 0.0, 0.0, 0.0])
    truth = json.loads((tmp_path / 'truth.json').read_text())
    assert {v['id'] for v in truth['vehicles']} <= {v.id for v in load_preset('urban').vehicles}


def test_seed_and_scene_file_options(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(['demo', '--dump-scene']) == 0
    scene_file = tmp_path / 'mine.yaml'
    scene_file.write_text(capsys.readouterr().out)
    out = tmp_path / 'out'
    assert main([str(scene_file), '-o', str(out), '--frames', '3', '--seed', '9',
                 '--codec', 'MJPG']) == 0
    rendered = yaml.safe_load((out / 'scene.yaml').read_text())
    assert (rendered['frames'], rendered['seed']) == (3, 9)
    assert cv2.VideoCapture(str(out / 'video.avi')).get(cv2.CAP_PROP_FRAME_COUNT) == 3


def test_bad_input_gives_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(['no_such_preset', '-o', str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert 'no_such_preset' in err and 'Traceback' not in err
    bad = tmp_path / 'bad.yaml'
    bad.write_text('width: -5\n')
    assert main([str(bad), '-o', str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith('simulate: error:') and 'bad.yaml' in err and 'width' in err
    assert len(err.splitlines()) == 1


def test_installed_command_reports_bad_scene_without_traceback(tmp_path: Path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('vehicles: [{id: 1}]\n')
    result = subprocess.run([sys.executable, '-m', 'vspeed_ros.cli.simulate', str(bad), '-o',
                             str(tmp_path / 'out')], capture_output=True, text=True,
                            env=dict(os.environ), timeout=120)
    assert result.returncode == 2
    assert 'Traceback' not in result.stderr
    assert 'bad.yaml' in result.stderr and "missing required key 'speed_mps'" in result.stderr
