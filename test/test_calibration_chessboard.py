"""Intrinsics from the 13 real chessboard photographs (known answer from OpenCV's sample)."""

import cv2
import numpy as np
import pytest
from vspeed_ros.core.camera.chessboard import calibrate_chessboard, parse_board


def test_chessboard_photos_give_the_known_intrinsics(shared_data, tmp_path):
    photos = sorted((shared_data / 'chessboard').glob('left*.jpg'))
    assert len(photos) == 13
    # One image without a board, one of another size: both rejected with a reason.
    blank = tmp_path / 'blank.png'
    cv2.imwrite(str(blank), np.full((480, 640), 128, np.uint8))
    cv2.imwrite(str(tmp_path / 'small.png'), np.full((240, 320), 128, np.uint8))
    lines = []
    result = calibrate_chessboard(photos + [blank, tmp_path / 'small.png'], (9, 6), 0.025,
                                  progress=lines.append)
    assert result.rms_px < 0.5
    K = result.camera_matrix
    assert abs(K[0, 0] - 536.0) < 0.01 * 536.0
    assert abs(K[1, 1] - 536.0) < 0.01 * 536.0
    assert np.hypot(K[0, 2] - 342.0, K[1, 2] - 236.0) < 5.0
    assert (result.width, result.height) == (640, 480)
    assert len(result.dist_coeffs) == 5 and result.distortion_model == 'plumb_bob'
    assert len(result.per_image_px) == 13
    assert 'no 9x6 chessboard found' in result.rejected['blank.png']
    assert 'small.png' in result.rejected
    assert len(lines) == 15


def test_square_size_does_not_change_intrinsics(shared_data):
    photos = sorted((shared_data / 'chessboard').glob('left0[1-6].jpg'))
    a = calibrate_chessboard(photos, (9, 6), 0.025)
    b = calibrate_chessboard(photos, (9, 6), 1.0)
    np.testing.assert_allclose(a.camera_matrix, b.camera_matrix, rtol=1e-6)


def test_board_and_square_are_validated(tmp_path):
    assert parse_board('9x6') == (9, 6)
    with pytest.raises(ValueError, match='board'):
        parse_board('nine by six')
    with pytest.raises(ValueError, match='square'):
        calibrate_chessboard([], (9, 6), 0.0)
    with pytest.raises(ValueError, match='images'):
        calibrate_chessboard([tmp_path / 'none.jpg'], (9, 6), 0.025)
