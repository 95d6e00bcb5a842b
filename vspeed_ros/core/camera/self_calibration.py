"""
A full camera from ground points alone: focal length and pose from the plane homography.

A road-to-image homography ``[u, v, 1] ~ H [x, y, 1]`` of a pinhole camera is
``H ~ K [r1 r2 t]`` (``r1, r2`` the first two columns of the rotation, road
to optical frame). With the principal point ``c`` at the image centre,
square pixels and no skew, shifting the image origin to ``c`` leaves
``K = diag(f, f, 1)``; the columns ``h1, h2`` of the shifted homography
``H' = T H`` then satisfy the two constraints of Zhang's plane calibration
(``omega = K^-T K^-1 = diag(1/f^2, 1/f^2, 1)``, the image of the absolute
conic)::

    h1^T omega h2 = 0                  (r1 . r2 = 0)
    h1^T omega h1 = h2^T omega h2      (|r1| = |r2|)

both linear in ``w = 1/f^2`` (with ``h_i = (a_i, b_i, c_i)``)::

    w (a1 a2 + b1 b2)             = -c1 c2
    w (a1^2 + b1^2 - a2^2 - b2^2) = -(c1^2 - c2^2)

solved by least squares. The pose follows from ``K^-1 H' = lambda [r1 r2 t]``
(``r3 = r1 x r2``, orthonormalised by SVD), and focal length and pose are then
refined together by minimising the reprojection error of the points
(``scipy.optimize.least_squares``). The covariance of the refined parameters,
``sigma^2 (J^T J)^-1`` for a pixel noise ``sigma``, gives the uncertainty of
the focal length, the camera height and the pitch.

When the road plane is (nearly) parallel to the image plane (a top-down
view), ``c1, c2 -> 0`` and both constraints vanish: the focal length and the
height trade off against each other. Such views are reported as
unobservable (``w <= 0``, or a focal-length uncertainty above
:data:`MAX_FOCAL_REL_SIGMA`); the caller then keeps the plane-only
homography.
"""

from dataclasses import dataclass
import math
from typing import Any

import cv2
import numpy as np
from scipy.optimize import least_squares
from vspeed_ros.core.camera.road_fit import check_ground_points, fit_homography

#: Pixel noise assumed for clicked ground points when the residuals are smaller.
DEFAULT_NOISE_PX = 0.5

#: Relative standard deviation of the focal length above which it is unobservable.
MAX_FOCAL_REL_SIGMA = 0.3

# Plausible focal lengths, in units of the image diagonal (a 170 deg to a
# 0.3 deg field of view); outside, the fit has run away along the degeneracy.
_FOCAL_RANGE_DIAGONALS = (0.05, 200.0)


@dataclass(frozen=True)
class CameraGeometry:
    """
    Where a camera stands over the road, in the terms a user checks.

    Attributes
    ----------
    height_m : float
        Height of the camera centre above the road plane.
    pitch_deg : float
        Angle of the optical axis below the horizon.
    roll_deg : float
        Rotation of the image about the optical axis (0: the horizon is level).
    horizon_v : float
        Image row of the horizon (the road plane's vanishing line) at the
        principal point's column; negative when it lies above the image.

    """

    height_m: float
    pitch_deg: float
    roll_deg: float
    horizon_v: float


@dataclass(frozen=True)
class SelfCalibration:
    """
    Focal length and pose solved from ground points alone.

    Attributes
    ----------
    observable : bool
        True when the focal length is determined by the points.
    reason : str
        Why it is not (empty when ``observable``).
    homography : numpy.ndarray
        ``(3, 3)`` road-to-image homography fitted to the points.
    homography_errors_px : numpy.ndarray
        ``(N,)`` reprojection errors of the homography.
    tilt_deg : float
        Angle between the image plane and the road plane, from the closed
        form (0: top-down; NaN when no closed form exists).
    noise_px : float
        Pixel noise the uncertainties are computed for.
    camera_matrix : numpy.ndarray or None
        ``K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]`` when observable.
    rotation, translation : numpy.ndarray or None
        Pose, ``x_cam = R x_road + t``, when observable.
    errors_px : numpy.ndarray or None
        ``(N,)`` reprojection errors of the camera, when observable.
    focal_sigma_px : float
        Standard deviation of the focal length (inf when unobservable).
    height_sigma_m, pitch_sigma_deg : float
        Standard deviations of the camera height and the pitch.

    """

    observable: bool
    reason: str
    homography: np.ndarray
    homography_errors_px: np.ndarray
    tilt_deg: float
    noise_px: float
    camera_matrix: np.ndarray | None = None
    rotation: np.ndarray | None = None
    translation: np.ndarray | None = None
    errors_px: np.ndarray | None = None
    focal_sigma_px: float = math.inf
    height_sigma_m: float = math.inf
    pitch_sigma_deg: float = math.inf

    @property
    def focal_px(self) -> float:
        """
        Return the focal length in pixels.

        Returns
        -------
        float
            ``f``, or NaN when unobservable.

        """
        return math.nan if self.camera_matrix is None else float(self.camera_matrix[0, 0])

    @property
    def rms_px(self) -> float:
        """
        Return the RMS reprojection error of the camera (or of the homography).

        Returns
        -------
        float
            Pixels.

        """
        errors = self.homography_errors_px if self.errors_px is None else self.errors_px
        return float(np.sqrt(np.mean(errors ** 2)))


def image_centre(width: int, height: int) -> tuple[float, float]:
    """
    Return the principal point assumed at the centre of the image.

    Parameters
    ----------
    width, height : int
        Image size in pixels.

    Returns
    -------
    tuple of float
        ``((width - 1) / 2, (height - 1) / 2)``: pixel centres at integers,
        the convention of the renderer and of OpenCV.

    """
    return 0.5 * (width - 1.0), 0.5 * (height - 1.0)


def focal_matrix(focal_px: float, centre: tuple[float, float]) -> np.ndarray:
    """
    Return ``K`` with square pixels, no skew and the given principal point.

    Parameters
    ----------
    focal_px : float
        Focal length in pixels.
    centre : tuple of float
        Principal point ``(cx, cy)``.

    Returns
    -------
    numpy.ndarray
        ``(3, 3)`` intrinsic matrix.

    """
    return np.array([[focal_px, 0.0, centre[0]], [0.0, focal_px, centre[1]],
                     [0.0, 0.0, 1.0]])


def focal_squared_from_homography(H: Any, centre: tuple[float, float]) -> float:
    """
    Solve ``f^2`` from the two orthogonality constraints of a plane homography.

    Parameters
    ----------
    H : array_like
        ``(3, 3)`` road-to-image homography.
    centre : tuple of float
        Principal point ``(cx, cy)``.

    Returns
    -------
    float
        ``f^2`` in pixels squared; ``inf`` or a negative value when the
        constraints do not determine it (the road plane parallel to the
        image plane, or inconsistent points).

    """
    # Shift the origin to the principal point and scale pixels to about unit
    # size, so that both constraints are weighted alike (both are quadratic
    # in H, so the common scale of H does not matter).
    scale = max(abs(centre[0]), abs(centre[1]), 1.0)
    T = np.array([[1.0 / scale, 0.0, -centre[0] / scale],
                  [0.0, 1.0 / scale, -centre[1] / scale], [0.0, 0.0, 1.0]])
    Hs = T @ np.asarray(H, dtype=np.float64)
    Hs = Hs / np.linalg.norm(Hs[:, :2])
    (a1, b1, c1), (a2, b2, c2) = Hs[:, 0], Hs[:, 1]
    # Rows: w * A = B with w = 1 / f^2 (f in scaled pixels).
    A = np.array([a1 * a2 + b1 * b2, a1 * a1 + b1 * b1 - a2 * a2 - b2 * b2])
    B = np.array([-c1 * c2, -(c1 * c1 - c2 * c2)])
    # Least squares: w = (A . B) / (A . A); w = 0 (or A = 0) leaves f free.
    w = float(A @ B) / float(A @ A) if float(A @ A) > 0.0 else 0.0
    if w == 0.0 or not math.isfinite(w):
        return math.inf
    return scale * scale / w


def pose_from_homography(H: Any, K: Any) -> tuple[np.ndarray, np.ndarray]:
    """
    Decompose a plane homography with known intrinsics into a pose.

    ``K^-1 H = lambda [r1 r2 t]`` with ``lambda > 0`` when ``H`` gives points
    in front of the camera a positive ``w`` (as :func:`fit_homography` does);
    ``r3 = r1 x r2`` and the nearest rotation (SVD) is returned.

    Parameters
    ----------
    H : array_like
        ``(3, 3)`` road-to-image homography.
    K : array_like
        ``(3, 3)`` intrinsic matrix.

    Returns
    -------
    tuple of numpy.ndarray
        ``(R, t)``, ``x_cam = R x_road + t``.

    """
    M = np.linalg.solve(np.asarray(K, dtype=np.float64), np.asarray(H, dtype=np.float64))
    lam = 2.0 / (np.linalg.norm(M[:, 0]) + np.linalg.norm(M[:, 1]))
    r1, r2, t = lam * M[:, 0], lam * M[:, 1], lam * M[:, 2]
    U, _, Vt = np.linalg.svd(np.column_stack([r1, r2, np.cross(r1, r2)]))
    R = U @ Vt
    if np.linalg.det(R) < 0.0:
        R = U @ np.diag([1.0, 1.0, -1.0]) @ Vt
    return R, t


def camera_geometry(K: Any, R: Any, t: Any) -> CameraGeometry:
    """
    Return the height, pitch, roll and horizon row of a camera.

    Parameters
    ----------
    K : array_like
        ``(3, 3)`` intrinsic matrix.
    R, t : array_like
        Pose, ``x_cam = R x_road + t`` (road frame z up).

    Returns
    -------
    CameraGeometry
        The camera's geometry.

    """
    K = np.asarray(K, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64).ravel()
    height = float(-(R.T @ t)[2])
    # Row 3 of R is the optical axis in the road frame; its z is -sin(pitch).
    pitch = math.degrees(math.asin(float(np.clip(-R[2, 2], -1.0, 1.0))))
    # The road's up direction in the camera frame; roll is the angle of the
    # image x axis out of the horizontal plane.
    up = R[:, 2]
    roll = math.degrees(math.atan2(-up[0], -up[1]))
    # Horizon: the vanishing line l = K^-T n of the road plane (n = up in the
    # camera frame); its row at the principal point's column.
    line = np.linalg.solve(K.T, up)
    cx = K[0, 2]
    horizon = -(line[0] * cx + line[2]) / line[1] if abs(line[1]) > 1e-15 else math.nan
    return CameraGeometry(height, pitch, roll, float(horizon))


def _project(params: np.ndarray, world3: np.ndarray, centre: tuple[float, float]
             ) -> np.ndarray:
    """
    Project road points with ``[log f, rvec, tvec]`` (no distortion).

    Parameters
    ----------
    params : numpy.ndarray
        ``(7,)`` log focal length, Rodrigues vector, translation.
    world3 : numpy.ndarray
        ``(N, 3)`` road points.
    centre : tuple of float
        Principal point.

    Returns
    -------
    numpy.ndarray
        ``(N, 2)`` pixels.

    """
    R = cv2.Rodrigues(params[1:4])[0]
    cam = world3 @ R.T + params[4:7]
    f = math.exp(params[0])
    return np.column_stack([centre[0] + f * cam[:, 0] / cam[:, 2],
                            centre[1] + f * cam[:, 1] / cam[:, 2]])


def _geometry_of(params: np.ndarray, centre: tuple[float, float]) -> np.ndarray:
    """
    Return ``[f, height, pitch]`` of a parameter vector.

    Parameters
    ----------
    params : numpy.ndarray
        ``(7,)`` as :func:`_project`.
    centre : tuple of float
        Principal point.

    Returns
    -------
    numpy.ndarray
        ``(3,)`` focal length (px), height (m), pitch (deg).

    """
    R = cv2.Rodrigues(params[1:4])[0]
    g = camera_geometry(focal_matrix(math.exp(params[0]), centre), R, params[4:7])
    return np.array([math.exp(params[0]), g.height_m, g.pitch_deg])


def _tilt_deg(R: np.ndarray) -> float:
    """
    Return the angle between the image plane and the road plane.

    Parameters
    ----------
    R : numpy.ndarray
        Rotation, road to optical frame.

    Returns
    -------
    float
        Degrees; 0 when the camera looks straight down.

    """
    return math.degrees(math.acos(float(np.clip(abs(R[2, 2]), 0.0, 1.0))))


def self_calibrate(pixels: Any, world: Any, width: int, height: int,
                   noise_px: float = DEFAULT_NOISE_PX,
                   name: str = 'ground_points') -> SelfCalibration:
    """
    Solve the focal length and the pose of a camera from ground points alone.

    Parameters
    ----------
    pixels : array_like
        ``(N, 2)`` pixels, ``N >= 4`` (no lens distortion is modelled).
    world : array_like
        ``(N, 2)`` road points in metres (z = 0).
    width, height : int
        Image size; the principal point is taken at its centre.
    noise_px : float
        Pixel noise of the points for the uncertainties (the residuals'
        own estimate is used when larger).
    name : str
        Field name used in error messages.

    Returns
    -------
    SelfCalibration
        The camera, or ``observable=False`` with the reason and the
        homography alone.

    Raises
    ------
    ValueError
        On invalid points (see :func:`fit_homography`), or a solution with
        the camera below the road (a left-handed road frame).

    """
    px, wd = check_ground_points(pixels, world, name)
    fit = fit_homography(px, wd, name)
    centre = image_centre(width, height)
    diagonal = math.hypot(width, height)

    def unobservable(reason: str, tilt: float = math.nan) -> SelfCalibration:
        return SelfCalibration(False, reason, fit.homography, fit.errors_px, tilt,
                               float(noise_px))

    f2 = focal_squared_from_homography(fit.homography, centre)
    if not math.isfinite(f2) or f2 <= 0.0:
        return unobservable('the two orthogonality constraints of the homography give no '
                            'positive f^2 (the road plane is nearly parallel to the image '
                            'plane, a top-down view, or the points are inconsistent)')
    f0 = math.sqrt(f2)
    R0, t0 = pose_from_homography(fit.homography, focal_matrix(f0, centre))
    tilt0 = _tilt_deg(R0)
    world3 = np.column_stack([wd, np.zeros(len(wd))])
    x0 = np.concatenate([[math.log(f0)], cv2.Rodrigues(R0)[0].ravel(), t0])

    def residuals(p: np.ndarray) -> np.ndarray:
        return (_project(p, world3, centre) - px).ravel()

    result = least_squares(residuals, x0, method='lm', xtol=1e-15, ftol=1e-15, gtol=1e-15)
    params = result.x if np.all(np.isfinite(result.x)) else x0
    R = cv2.Rodrigues(params[1:4])[0]
    t = params[4:7]
    f = math.exp(params[0])
    if not (_FOCAL_RANGE_DIAGONALS[0] * diagonal <= f <= _FOCAL_RANGE_DIAGONALS[1] * diagonal):
        return unobservable(f'the focal length ran away to {f:.4g} px (the view is '
                            f'nearly top-down: {tilt0:.1f} deg from the road normal)', tilt0)
    if (-(R.T @ t))[2] <= 0.0:
        raise ValueError(f'{name}: the solved camera is below the road plane; the world '
                         f'(x, y) axes are probably left-handed as seen from above (swap '
                         f'x and y, or negate one of them)')
    errors = np.linalg.norm(_project(params, world3, centre) - px, axis=1)
    # Covariance of the parameters, sigma^2 (J^T J)^-1, with sigma the larger
    # of the assumed noise and the residuals' own estimate (2N - 7 degrees of
    # freedom); propagated to f, height and pitch by a numerical Jacobian.
    dof = 2 * len(px) - 7
    sigma = max(float(noise_px), math.sqrt(float(errors @ errors) / dof) if dof > 0 else 0.0)
    jtj = result.jac.T @ result.jac
    cov = sigma * sigma * np.linalg.inv(jtj) if np.linalg.cond(jtj) < 1e15 else None
    if cov is None:
        return unobservable(f'the focal length is not determined by the points (the view '
                            f'is {tilt0:.1f} deg from top-down)', tilt0)
    g0 = _geometry_of(params, centre)
    G = np.zeros((3, 7))
    for k in range(7):
        step = 1e-6 * max(1.0, abs(params[k]))
        dp = np.zeros(7)
        dp[k] = step
        G[:, k] = (_geometry_of(params + dp, centre) - _geometry_of(params - dp, centre)) \
            / (2.0 * step)
    sigmas = np.sqrt(np.maximum(np.diag(G @ cov @ G.T), 0.0))
    tilt = _tilt_deg(R)
    if not sigmas[0] <= MAX_FOCAL_REL_SIGMA * g0[0]:
        return unobservable(f'the focal length is not determined by the points: '
                            f'{g0[0]:.1f} +- {sigmas[0]:.1f} px for {sigma:.2g} px of pixel '
                            f'noise (the view is {tilt:.1f} deg from top-down; points '
                            f'farther apart in depth help)', tilt)
    return SelfCalibration(True, '', fit.homography, fit.errors_px, tilt, sigma,
                           camera_matrix=focal_matrix(f, centre), rotation=R,
                           translation=np.asarray(t, dtype=np.float64).copy(),
                           errors_px=errors, focal_sigma_px=float(sigmas[0]),
                           height_sigma_m=float(sigmas[1]), pitch_sigma_deg=float(sigmas[2]))


def self_calibration_block(fit: SelfCalibration) -> dict:
    """
    Return the ``self_calibration`` block of a camera solved from ground points.

    Parameters
    ----------
    fit : SelfCalibration
        An observable self-calibration.

    Returns
    -------
    dict
        ``method: ground_points`` with the focal length, height and pitch
        and their standard deviations, the pixel noise they assume and the
        RMS reprojection error.

    """
    geometry = camera_geometry(fit.camera_matrix, fit.rotation, fit.translation)
    return {'method': 'ground_points',
            'principal_point': 'image_centre',
            'focal_px': round(fit.focal_px, 6),
            'focal_sigma_px': round(fit.focal_sigma_px, 6),
            'height_m': round(geometry.height_m, 6),
            'height_sigma_m': round(fit.height_sigma_m, 6),
            'pitch_deg': round(geometry.pitch_deg, 6),
            'pitch_sigma_deg': round(fit.pitch_sigma_deg, 6),
            'noise_px': round(fit.noise_px, 6),
            'rms_px': round(fit.rms_px, 9)}
