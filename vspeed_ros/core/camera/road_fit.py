"""
Locate the road plane from ground points: a camera pose or a plane homography.

Ground points are pixel <-> road-plane pairs ``(u, v) <-> (x, y, 0)`` measured
on site (lane markings, kerb corners). With the intrinsics known the camera
pose is solved (``cv2.solvePnPGeneric`` with the planar IPPE solver, then a
Levenberg-Marquardt refinement); without them a plane homography
``[u, v, 1] ~ H [x, y, 1]`` is fitted (``cv2.findHomography``, refined
with SciPy).
"""

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from scipy.optimize import least_squares

# A point set whose second singular value (after centring) is below this
# fraction of the first is treated as collinear.
_COLLINEAR_RATIO = 1e-6
_LM_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-15)


@dataclass(frozen=True)
class PoseFit:
    """
    Camera pose solved from ground points.

    Attributes
    ----------
    rotation : numpy.ndarray
        ``(3, 3)`` rotation, road frame to optical frame.
    translation : numpy.ndarray
        ``(3,)`` translation in metres (``x_cam = R x_road + t``).
    errors_px : numpy.ndarray
        ``(N,)`` reprojection error of each ground point in pixels.
    rms_px : float
        Root-mean-square of ``errors_px``.

    """

    rotation: np.ndarray
    translation: np.ndarray
    errors_px: np.ndarray
    rms_px: float


@dataclass(frozen=True)
class HomographyFit:
    """
    Plane homography fitted to ground points.

    Attributes
    ----------
    homography : numpy.ndarray
        ``(3, 3)`` road-to-image matrix, sign chosen so ``w > 0`` at the points.
    errors_px : numpy.ndarray
        ``(N,)`` reprojection error of each ground point in pixels.
    rms_px : float
        Root-mean-square of ``errors_px``.

    """

    homography: np.ndarray
    errors_px: np.ndarray
    rms_px: float


def check_ground_points(pixels: Any, world: Any, name: str = 'ground_points') -> tuple:
    """
    Validate ground point pairs: at least 4, finite, distinct, not collinear.

    Parameters
    ----------
    pixels : array_like
        ``(N, 2)`` image points ``(u, v)``.
    world : array_like
        ``(N, 2)`` road points ``(x, y)`` in metres.
    name : str
        Field name used in error messages.

    Returns
    -------
    tuple of numpy.ndarray
        ``(pixels, world)`` as ``(N, 2)`` float64 arrays.

    Raises
    ------
    ValueError
        On a shape mismatch, fewer than 4 points, NaN/inf values, repeated
        points or points (image or road) on one line.

    """
    px = np.asarray(pixels, dtype=np.float64)
    wd = np.asarray(world, dtype=np.float64)
    if px.ndim != 2 or px.shape[1] != 2 or wd.ndim != 2 or wd.shape[1] != 2:
        raise ValueError(f'{name}: expected (N, 2) pixels and (N, 2) road points, got '
                         f'{px.shape} and {wd.shape}')
    if px.shape[0] != wd.shape[0]:
        raise ValueError(f'{name}: {px.shape[0]} pixels but {wd.shape[0]} road points')
    if px.shape[0] < 4:
        raise ValueError(f'{name}: at least 4 points are needed to locate the road plane, '
                         f'got {px.shape[0]}')
    if not (np.all(np.isfinite(px)) and np.all(np.isfinite(wd))):
        raise ValueError(f'{name}: contains NaN or infinite values')
    for label, pts, unit in (('pixel', px, 'px'), ('world', wd, 'm')):
        dist = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
        i, j = np.triu_indices(len(pts), k=1)
        if np.any(dist[i, j] < 1e-9):
            k = int(np.argmax(dist[i, j] < 1e-9))
            raise ValueError(f'{name}: points {i[k]} and {j[k]} have the same {label} '
                             f'coordinates ({pts[i[k]].tolist()} {unit})')
        # Collinear: the centred points have rank 1 (second singular value ~ 0).
        sv = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
        if sv[1] <= _COLLINEAR_RATIO * sv[0]:
            raise ValueError(f'{name}: the {label} points are collinear; they must span '
                             f'an area of the road, not a line')
    return px, wd


def _pose_errors(world3: np.ndarray, pixels: np.ndarray, rvec: np.ndarray,
                 tvec: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """
    Reprojection error of each point under a pose.

    Parameters
    ----------
    world3 : numpy.ndarray
        ``(N, 3)`` road points.
    pixels : numpy.ndarray
        ``(N, 2)`` observed pixels.
    rvec, tvec : numpy.ndarray
        Rodrigues rotation vector and translation.
    K, dist : numpy.ndarray
        Intrinsics and distortion.

    Returns
    -------
    numpy.ndarray
        ``(N,)`` errors in pixels.

    """
    projected, _ = cv2.projectPoints(world3, rvec, tvec, K, dist)
    return np.linalg.norm(projected.reshape(-1, 2) - pixels, axis=1)


def solve_pose(pixels: Any, world: Any, camera_matrix: Any, dist_coeffs: Any,
               name: str = 'ground_points') -> PoseFit:
    """
    Solve the camera pose from ground points with known intrinsics.

    ``cv2.solvePnPGeneric(..., SOLVEPNP_IPPE)`` gives the (up to two) planar
    pose solutions; each is refined with ``cv2.solvePnPRefineLM`` (minimising
    the reprojection error), and the one with the smallest error that puts the
    camera above the road (``C_z > 0``) and every point in front of it wins.

    Parameters
    ----------
    pixels : array_like
        ``(N, 2)`` observed (distorted) pixels, ``N >= 4``.
    world : array_like
        ``(N, 2)`` road points in metres (z = 0).
    camera_matrix : array_like
        ``(3, 3)`` intrinsics.
    dist_coeffs : array_like
        Distortion coefficients (5 or 8, OpenCV order).
    name : str
        Field name used in error messages.

    Returns
    -------
    PoseFit
        Rotation, translation and per-point reprojection errors.

    Raises
    ------
    ValueError
        On invalid points (see :func:`check_ground_points`), or when no
        solution has the camera above the road with the points in front.

    """
    px, wd = check_ground_points(pixels, world, name)
    K = np.asarray(camera_matrix, dtype=np.float64).reshape(3, 3)
    dist = np.asarray(dist_coeffs, dtype=np.float64).ravel()
    world3 = np.column_stack([wd, np.zeros(len(wd))])
    try:
        _, rvecs, tvecs, _ = cv2.solvePnPGeneric(world3, px, K, dist,
                                                 flags=cv2.SOLVEPNP_IPPE)
    except cv2.error as err:
        raise ValueError(f'{name}: the pose could not be solved ({err.msg.strip()})') from err
    best = None
    below = False
    for rvec, tvec in zip(rvecs, tvecs):
        rvec, tvec = cv2.solvePnPRefineLM(world3, px, K, dist, rvec.copy(), tvec.copy(),
                                          criteria=_LM_CRITERIA)
        R = cv2.Rodrigues(rvec)[0]
        t = tvec.ravel()
        center = -R.T @ t
        depth = world3 @ R[2] + t[2]
        if center[2] <= 0.0:
            below = True
            continue
        if np.any(depth <= 0.0):
            continue
        errors = _pose_errors(world3, px, rvec, tvec, K, dist)
        rms = float(np.sqrt(np.mean(errors ** 2)))
        if best is None or rms < best.rms_px:
            best = PoseFit(R, t, errors, rms)
    if best is None:
        if below:
            raise ValueError(f'{name}: the solved camera is below the road plane; the '
                             f'world (x, y) axes are probably left-handed as seen from '
                             f'above (swap x and y, or negate one of them)')
        raise ValueError(f'{name}: no pose puts the road points in front of the camera')
    return best


def _project_homography(h: np.ndarray, world: np.ndarray) -> np.ndarray:
    """
    Apply ``w [u, v, 1] = H [x, y, 1]`` to road points.

    Parameters
    ----------
    h : numpy.ndarray
        The 9 entries of ``H``, row-major.
    world : numpy.ndarray
        ``(N, 2)`` road points.

    Returns
    -------
    numpy.ndarray
        ``(N, 2)`` pixels.

    """
    q = np.column_stack([world, np.ones(len(world))]) @ h.reshape(3, 3).T
    return q[:, :2] / q[:, 2:]


def _refine_homography(H: np.ndarray, world: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """
    Minimise the pixel reprojection error of a homography (SciPy least squares).

    OpenCV's own refinement stops near 1e-5 px; this one iterates to machine
    precision, so exact ground points give an exact plane.

    Parameters
    ----------
    H : numpy.ndarray
        Initial ``(3, 3)`` homography.
    world, pixels : numpy.ndarray
        ``(N, 2)`` road points and their pixels.

    Returns
    -------
    numpy.ndarray
        Refined ``(3, 3)`` homography (unit Frobenius norm).

    """
    def residuals(h: np.ndarray) -> np.ndarray:
        return (_project_homography(h, world) - pixels).ravel()

    result = least_squares(residuals, H.ravel(), method='trf', xtol=1e-15, ftol=1e-15,
                           gtol=1e-15, x_scale='jac')
    refined = result.x.reshape(3, 3)
    if not np.all(np.isfinite(refined)) or \
            np.sum(residuals(result.x) ** 2) > np.sum(residuals(H.ravel()) ** 2):
        refined = H
    return refined / np.linalg.norm(refined)


def fit_homography(pixels: Any, world: Any, name: str = 'ground_points') -> HomographyFit:
    """
    Fit the road-plane homography ``[u, v, 1] ~ H [x, y, 1]`` to ground points.

    ``cv2.findHomography`` with all points (least squares), then
    ``scipy.optimize.least_squares`` on the pixel reprojection error. The sign of
    ``H`` is fixed so that ``w`` of ``w [u, v, 1] = H [x, y, 1]`` is positive:
    ``w`` is then proportional to the depth of the point.

    Parameters
    ----------
    pixels : array_like
        ``(N, 2)`` pixels, ``N >= 4`` (no lens distortion is modelled).
    world : array_like
        ``(N, 2)`` road points in metres.
    name : str
        Field name used in error messages.

    Returns
    -------
    HomographyFit
        The homography and per-point reprojection errors.

    Raises
    ------
    ValueError
        On invalid points, a degenerate fit, or points on both sides of the
        horizon (some in front of the camera, some behind).

    """
    px, wd = check_ground_points(pixels, world, name)
    H, _ = cv2.findHomography(wd, px, 0)
    if H is None or not np.all(np.isfinite(H)):
        raise ValueError(f'{name}: no homography fits these points (degenerate layout)')
    H = _refine_homography(H / np.linalg.norm(H), wd, px)
    w = H[2, 0] * wd[:, 0] + H[2, 1] * wd[:, 1] + H[2, 2]
    if np.all(w < 0.0):
        H = -H
        w = -w
    if not np.all(w > 0.0):
        raise ValueError(f'{name}: the points lie on both sides of the horizon; the '
                         f'pixels and road points do not match')
    projected = _project_homography(H.ravel(), wd)
    errors = np.linalg.norm(projected - px, axis=1)
    return HomographyFit(H, errors, float(np.sqrt(np.mean(errors ** 2))))
