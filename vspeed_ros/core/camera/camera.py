"""
Camera models that map image pixels to the road plane and back.

Three mappings share one interface, ``image_to_road(u, v, height=0.0)`` and
``road_to_image(x, y, z=0.0)``, vectorised over numpy arrays (broadcasting):

* :class:`CameraModel`: the full pinhole model of the dissertation, intrinsics
  ``K`` (focal lengths, skew, principal point), lens distortion (``plumb_bob``
  or ``rational_polynomial``) and extrinsics ``x_cam = R x_road + t`` from the
  road frame (REP-103, metres, z up, road plane z = 0) to the camera optical
  frame (x right, y down, z forward).
* :class:`HomographyMapping`: the road plane alone, from ground points and no
  intrinsics, ``[u, v, 1] ~ H [x, y, 1]``; only points on the road (z = 0).
* :class:`ScaledMapping`: any mapping whose road coordinates are multiplied by
  the seed's distance ratio ``ctod = d_manual / d_calculated`` (equations
  5.1-5.2 of the dissertation).

"""

from typing import Any

import cv2
import numpy as np

#: Number of distortion coefficients of each supported model (ROS
#: ``distortion_model`` names; OpenCV coefficient order).
DISTORTION_SIZES = {'plumb_bob': 5, 'rational_polynomial': 8}

# Undistortion iterates until the distorted re-projection of the estimate is
# within this many pixels of the observed pixel (OpenCV's EPS criterion).
_UNDISTORT_EPS_PX = 1e-11
_UNDISTORT_MAX_ITER = 500


def _as_matrix(value: Any, shape: tuple, name: str) -> np.ndarray:
    """
    Convert ``value`` to a finite float64 array of the given shape.

    Parameters
    ----------
    value : array_like
        Input values.
    shape : tuple
        Expected shape.
    name : str
        Name used in the error message.

    Returns
    -------
    numpy.ndarray
        Read-only float64 copy of ``value``.

    Raises
    ------
    ValueError
        If the shape is wrong or a value is NaN or infinite.

    """
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f'{name}: not numeric ({err})') from err
    if array.size != int(np.prod(shape)):
        raise ValueError(f'{name}: expected {int(np.prod(shape))} values '
                         f'(shape {shape}), got {array.size}')
    array = array.reshape(shape)
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name}: contains NaN or infinite values')
    array.setflags(write=False)
    return array


def validate_camera_matrix(camera_matrix: Any, name: str = 'camera_matrix') -> np.ndarray:
    """
    Check an intrinsic matrix ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]``.

    Parameters
    ----------
    camera_matrix : array_like
        Nine values, row-major.
    name : str
        Name used in error messages.

    Returns
    -------
    numpy.ndarray
        ``(3, 3)`` float64 read-only matrix.

    Raises
    ------
    ValueError
        If the matrix is not finite, its last row is not ``[0, 0, 1]``, its
        lower triangle is not zero or a focal length is not positive.

    """
    K = _as_matrix(camera_matrix, (3, 3), name)
    if not np.allclose(K[2], [0.0, 0.0, 1.0], atol=1e-12) or abs(K[1, 0]) > 1e-12:
        raise ValueError(f'{name}: must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]], '
                         f'got {K.tolist()}')
    if K[0, 0] <= 0.0 or K[1, 1] <= 0.0:
        raise ValueError(f'{name}: focal lengths fx, fy must be positive (singular or '
                         f'mirrored matrix), got fx={K[0, 0]}, fy={K[1, 1]}')
    return K


def validate_distortion(dist_coeffs: Any, distortion_model: str,
                        name: str = 'distortion_coefficients') -> np.ndarray:
    """
    Check distortion coefficients against their model.

    Parameters
    ----------
    dist_coeffs : array_like or None
        ``[k1, k2, p1, p2, k3]`` for ``plumb_bob``,
        ``[k1, k2, p1, p2, k3, k4, k5, k6]`` for ``rational_polynomial``.
        ``None`` or an empty list means no distortion.
    distortion_model : str
        ``'plumb_bob'`` or ``'rational_polynomial'``.
    name : str
        Name used in error messages.

    Returns
    -------
    numpy.ndarray
        Read-only float64 vector of the model's length (zeros if none given).

    Raises
    ------
    ValueError
        On an unknown model, a wrong number of coefficients or NaN/inf.

    """
    if distortion_model not in DISTORTION_SIZES:
        raise ValueError(f'distortion_model: unknown model {distortion_model!r}; '
                         f'supported: {sorted(DISTORTION_SIZES)}')
    size = DISTORTION_SIZES[distortion_model]
    if dist_coeffs is None or np.size(dist_coeffs) == 0:
        dist = np.zeros(size)
        dist.setflags(write=False)
        return dist
    return _as_matrix(dist_coeffs, (size,), f'{name} ({distortion_model})')


def validate_rotation(rotation: Any, name: str = 'extrinsics.rotation') -> np.ndarray:
    """
    Check that a matrix is a proper rotation (orthonormal, determinant +1).

    Parameters
    ----------
    rotation : array_like
        Nine values, row-major.
    name : str
        Name used in error messages.

    Returns
    -------
    numpy.ndarray
        ``(3, 3)`` float64 read-only matrix.

    Raises
    ------
    ValueError
        If the matrix is not finite, not orthonormal (``R R^T != I`` to 1e-6)
        or a reflection.

    """
    R = _as_matrix(rotation, (3, 3), name)
    error = np.max(np.abs(R @ R.T - np.eye(3)))
    if error > 1e-6:
        raise ValueError(f'{name}: not a rotation matrix (|R R^T - I| = {error:.3g})')
    if np.linalg.det(R) < 0.0:
        raise ValueError(f'{name}: determinant is -1 (a reflection, not a rotation)')
    return R


def _broadcast_pair(a: Any, b: Any) -> tuple:
    """
    Broadcast two coordinate arrays to float64 arrays of one shape.

    Parameters
    ----------
    a, b : array_like
        Coordinates.

    Returns
    -------
    tuple of numpy.ndarray
        The broadcast arrays.

    """
    return np.broadcast_arrays(np.asarray(a, dtype=np.float64),
                               np.asarray(b, dtype=np.float64))


class _ImageSize:
    """
    The image size that a mapping covers, shared by the camera mappings.

    Parameters
    ----------
    width, height : int
        Image size in pixels.

    Raises
    ------
    ValueError
        If the size is not positive.

    """

    def __init__(self, width: int, height: int) -> None:
        if int(width) <= 0 or int(height) <= 0:
            raise ValueError(f'image size must be positive, got {width}x{height}')
        self._width = int(width)
        self._height = int(height)

    @property
    def width(self) -> int:
        """
        Image width in pixels.

        Returns
        -------
        int
            Width.

        """
        return self._width

    @property
    def height(self) -> int:
        """
        Image height in pixels.

        Returns
        -------
        int
            Height.

        """
        return self._height


def _apply_homography(M: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple:
    """
    Apply a plane homography, ``w [p, q, 1] = M [a, b, 1]``.

    Parameters
    ----------
    M : numpy.ndarray
        ``(3, 3)`` homography.
    a, b : numpy.ndarray
        Input coordinates, one broadcast shape.

    Returns
    -------
    tuple of numpy.ndarray
        ``(p, q)``; NaN where ``w <= 0`` (behind the camera, or above the
        horizon for the inverse: ``w`` has the sign of 1 / depth).

    """
    w = M[2, 0] * a + M[2, 1] * b + M[2, 2]
    w = np.where(w > 0.0, w, np.nan)
    return ((M[0, 0] * a + M[0, 1] * b + M[0, 2]) / w,
            (M[1, 0] * a + M[1, 1] * b + M[1, 2]) / w)


class CameraModel(_ImageSize):
    """
    Pinhole camera with lens distortion, placed in the road frame.

    A road point ``X`` (metres, z up) is seen at the pixel ``(u, v)`` by

    ``x_cam = R X + t`` (extrinsics), ``(x', y') = (x_cam / z_cam, y_cam / z_cam)``,
    ``(x'', y'') = distort(x', y')`` and ``[u, v, 1] = K [x'', y'', 1]``.

    Parameters
    ----------
    camera_matrix : array_like
        ``(3, 3)`` intrinsic matrix ``K``.
    dist_coeffs : array_like or None
        Distortion coefficients of ``distortion_model`` (None: no distortion).
    rotation : array_like
        ``(3, 3)`` rotation ``R`` from the road frame to the optical frame.
    translation : array_like
        ``(3,)`` translation ``t`` in metres.
    width, height : int
        Image size in pixels.
    distortion_model : str
        ``'plumb_bob'`` (5 coefficients) or ``'rational_polynomial'`` (8).

    Raises
    ------
    ValueError
        If a matrix is malformed, not finite, singular or not a rotation, or
        the image size is not positive.

    """

    def __init__(self, camera_matrix: Any, dist_coeffs: Any, rotation: Any,
                 translation: Any, width: int, height: int,
                 distortion_model: str = 'plumb_bob') -> None:
        self._K = validate_camera_matrix(camera_matrix)
        self._dist = validate_distortion(dist_coeffs, distortion_model)
        self._model = distortion_model
        self._R = validate_rotation(rotation)
        self._t = _as_matrix(translation, (3,), 'extrinsics.translation')
        super().__init__(width, height)
        self._rvec = cv2.Rodrigues(np.ascontiguousarray(self._R))[0]
        center = -self._R.T @ self._t
        center.setflags(write=False)
        self._center = center

    # ------------------------------------------------------------------ attributes
    @property
    def K(self) -> np.ndarray:  # noqa: N802 - the matrix's usual name
        """
        Intrinsic matrix ``K``, ``(3, 3)``.

        Returns
        -------
        numpy.ndarray
            Read-only matrix.

        """
        return self._K

    @property
    def dist(self) -> np.ndarray:
        """
        Distortion coefficients in OpenCV / ROS order.

        Returns
        -------
        numpy.ndarray
            Read-only vector of 5 or 8 values.

        """
        return self._dist

    @property
    def R(self) -> np.ndarray:  # noqa: N802 - the matrix's usual name
        """
        Rotation from the road frame to the optical frame, ``(3, 3)``.

        Returns
        -------
        numpy.ndarray
            Read-only matrix.

        """
        return self._R

    @property
    def t(self) -> np.ndarray:
        """
        Return the translation of ``x_cam = R x_road + t`` in metres, ``(3,)``.

        Returns
        -------
        numpy.ndarray
            Read-only vector.

        """
        return self._t

    @property
    def distortion_model(self) -> str:
        """
        Name of the distortion model (``plumb_bob`` or ``rational_polynomial``).

        Returns
        -------
        str
            Model name.

        """
        return self._model

    @property
    def camera_center(self) -> np.ndarray:
        """
        Position of the camera in the road frame, ``C = -R^T t``.

        Returns
        -------
        numpy.ndarray
            Read-only ``(3,)`` vector in metres.

        """
        return self._center

    def __repr__(self) -> str:
        """
        Summarise the model.

        Returns
        -------
        str
            Focal lengths, principal point, camera position.

        """
        K, c = self._K, self._center
        return (f'CameraModel(fx={K[0, 0]:.2f}, fy={K[1, 1]:.2f}, cx={K[0, 2]:.2f}, '
                f'cy={K[1, 2]:.2f}, {self._model}, center=({c[0]:.3f}, {c[1]:.3f}, '
                f'{c[2]:.3f}), {self._width}x{self._height})')

    # ---------------------------------------------------------------- construction
    @classmethod
    def looking_at(cls, position: Any, target: Any, camera_matrix: Any, width: int,
                   height: int, dist_coeffs: Any = None, roll: float = 0.0,
                   distortion_model: str = 'plumb_bob') -> 'CameraModel':
        """
        Place a camera at ``position`` with its optical axis through ``target``.

        The optical z axis points from ``position`` to ``target``; the image
        x axis (right) is horizontal, ``z_cam x up`` with ``up = +z_road``, and
        the image y axis (down) is ``z_cam x x_cam``. For a camera looking
        straight down the image x axis is the road +x. ``roll`` then turns
        the image about the optical axis (positive: clockwise in the image).

        Parameters
        ----------
        position : array_like
            ``(3,)`` camera centre in the road frame, metres.
        target : array_like
            ``(3,)`` road point on the optical axis.
        camera_matrix : array_like
            ``(3, 3)`` intrinsic matrix.
        width, height : int
            Image size in pixels.
        dist_coeffs : array_like, optional
            Distortion coefficients (default none).
        roll : float
            Rotation about the optical axis in radians.
        distortion_model : str
            ``'plumb_bob'`` or ``'rational_polynomial'``.

        Returns
        -------
        CameraModel
            The placed camera.

        Raises
        ------
        ValueError
            If ``position`` and ``target`` coincide or are not finite.

        """
        C = _as_matrix(position, (3,), 'position')
        z_cam = _as_matrix(target, (3,), 'target') - C
        norm = np.linalg.norm(z_cam)
        if norm < 1e-12:
            raise ValueError('target: coincides with the camera position')
        z_cam = z_cam / norm
        x_cam = np.cross(z_cam, [0.0, 0.0, 1.0])
        if np.linalg.norm(x_cam) < 1e-9:
            # Looking straight down (or up): take the road x axis as image x.
            x_cam = np.array([1.0, 0.0, 0.0]) - z_cam[0] * z_cam
        x_cam = x_cam / np.linalg.norm(x_cam)
        y_cam = np.cross(z_cam, x_cam)
        # Roll about the optical axis: image axes turn by `roll`.
        cr, sr = np.cos(roll), np.sin(roll)
        x_rolled = cr * x_cam + sr * y_cam
        y_rolled = -sr * x_cam + cr * y_cam
        # Rows of R are the optical axes expressed in the road frame.
        R = np.vstack([x_rolled, y_rolled, z_cam])
        t = -R @ C
        return cls(camera_matrix, dist_coeffs, R, t, width, height,
                   distortion_model=distortion_model)

    # --------------------------------------------------------------------- mapping
    def project(self, points: Any) -> np.ndarray:
        """
        Project road points into the image, with lens distortion.

        Parameters
        ----------
        points : array_like
            ``(N, 3)`` road points in metres.

        Returns
        -------
        numpy.ndarray
            ``(N, 2)`` float64 pixels ``(u, v)``; NaN rows for points on or
            behind the camera's image plane (``z_cam <= 0``).

        Raises
        ------
        ValueError
            If ``points`` is not ``(N, 3)``.

        """
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f'points: expected shape (N, 3), got {pts.shape}')
        out = np.full((pts.shape[0], 2), np.nan)
        if pts.shape[0] == 0:
            return out
        z_cam = pts @ self._R[2] + self._t[2]
        front = np.isfinite(z_cam) & (z_cam > 0.0)
        if np.any(front):
            pixels, _ = cv2.projectPoints(np.ascontiguousarray(pts[front]), self._rvec,
                                          self._t, self._K, self._dist)
            out[front] = pixels.reshape(-1, 2)
        return out

    def road_to_image(self, x: Any, y: Any, z: Any = 0.0) -> tuple:
        """
        Map road points to pixels (broadcasting over the inputs).

        Parameters
        ----------
        x, y, z : array_like
            Road coordinates in metres (``z`` height above the road).

        Returns
        -------
        tuple of numpy.ndarray
            ``(u, v)`` pixels, the broadcast shape of the inputs; NaN behind
            the camera.

        """
        xb, yb, zb = np.broadcast_arrays(np.asarray(x, dtype=np.float64),
                                         np.asarray(y, dtype=np.float64),
                                         np.asarray(z, dtype=np.float64))
        pixels = self.project(np.stack([xb.ravel(), yb.ravel(), zb.ravel()], axis=1))
        return pixels[:, 0].reshape(xb.shape), pixels[:, 1].reshape(xb.shape)

    def undistort_normalized(self, u: Any, v: Any) -> tuple:
        """
        Undo the lens distortion: pixels to normalised image coordinates.

        Solves ``K distort(x', y') = (u, v)`` for ``(x', y')`` iteratively until
        the re-projection is within 1e-11 px of the observed pixel.

        Parameters
        ----------
        u, v : array_like
            Observed (distorted) pixels.

        Returns
        -------
        tuple of numpy.ndarray
            ``(x', y')`` with ``x' = X_cam / Z_cam``, the broadcast shape of
            the inputs.

        """
        ub, vb = _broadcast_pair(u, v)
        src = np.stack([ub.ravel(), vb.ravel()], axis=1).reshape(-1, 1, 2)
        if src.shape[0] == 0:
            return np.zeros(ub.shape), np.zeros(ub.shape)
        if not np.any(self._dist):
            # No distortion: x' = K^-1 [u, v, 1] exactly.
            Kinv = np.linalg.inv(self._K)
            xn = Kinv[0, 0] * ub + Kinv[0, 1] * vb + Kinv[0, 2]
            yn = Kinv[1, 1] * vb + Kinv[1, 2]
            return xn, yn
        criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS,
                    _UNDISTORT_MAX_ITER, _UNDISTORT_EPS_PX)
        normalized = cv2.undistortPoints(np.ascontiguousarray(src), self._K, self._dist,
                                         criteria=criteria).reshape(-1, 2)
        return normalized[:, 0].reshape(ub.shape), normalized[:, 1].reshape(ub.shape)

    def image_to_road(self, u: Any, v: Any, height: Any = 0.0) -> tuple:
        """
        Map pixels to the road plane ``z = height`` (broadcasting).

        The pixel is undistorted, back-projected to the ray
        ``X(s) = C + s R^T [x', y', 1]`` (``C`` the camera centre) and the ray
        meets the plane ``z = h`` at ``s = (h - C_z) / (R^T [x', y', 1])_z``.

        Parameters
        ----------
        u, v : array_like
            Pixels (distorted, as seen in the image).
        height : array_like
            Height of the plane above the road in metres (a point on a
            vehicle's roof is at its roof height).

        Returns
        -------
        tuple of numpy.ndarray
            ``(x, y)`` road coordinates in metres; NaN where the ray does not
            meet the plane in front of the camera (above the horizon).

        """
        xn, yn = self.undistort_normalized(u, v)
        xn, yn, h = np.broadcast_arrays(xn, yn, np.asarray(height, dtype=np.float64))
        Rt = self._R.T
        C = self._center
        # Ray direction in the road frame: d = R^T [x', y', 1].
        dx = Rt[0, 0] * xn + Rt[0, 1] * yn + Rt[0, 2]
        dy = Rt[1, 0] * xn + Rt[1, 1] * yn + Rt[1, 2]
        dz = Rt[2, 0] * xn + Rt[2, 1] * yn + Rt[2, 2]
        with np.errstate(divide='ignore', invalid='ignore'):
            s = (h - C[2]) / dz
        s = np.where(np.isfinite(s) & (s > 0.0), s, np.nan)
        return C[0] + s * dx, C[1] + s * dy

    def ground_homography(self) -> np.ndarray:
        """
        Homography of the road plane to undistorted pixels.

        For ``z = 0``, ``[u', v', 1] ~ K [r1 r2 t] [x, y, 1]`` where ``r1, r2``
        are the first two columns of ``R``.

        Returns
        -------
        numpy.ndarray
            ``(3, 3)`` matrix ``H`` scaled so that ``H[2, 2] = 1`` when
            possible (sign kept so that ``w > 0`` in front of the camera).

        """
        H = self._K @ np.column_stack([self._R[:, 0], self._R[:, 1], self._t])
        # Third row of H is the depth z_cam of the road point: keep it positive.
        if abs(H[2, 2]) > 1e-12:
            H = H / abs(H[2, 2])
        return H


class HomographyMapping(_ImageSize):
    """
    Road plane to image by a plane homography, no intrinsics, no distortion.

    ``[u, v, 1] ~ H [x, y, 1]``; the sign of ``H`` is such that the scale
    ``w`` of ``w [u, v, 1] = H [x, y, 1]`` is positive for road points in
    front of the camera.

    Parameters
    ----------
    homography_road_to_image : array_like
        ``(3, 3)`` matrix ``H``.
    width, height : int
        Image size in pixels.

    Raises
    ------
    ValueError
        If ``H`` is not finite or singular, or the size is not positive.

    """

    def __init__(self, homography_road_to_image: Any, width: int, height: int) -> None:
        H = _as_matrix(homography_road_to_image, (3, 3), 'homography')
        scale = np.max(np.abs(H))
        if scale == 0.0 or np.linalg.cond(H / scale) > 1e12:
            raise ValueError('homography: singular matrix (the ground points do not '
                             'span the road plane)')
        H = H / scale
        H.setflags(write=False)
        self._H = H
        Hinv = np.linalg.inv(H)
        Hinv.setflags(write=False)
        self._Hinv = Hinv
        super().__init__(width, height)

    @property
    def H(self) -> np.ndarray:  # noqa: N802 - the matrix's usual name
        """
        Road-to-image homography, ``(3, 3)``, normalised to max ``|H_ij| = 1``.

        Returns
        -------
        numpy.ndarray
            Read-only matrix.

        """
        return self._H

    @staticmethod
    def _check_on_road(value: Any, name: str) -> None:
        """
        Refuse a height other than zero: a homography only knows the road.

        Parameters
        ----------
        value : array_like
            Height(s).
        name : str
            Argument name for the message.

        Raises
        ------
        ValueError
            If any value is not 0.

        """
        if np.any(np.asarray(value, dtype=np.float64) != 0.0):
            raise ValueError(f'{name}: a homography calibration only maps the road plane '
                             f'(z = 0); heights need intrinsics and a pose')

    def road_to_image(self, x: Any, y: Any, z: Any = 0.0) -> tuple:
        """
        Map road points to pixels, ``w [u, v, 1] = H [x, y, 1]``.

        Parameters
        ----------
        x, y : array_like
            Road coordinates in metres.
        z : array_like
            Must be 0.

        Returns
        -------
        tuple of numpy.ndarray
            ``(u, v)``; NaN for points behind the camera (``w <= 0``).

        Raises
        ------
        ValueError
            If ``z`` is not 0.

        """
        self._check_on_road(z, 'z')
        xb, yb = _broadcast_pair(x, y)
        return _apply_homography(self._H, xb, yb)

    def image_to_road(self, u: Any, v: Any, height: Any = 0.0) -> tuple:
        """
        Map pixels to the road, ``w' [x, y, 1] = H^-1 [u, v, 1]``.

        Parameters
        ----------
        u, v : array_like
            Pixels.
        height : array_like
            Must be 0.

        Returns
        -------
        tuple of numpy.ndarray
            ``(x, y)`` in metres; NaN above the horizon (``w' <= 0``).

        Raises
        ------
        ValueError
            If ``height`` is not 0.

        """
        self._check_on_road(height, 'height')
        ub, vb = _broadcast_pair(u, v)
        # w' has the sign of 1 / depth: points above the horizon give w' < 0.
        return _apply_homography(self._Hinv, ub, vb)


class ScaledMapping:
    """
    A mapping whose road coordinates are multiplied by the seed's ratio ``ctod``.

    The dissertation corrects calculated distances with
    ``ctod = d_manual / d_calculated`` (eq. 5.1) and ``d = ctod * d_calc``
    (eq. 5.2). Here every road coordinate of the inner mapping is multiplied by
    ``ctod`` (about the road origin), so distances, and hence speeds, scale
    by ``ctod``; heights given to :meth:`image_to_road` are in corrected metres.

    Parameters
    ----------
    mapping : object
        Any mapping with ``image_to_road`` and ``road_to_image``.
    scale : float
        ``ctod``, positive and finite.

    Raises
    ------
    ValueError
        If ``scale`` is not positive and finite.

    """

    def __init__(self, mapping: Any, scale: float) -> None:
        scale = float(scale)
        if not np.isfinite(scale) or scale <= 0.0:
            raise ValueError(f'reference_distance: scale ctod must be positive and finite, '
                             f'got {scale}')
        self._mapping = mapping
        self._scale = scale

    @property
    def mapping(self) -> Any:
        """
        Return the inner (unscaled) mapping.

        Returns
        -------
        object
            The wrapped mapping.

        """
        return self._mapping

    @property
    def scale(self) -> float:
        """
        Return the ratio ``ctod`` applied to road coordinates.

        Returns
        -------
        float
            Scale factor.

        """
        return self._scale

    @property
    def width(self) -> int:
        """
        Image width in pixels (of the inner mapping).

        Returns
        -------
        int
            Width.

        """
        return self._mapping.width

    @property
    def height(self) -> int:
        """
        Image height in pixels (of the inner mapping).

        Returns
        -------
        int
            Height.

        """
        return self._mapping.height

    def image_to_road(self, u: Any, v: Any, height: Any = 0.0) -> tuple:
        """
        Map pixels to corrected road coordinates, ``x = ctod * x_calc``.

        Parameters
        ----------
        u, v : array_like
            Pixels.
        height : array_like
            Plane height in corrected metres.

        Returns
        -------
        tuple of numpy.ndarray
            ``(x, y)`` in corrected metres.

        """
        s = self._scale
        x, y = self._mapping.image_to_road(u, v, np.asarray(height, dtype=np.float64) / s)
        return s * x, s * y

    def road_to_image(self, x: Any, y: Any, z: Any = 0.0) -> tuple:
        """
        Map corrected road coordinates to pixels (inverse of :meth:`image_to_road`).

        Parameters
        ----------
        x, y, z : array_like
            Road coordinates in corrected metres.

        Returns
        -------
        tuple of numpy.ndarray
            ``(u, v)`` pixels.

        """
        s = self._scale
        return self._mapping.road_to_image(np.asarray(x, dtype=np.float64) / s,
                                           np.asarray(y, dtype=np.float64) / s,
                                           np.asarray(z, dtype=np.float64) / s)
