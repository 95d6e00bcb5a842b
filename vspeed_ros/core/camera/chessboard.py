"""
Intrinsic calibration from chessboard photographs (OpenCV).

Each image is searched for the board's inner corners
(``cv2.findChessboardCorners``), the corners are refined to sub-pixel
accuracy (``cv2.cornerSubPix``) and ``cv2.calibrateCameraExtended`` fits the
intrinsics ``K`` and the distortion by minimising the reprojection error
over all views (Zhang's method).
"""

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import cv2
import numpy as np

_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)


@dataclass
class ChessboardCalibration:
    """
    Result of a chessboard calibration.

    Attributes
    ----------
    camera_matrix : numpy.ndarray
        ``(3, 3)`` intrinsic matrix ``K``.
    dist_coeffs : numpy.ndarray
        Distortion coefficients (5 for plumb_bob, 8 for rational_polynomial).
    distortion_model : str
        ``'plumb_bob'`` or ``'rational_polynomial'``.
    width, height : int
        Image size in pixels.
    rms_px : float
        RMS reprojection error over all corners of all used images.
    per_image_px : dict
        RMS reprojection error of each used image, by file name.
    rejected : dict
        Reason each unused image was rejected, by file name.

    """

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    distortion_model: str
    width: int
    height: int
    rms_px: float
    per_image_px: dict = field(default_factory=dict)
    rejected: dict = field(default_factory=dict)


def parse_board(text: str) -> tuple:
    """
    Parse a board size such as ``'9x6'`` (inner corners per row x per column).

    Parameters
    ----------
    text : str
        ``COLSxROWS``.

    Returns
    -------
    tuple of int
        ``(cols, rows)``.

    Raises
    ------
    ValueError
        If the text is not two integers >= 2 separated by ``x``.

    """
    parts = text.lower().split('x')
    try:
        cols, rows = (int(p) for p in parts)
    except ValueError as err:
        raise ValueError(f'board: expected COLSxROWS inner corners such as 9x6, '
                         f'got {text!r}') from err
    if cols < 2 or rows < 2:
        raise ValueError(f'board: at least 2x2 inner corners are needed, got {text!r}')
    return cols, rows


def find_corners(gray: np.ndarray, board: tuple) -> np.ndarray | None:
    """
    Find and refine the inner corners of a chessboard.

    Parameters
    ----------
    gray : numpy.ndarray
        ``(H, W)`` uint8 image.
    board : tuple of int
        ``(cols, rows)`` inner corners.

    Returns
    -------
    numpy.ndarray or None
        ``(cols * rows, 1, 2)`` float32 corners, or None if not found.

    """
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH + cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(gray, board, flags=flags)
    if not found:
        return None
    return cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), _SUBPIX_CRITERIA)


def calibrate_chessboard(paths: Sequence[str | Path], board: tuple, square: float,
                         *, rational: bool = False,
                         progress: Callable[[str], None] | None = None
                         ) -> ChessboardCalibration:
    """
    Calibrate the intrinsics of a camera from chessboard photographs.

    Parameters
    ----------
    paths : sequence of str or pathlib.Path
        Image files (all of one size).
    board : tuple of int
        ``(cols, rows)`` inner corners.
    square : float
        Side of a square in metres (scales the board; the intrinsics do not
        depend on it).
    rational : bool
        Fit the 8-coefficient ``rational_polynomial`` model instead of
        ``plumb_bob``.
    progress : callable, optional
        Called with a line of text per image.

    Returns
    -------
    ChessboardCalibration
        Intrinsics, RMS and per-image errors, rejected images and why.

    Raises
    ------
    ValueError
        If ``square`` is not positive, or fewer than 3 images show the board.

    """
    if not np.isfinite(square) or square <= 0.0:
        raise ValueError(f'square: must be a positive size in metres, got {square}')
    cols, rows = board
    # Board corners on the plane Z = 0 of the board, row-major like OpenCV's.
    grid = np.zeros((cols * rows, 3), np.float32)
    grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    object_points, image_points, used = [], [], []
    rejected = {}
    size = None
    for path in sorted(str(p) for p in paths):
        name = Path(path).name
        gray = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if gray is None:
            rejected[name] = 'not a readable image'
        elif size is not None and gray.shape[::-1] != size:
            rejected[name] = (f'size {gray.shape[1]}x{gray.shape[0]} differs from '
                              f'{size[0]}x{size[1]}')
        else:
            corners = find_corners(gray, (cols, rows))
            if corners is None:
                rejected[name] = f'no {cols}x{rows} chessboard found'
            else:
                size = gray.shape[::-1]
                object_points.append(grid)
                image_points.append(corners)
                used.append(name)
        if progress is not None:
            progress(f'{name}: {rejected.get(name, "corners found")}')
    if len(used) < 3:
        # Name the first files refused, so a one-line error points at them.
        shown = '; '.join(f'{n}: {r}' for n, r in list(rejected.items())[:3])
        more = f' and {len(rejected) - 3} more' if len(rejected) > 3 else ''
        why = f' (rejected {shown}{more})' if rejected else ''
        raise ValueError(f'images: the chessboard was found in {len(used)} image(s){why}; at '
                         f'least 3 views are needed')
    flags = cv2.CALIB_RATIONAL_MODEL if rational else 0
    rms, K, dist, _, _, _, _, per_view = cv2.calibrateCameraExtended(
        object_points, image_points, size, None, None, flags=flags)
    n_dist = 8 if rational else 5
    return ChessboardCalibration(
        camera_matrix=K, dist_coeffs=dist.ravel()[:n_dist],
        distortion_model='rational_polynomial' if rational else 'plumb_bob',
        width=int(size[0]), height=int(size[1]), rms_px=float(rms),
        per_image_px={n: float(e) for n, e in zip(used, per_view.ravel())},
        rejected=rejected)
