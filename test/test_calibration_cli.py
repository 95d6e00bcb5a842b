"""The `calibrate` command: intrinsics, road and check sub-commands, run in-process."""

import cv2
import numpy as np
import pytest
from vspeed_ros.cli.calibrate import main
from vspeed_ros.core.camera.calibration import (Intrinsics, load_calibration, load_intrinsics,
                                                save_intrinsics)
from vspeed_ros.core.camera.camera import CameraModel

WIDTH, HEIGHT = 640, 480
K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
DIST = np.array([-0.1, 0.02, 0.0, 0.0, 0.0])
WORLD = np.array([[-3.0, 10.0], [3.0, 10.0], [-3.0, 30.0], [3.0, 30.0], [0.0, 20.0],
                  [-1.5, 15.0]])


def _camera(dist=DIST) -> CameraModel:
    return CameraModel.looking_at([0.0, 0.0, 7.0], [0.0, 22.0, 0.0], K, WIDTH, HEIGHT,
                                  dist_coeffs=dist)


def _points_csv(path, camera) -> None:
    pixels = camera.project(np.column_stack([WORLD, np.zeros(len(WORLD))]))
    rows = ['u,v,x,y'] + [f'{p[0]:.17g},{p[1]:.17g},{w[0]:.17g},{w[1]:.17g}'
                          for p, w in zip(pixels, WORLD)]
    path.write_text('\n'.join(rows) + '\n')


def test_intrinsics_command(shared_data, tmp_path, capsys):
    out = tmp_path / 'camera.yaml'
    rc = main(['intrinsics', '--images', str(shared_data / 'chessboard' / '*.jpg'),
               '--board', '9x6', '--square', '0.025', '-o', str(out)])
    assert rc == 0
    intrinsics = load_intrinsics(out)
    assert abs(intrinsics.camera_matrix[0, 0] - 536.0) < 5.4
    stdout = capsys.readouterr().out
    assert 'RMS reprojection error' in stdout and 'left01.jpg' in stdout


def test_road_command_solves_the_pose(tmp_path, capsys):
    camera = _camera()
    save_intrinsics(Intrinsics(K, DIST, 'plumb_bob', WIDTH, HEIGHT, 'cam'),
                    tmp_path / 'camera.yaml')
    _points_csv(tmp_path / 'points.csv', camera)
    a, b = camera.road_to_image(np.array([0.0, 0.0]), np.array([12.0, 24.0]))
    rc = main(['road', '--intrinsics', str(tmp_path / 'camera.yaml'),
               '--points', str(tmp_path / 'points.csv'),
               '--reference', f'{a[0]:.17g},{b[0]:.17g},{a[1]:.17g},{b[1]:.17g},12.0',
               '-o', str(tmp_path / 'road.yaml')])
    assert rc == 0
    cal = load_calibration(tmp_path / 'road.yaml')
    assert cal.mode == 'pose_from_points'
    assert cal.scale == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(cal.camera.camera_center, [0.0, 0.0, 7.0], atol=1e-6)
    stdout = capsys.readouterr().out
    assert stdout.count('point ') == len(WORLD) and 'ctod = 1.000000' in stdout


def test_road_command_homography_and_check(tmp_path, capsys):
    camera = _camera(dist=None)
    _points_csv(tmp_path / 'points.csv', camera)
    rc = main(['road', '--points', str(tmp_path / 'points.csv'), '--size', '640x480',
               '--plane-only', '-o', str(tmp_path / 'road.yaml')])
    assert rc == 0
    assert load_calibration(tmp_path / 'road.yaml').mode == 'homography'
    frame = tmp_path / 'frame.png'
    cv2.imwrite(str(frame), np.zeros((HEIGHT, WIDTH, 3), np.uint8))
    rc = main(['check', str(tmp_path / 'road.yaml'), '--image', str(frame),
               '-o', str(tmp_path / 'check.png')])
    assert rc == 0
    check = cv2.imread(str(tmp_path / 'check.png'))
    # Road point (0, 25) lies on two labelled lines (x = 0 m and y = 25 m):
    # drawn in the major-line yellow; the 0.5 m point between lines is not.
    u, v = camera.road_to_image(0.0, 25.0)
    assert check[int(round(float(v))), int(round(float(u)))].tolist() == [0, 255, 255]
    u, v = camera.road_to_image(0.5, 12.5)
    assert check[int(round(float(v))), int(round(float(u)))].tolist() == [0, 0, 0]


@pytest.mark.parametrize('args, message', [
    (['road', '--points', '{tmp}/points.csv', '-o', '{tmp}/r.yaml'], '--size'),
    (['road', '--points', '{tmp}/bad.csv', '--size', '640x480', '-o', '{tmp}/r.yaml'],
     'bad.csv: line 3'),
    (['road', '--points', '{tmp}/missing.csv', '--size', '640x480', '-o', '{tmp}/r.yaml'],
     'missing.csv: cannot read'),
    (['road', '--points', '{tmp}/few.csv', '--size', '640x480', '-o', '{tmp}/r.yaml'],
     'few.csv: ground_points: at least 4'),
    (['check', '{tmp}/road.yaml', '--image', '{tmp}/small.png', '-o', '{tmp}/c.png'],
     'small.png: image_width'),
])
def test_bad_input_gives_one_line_error(tmp_path, capsys, args, message):
    camera = _camera(dist=None)
    _points_csv(tmp_path / 'points.csv', camera)
    lines = (tmp_path / 'points.csv').read_text().splitlines()
    (tmp_path / 'bad.csv').write_text('\n'.join(lines[:2] + ['1,2,x,4']) + '\n')
    (tmp_path / 'few.csv').write_text('\n'.join(lines[:4]) + '\n')
    cv2.imwrite(str(tmp_path / 'small.png'), np.zeros((240, 320, 3), np.uint8))
    assert main(['road', '--points', str(tmp_path / 'points.csv'), '--size', '640x480',
                 '-o', str(tmp_path / 'road.yaml')]) == 0
    capsys.readouterr()
    rc = main([a.format(tmp=tmp_path) for a in args])
    err = capsys.readouterr().err
    assert rc == 1
    assert err.startswith('calibrate: error: ') and message in err
    assert len(err.strip().splitlines()) == 1 and 'Traceback' not in err


def test_help_lists_the_subcommands(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(['--help'])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert 'intrinsics' in out and 'road' in out and 'check' in out
