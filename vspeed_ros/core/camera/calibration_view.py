"""
What a calibration shows a person checking it: grid, horizon, pose, point errors.

``calibrate page`` redraws these after every click. They are computed from a
:class:`~vspeed_ros.core.camera.calibration.Calibration` (solved by
:func:`~vspeed_ros.core.camera.calibration.solve_ground_calibration`, the code of
``calibrate road``):

* the road grid, as runs of pixels (:func:`vspeed_ros.core.camera.road_grid.road_grid_lines`);
* the horizon, the image of the road plane's line at infinity: in undistorted
  pixels the line ``l = (H^-1)_3`` (third row of the inverse of the road-to-image
  homography ``H = K [r1 r2 t]``, or of the fitted ``H``), bent by the lens
  distortion;
* the camera height ``ctod C_z`` and pitch (the optical axis, third row of
  ``R``, below the horizontal);
* each ground point's reprojection error in the fit and when it is left out of
  the fit (leave-one-out): a point that disagrees with the others is predicted
  badly by them.
"""

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from vspeed_ros.core.camera.calibration import Calibration, solve_ground_calibration
from vspeed_ros.core.camera.road_grid import road_grid_lines, visible_runs

#: Road points projected along each grid line: a quarter of ``calibrate
#: check``'s, enough for lines bent by lens distortion and four times faster.
GRID_SAMPLES = 100
#: Most points for which the leave-one-out errors are computed (one fit each,
#: for each point set aside).
LEAVE_ONE_OUT_MAX = 30
#: Most points set aside as disagreeing.
MAX_DISAGREEING = 5
# Horizon samples along the line, and how far (in image diagonals) from the
# image centre they reach.
_HORIZON_SAMPLES = 401
_HORIZON_REACH = 1.5


@dataclass(frozen=True)
class PointCheck:
    """
    How well each ground point agrees with a calibration.

    Attributes
    ----------
    reprojected : numpy.ndarray
        ``(N, 2)`` pixels of the road points through the fitted mapping.
    errors_px : numpy.ndarray
        ``(N,)`` distance between clicked and reprojected pixel.
    left_out_px : numpy.ndarray
        ``(N,)`` the same with the point left out of the fit (NaN where that
        fit is impossible or not computed).
    disagrees : numpy.ndarray
        ``(N,)`` bool: the point is predicted by the others worse than the
        tolerance and three times the median (see :func:`check_points`).

    """

    reprojected: np.ndarray
    errors_px: np.ndarray
    left_out_px: np.ndarray
    disagrees: np.ndarray


def base_mapping(cal: Calibration) -> Any:
    """
    Return the mapping of the ground points' own coordinates (before ``ctod``).

    Parameters
    ----------
    cal : Calibration
        The calibration.

    Returns
    -------
    object
        The camera or homography mapping without the reference scale.

    """
    return getattr(cal.mapping, 'mapping', cal.mapping)


def camera_pose(cal: Calibration) -> dict | None:
    """
    Return the camera height, pitch and position when the calibration has a pose.

    Parameters
    ----------
    cal : Calibration
        The calibration.

    Returns
    -------
    dict or None
        ``height_m`` (``ctod C_z``, metres above the road), ``pitch_deg`` (of
        the optical axis below the horizontal) and ``center_m`` (``ctod C``);
        None for a homography.

    """
    if cal.camera is None:
        return None
    center = cal.scale * np.asarray(cal.camera.camera_center, dtype=np.float64)
    # Optical axis in the road frame: R^T [0, 0, 1], the third row of R.
    pitch = float(np.degrees(np.arcsin(np.clip(-cal.camera.R[2, 2], -1.0, 1.0))))
    return {'height_m': float(center[2]), 'pitch_deg': pitch,
            'center_m': [float(c) for c in center]}


def _road_homography(cal: Calibration) -> np.ndarray:
    """
    Return the road-to-undistorted-image homography of a calibration.

    Parameters
    ----------
    cal : Calibration
        The calibration.

    Returns
    -------
    numpy.ndarray
        ``(3, 3)`` ``H``: ``K [r1 r2 t]`` with a pose, the fitted one without.

    """
    if cal.camera is not None:
        return cal.camera.ground_homography()
    return np.asarray(cal.homography, dtype=np.float64)


def horizon_runs(cal: Calibration) -> list[np.ndarray]:
    """
    Return the horizon of the road plane as pixel runs over and near the image.

    Parameters
    ----------
    cal : Calibration
        The calibration.

    Returns
    -------
    list of numpy.ndarray
        ``(K, 2)`` pixel runs (empty when the horizon is far outside the
        image or degenerate).

    """
    H = _road_homography(cal)
    try:
        a, b, c = np.linalg.inv(H)[2]
    except np.linalg.LinAlgError:
        return []
    norm = float(np.hypot(a, b))
    if not norm > 0.0 or not np.isfinite(norm):
        return []
    width, height = cal.width, cal.height
    # Undistorted line a u + b v + c = 0: its point nearest the image centre,
    # then samples along its direction (-b, a).
    center = np.array([0.5 * (width - 1), 0.5 * (height - 1)])
    offset = (a * center[0] + b * center[1] + c) / norm
    foot = center - offset * np.array([a, b]) / norm
    reach = _HORIZON_REACH * float(np.hypot(width, height))
    s = np.linspace(-reach, reach, _HORIZON_SAMPLES)
    pts = foot[None, :] + s[:, None] * np.array([-b, a])[None, :] / norm
    if cal.camera is not None and np.any(cal.camera.dist):
        camera = cal.camera
        normalized = np.column_stack([pts, np.ones(len(pts))]) @ np.linalg.inv(camera.K).T
        distorted, _ = cv2.projectPoints(normalized, np.zeros(3), np.zeros(3), camera.K,
                                         camera.dist)
        distorted = distorted.reshape(-1, 2)
        # Far off axis the distortion polynomial folds back: keep the samples
        # that undistort to where they came from.
        xn, yn = camera.undistort_normalized(distorted[:, 0], distorted[:, 1])
        back = np.hypot(xn - normalized[:, 0], yn - normalized[:, 1])
        with np.errstate(invalid='ignore'):
            bad = ~(back < 1e-4 * (1.0 + np.hypot(normalized[:, 0], normalized[:, 1])))
        pts = np.where(bad[:, None], np.nan, distorted)
    return visible_runs(pts[:, 0], pts[:, 1], width, height)


def grid_runs(cal: Calibration, spacing: float = 1.0, label_every: int = 5,
              samples: int = GRID_SAMPLES) -> list[dict]:
    """
    Return the road grid of a calibration as pixel runs.

    Parameters
    ----------
    cal : Calibration
        The calibration.
    spacing : float
        Grid spacing in (corrected) metres.
    label_every : int
        Every ``label_every``-th line is major.
    samples : int
        Road points projected along each line.

    Returns
    -------
    list of dict
        ``{'major': bool, 'label': str, 'runs': [(K, 2) arrays]}`` for each
        line with something to draw.

    Raises
    ------
    ValueError
        If ``spacing`` is not positive.

    """
    lines = []
    for line in road_grid_lines(cal.mapping, cal.width, cal.height, spacing=spacing,
                                label_every=label_every, samples=samples):
        runs = visible_runs(line.u, line.v, cal.width, cal.height)
        if runs:
            lines.append({'major': line.major, 'label': line.label, 'runs': runs})
    return lines


def _fit(cal: Calibration, pixels: np.ndarray, world: np.ndarray) -> Calibration | None:
    """
    Solve a calibration of the same kind from a subset of the points.

    Parameters
    ----------
    cal : Calibration
        The calibration whose intrinsics and image size are used.
    pixels, world : numpy.ndarray
        ``(M, 2)`` points.

    Returns
    -------
    Calibration or None
        The fit, or None when these points do not fix the road.

    """
    try:
        # A homography stays one; a camera keeps its (given or solved) intrinsics.
        return solve_ground_calibration(pixels, world, intrinsics=cal.intrinsics,
                                        size=(cal.width, cal.height), self_calibrate=False)
    except ValueError:
        return None  # too few, collinear, or no pose in front of the camera


def _distances(fit: Calibration, pixels: np.ndarray, world: np.ndarray) -> np.ndarray:
    """
    Pixel distance between observed pixels and the fit's projection of their road points.

    Parameters
    ----------
    fit : Calibration
        A fit without reference scale.
    pixels, world : numpy.ndarray
        ``(M, 2)`` points.

    Returns
    -------
    numpy.ndarray
        ``(M,)`` distances (NaN behind the camera).

    """
    u, v = fit.mapping.road_to_image(world[:, 0], world[:, 1])
    return np.hypot(u - pixels[:, 0], v - pixels[:, 1])


def _left_out(cal: Calibration, pixels: np.ndarray, world: np.ndarray,
              active: list) -> np.ndarray:
    """
    Leave-one-out error of each active point, predicted by the other active points.

    Parameters
    ----------
    cal : Calibration
        Gives the intrinsics and image size.
    pixels, world : numpy.ndarray
        ``(N, 2)`` all points.
    active : list of int
        Indices taking part.

    Returns
    -------
    numpy.ndarray
        ``(len(active),)`` errors (NaN where the others do not fix the road).

    """
    errors = np.full(len(active), np.nan)
    for k, i in enumerate(active):
        others = [j for j in active if j != i]
        fit = _fit(cal, pixels[others], world[others])
        if fit is not None:
            errors[k] = _distances(fit, pixels[i:i + 1], world[i:i + 1])[0]
    return errors


def check_points(cal: Calibration, tolerance_px: float = 2.0,
                 leave_one_out_max: int = LEAVE_ONE_OUT_MAX) -> PointCheck:
    """
    Measure each ground point against the calibration and against the others.

    The left-out error of point ``i`` is the distance between its pixel and
    the projection of its road point by the calibration solved, with the same
    code, from the other points. The point with the largest left-out error
    disagrees when that error is above both ``tolerance_px`` and three times
    the median left-out error; it is then set aside and the test repeated on
    the rest (at most :data:`MAX_DISAGREEING` times), so one bad click does not
    also condemn the neighbours it pulls. A point set aside is finally measured
    against the fit of all the points that agree.

    Parameters
    ----------
    cal : Calibration
        A calibration solved from ground points.
    tolerance_px : float
        Left-out error, in pixels, under which a point always agrees.
    leave_one_out_max : int
        Above this many points only the in-fit errors are computed and
        tested the same way, without setting points aside.

    Returns
    -------
    PointCheck
        Reprojections, errors and disagreement flags.

    Raises
    ------
    ValueError
        If the calibration has no ground points.

    """
    if cal.ground_pixels is None or cal.ground_world is None:
        raise ValueError('ground_points: the calibration has none to check')
    pixels, world = cal.ground_pixels, cal.ground_world
    u, v = base_mapping(cal).road_to_image(world[:, 0], world[:, 1])
    reprojected = np.column_stack([u, v])
    errors = np.hypot(u - pixels[:, 0], v - pixels[:, 1])
    n = len(pixels)
    left_out = np.full(n, np.nan)
    disagrees = np.zeros(n, dtype=bool)
    if n > leave_one_out_max:
        with np.errstate(invalid='ignore'):
            disagrees = (errors > tolerance_px) & (errors > 3.0 * np.nanmedian(errors))
        return PointCheck(reprojected, errors, left_out, disagrees)
    active = list(range(n))
    while True:
        measure = _left_out(cal, pixels, world, active)
        left_out[active] = measure
        finite = np.isfinite(measure)
        if not np.any(finite) or int(np.sum(disagrees)) >= MAX_DISAGREEING:
            break
        k = int(np.nanargmax(measure))
        if not (measure[k] > tolerance_px and measure[k] > 3.0 * np.median(measure[finite])):
            break
        disagrees[active[k]] = True
        active.pop(k)
    flagged = np.flatnonzero(disagrees)
    if flagged.size:
        fit = _fit(cal, pixels[active], world[active])
        if fit is not None:
            left_out[flagged] = _distances(fit, pixels[flagged], world[flagged])
    return PointCheck(reprojected, errors, left_out, disagrees)
