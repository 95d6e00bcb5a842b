"""
The calibration file: load, validate, save, and build the image-to-road mapping.

The file is a superset of the ROS ``camera_calibration`` YAML (see
``DESIGN.md``): intrinsics (``camera_matrix``, ``distortion_model``,
``distortion_coefficients``) plus one way to locate the road plane:

* ``extrinsics`` with the intrinsics: mode ``'extrinsics'``;
* ``ground_points`` with the intrinsics: the pose is solved, mode
  ``'pose_from_points'``;
* ``ground_points`` alone: a plane homography, mode ``'homography'``.

An optional ``self_calibration`` block records how intrinsics and extrinsics
were found when no chessboard was used (``method: ground_points``, by
:mod:`vspeed_ros.core.camera.self_calibration`; ``method: auto``, from the traffic by
``calibrate auto``, mode ``'auto'``) with the uncertainties and residuals of
that fit; it is kept as read and written back.

An optional ``reference_distance`` (two road pixels and their measured
distance) rescales road coordinates by the seed's ratio
``ctod = d_manual / d_calculated`` (eq. 5.1; distances ``d = ctod d_calc``,
eq. 5.2). Files that cannot locate the road or hold inconsistent numbers are
refused with a ``ValueError`` naming the field.
"""

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any, Callable

import numpy as np
from vspeed_ros.core.camera.camera import (CameraModel, HomographyMapping, ScaledMapping,
                                           validate_camera_matrix, validate_distortion)
from vspeed_ros.core.camera.road_fit import fit_homography, solve_pose
from vspeed_ros.core.formats.text_files import load_yaml_file
import yaml

MODES = ('extrinsics', 'pose_from_points', 'homography', 'auto')

#: Values of ``self_calibration.method``.
SELF_CALIBRATION_METHODS = ('ground_points', 'auto')

# Image positions (fractions of width, height) sampled to decide whether the
# camera sees the road plane at all.
_VIEW_SAMPLES = np.linspace(0.0, 1.0, 9)


@dataclass(frozen=True)
class Intrinsics:
    """
    Intrinsic calibration of a camera (the ROS camera_calibration content).

    Attributes
    ----------
    camera_matrix : numpy.ndarray
        ``(3, 3)`` matrix ``K``.
    dist_coeffs : numpy.ndarray
        Distortion coefficients (5 or 8).
    distortion_model : str
        ``'plumb_bob'`` or ``'rational_polynomial'``.
    width, height : int
        Image size in pixels.
    camera_name : str
        Name of the camera (may be empty).

    """

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    distortion_model: str
    width: int
    height: int
    camera_name: str = ''


@dataclass(frozen=True)
class ReferenceDistance:
    """
    Two road pixels and their distance measured on the road (the seed's ctod).

    Attributes
    ----------
    pixels : numpy.ndarray
        ``(2, 2)`` pixels ``[[u1, v1], [u2, v2]]``.
    meters : float
        Measured distance between the two road points.

    """

    pixels: np.ndarray
    meters: float


@dataclass(frozen=True)
class Calibration:
    """
    A loaded calibration: the image-to-road mapping and how it was obtained.

    Attributes
    ----------
    mapping : object
        Has ``image_to_road(u, v, height=0.0)`` and ``road_to_image(x, y,
        z=0.0)``; includes the ``reference_distance`` scale.
    camera : CameraModel or None
        Full camera model (unscaled) when intrinsics are known.
    mode : str
        ``'extrinsics'``, ``'pose_from_points'``, ``'homography'`` or
        ``'auto'`` (extrinsics found by ``calibrate auto``).
    reprojection_error_px : float or None
        RMS reprojection error of the ground points (None without points).
    scale : float
        ``ctod`` (1.0 without ``reference_distance``).
    width, height : int
        Image size in pixels.
    camera_name : str
        Name of the camera (may be empty).
    intrinsics : Intrinsics or None
        The intrinsics, when given.
    ground_pixels, ground_world : numpy.ndarray or None
        ``(N, 2)`` ground points, when given.
    point_errors_px : numpy.ndarray or None
        ``(N,)`` reprojection error of each ground point.
    reference : ReferenceDistance or None
        The reference distance, when given.
    homography : numpy.ndarray or None
        Road-to-image homography in homography mode.
    extrinsics_given : bool
        True when the pose came from the file's ``extrinsics`` block.
    self_calibration : dict or None
        The file's ``self_calibration`` block (how the camera was found
        without a chessboard), when given.

    """

    mapping: Any
    camera: CameraModel | None
    mode: str
    reprojection_error_px: float | None
    scale: float
    width: int
    height: int
    camera_name: str = ''
    intrinsics: Intrinsics | None = None
    ground_pixels: np.ndarray | None = None
    ground_world: np.ndarray | None = None
    point_errors_px: np.ndarray | None = None
    reference: ReferenceDistance | None = None
    homography: np.ndarray | None = None
    extrinsics_given: bool = field(default=False)
    self_calibration: dict | None = None

    def to_dict(self) -> dict:
        """
        Return the calibration as a dictionary in the file schema.

        Returns
        -------
        dict
            See :func:`calibration_to_dict`.

        """
        return calibration_to_dict(self)


# ------------------------------------------------------------------------ parsing
def _matrix_field(d: dict, key: str, rows: int, cols: int,
                  name: str | None = None) -> np.ndarray:
    """
    Read a ``{rows, cols, data}`` block (or a plain list) as a float array.

    Parameters
    ----------
    d : dict
        Block holding ``key``.
    key : str
        Field name (used in error messages as given).
    rows, cols : int
        Expected size.
    name : str, optional
        Full field name for messages (default ``key``).

    Returns
    -------
    numpy.ndarray
        ``(rows, cols)`` float64 array.

    Raises
    ------
    ValueError
        If the block is malformed, the size is wrong or a value is not finite.

    """
    value = d[key] if isinstance(d, dict) else d
    name = name or key
    if isinstance(value, dict):
        if 'data' not in value:
            raise ValueError(f'{name}: missing "data"')
        r, c = value.get('rows', rows), value.get('cols', cols)
        if (r, c) != (rows, cols):
            raise ValueError(f'{name}: expected rows: {rows}, cols: {cols}, got {r}x{c}')
        value = value['data']
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f'{name}: not a list of numbers ({err})') from err
    if array.size != rows * cols:
        raise ValueError(f'{name}: expected {rows * cols} values, got {array.size}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name}: contains NaN or infinite values')
    return array.reshape(rows, cols)


def _positive_int(d: dict, key: str) -> int:
    """
    Read a required positive integer field.

    Parameters
    ----------
    d : dict
        Calibration dictionary.
    key : str
        Field name.

    Returns
    -------
    int
        The value.

    Raises
    ------
    ValueError
        If missing, not an integer or not positive.

    """
    if key not in d:
        raise ValueError(f'{key}: missing (the image size is required)')
    value = d[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value != int(value) or value <= 0:
        raise ValueError(f'{key}: must be a positive integer, got {value!r}')
    return int(value)


def _image_size(d: dict) -> tuple[int, int]:
    """
    Read ``image_width`` and ``image_height`` of a calibration mapping.

    Parameters
    ----------
    d : dict
        Calibration dictionary (parsed YAML).

    Returns
    -------
    tuple of int
        ``(width, height)`` in pixels.

    Raises
    ------
    ValueError
        If ``d`` is not a mapping, or a size is missing or not a positive integer.

    """
    if not isinstance(d, dict):
        raise ValueError('calibration: expected a YAML mapping at the top level')
    return _positive_int(d, 'image_width'), _positive_int(d, 'image_height')


def intrinsics_from_dict(d: dict) -> Intrinsics:
    """
    Read the intrinsic part of a calibration dictionary.

    Parameters
    ----------
    d : dict
        Parsed YAML with ``image_width``, ``image_height``, ``camera_matrix``
        and optionally ``distortion_model``, ``distortion_coefficients``,
        ``camera_name``.

    Returns
    -------
    Intrinsics
        The validated intrinsics.

    Raises
    ------
    ValueError
        Naming the field that is missing or inconsistent.

    """
    width, height = _image_size(d)
    if 'camera_matrix' not in d:
        raise ValueError('camera_matrix: missing')
    K = _matrix_field(d, 'camera_matrix', 3, 3)
    validate_camera_matrix(K)
    model = d.get('distortion_model') or 'plumb_bob'
    dist = _dist_field(d, model)
    return Intrinsics(K, dist, model, width, height, str(d.get('camera_name') or ''))


def _dist_field(d: dict, model: str) -> np.ndarray:
    """
    Read ``distortion_coefficients`` of the given model.

    Parameters
    ----------
    d : dict
        Calibration dictionary.
    model : str
        Distortion model name.

    Returns
    -------
    numpy.ndarray
        Coefficients (zeros when absent).

    Raises
    ------
    ValueError
        On an unknown model or a wrong number of coefficients.

    """
    block = d.get('distortion_coefficients')
    if isinstance(block, dict):
        block = block.get('data')
    return np.array(validate_distortion(block, model))


def _ground_points_field(d: dict) -> tuple:
    """
    Read ``ground_points`` as pixel and road arrays.

    Parameters
    ----------
    d : dict
        Calibration dictionary.

    Returns
    -------
    tuple
        ``(pixels, world)``, ``(N, 2)`` arrays, or ``(None, None)`` if absent.

    Raises
    ------
    ValueError
        If an entry is malformed or a road point has z != 0.

    """
    entries = d.get('ground_points')
    if entries is None:
        return None, None
    if not isinstance(entries, list):
        raise ValueError('ground_points: expected a list of {pixel: [u, v], world: [x, y]}')
    pixels, world = [], []
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict) or 'pixel' not in entry or 'world' not in entry:
            raise ValueError(f'ground_points[{i}]: expected {{pixel: [u, v], world: [x, y]}}')
        try:
            pixel = np.array(entry['pixel'], dtype=np.float64).ravel()
            point = np.array(entry['world'], dtype=np.float64).ravel()
        except (TypeError, ValueError) as err:
            raise ValueError(f'ground_points[{i}]: not numeric ({err})') from err
        if pixel.size != 2:
            raise ValueError(f'ground_points[{i}].pixel: expected [u, v], got {entry["pixel"]}')
        if point.size == 3 and point[2] == 0.0:
            point = point[:2]
        if point.size != 2:
            raise ValueError(f'ground_points[{i}].world: expected [x, y] on the road '
                             f'(z = 0), got {entry["world"]}')
        pixels.append(pixel)
        world.append(point)
    return np.array(pixels).reshape(-1, 2), np.array(world).reshape(-1, 2)


def _reference_field(d: dict) -> ReferenceDistance | None:
    """
    Read ``reference_distance``.

    Parameters
    ----------
    d : dict
        Calibration dictionary.

    Returns
    -------
    ReferenceDistance or None
        The reference, or None if absent.

    Raises
    ------
    ValueError
        On malformed pixels, equal pixels, or a distance that is not positive.

    """
    block = d.get('reference_distance')
    if block is None:
        return None
    if not isinstance(block, dict) or 'pixels' not in block or 'meters' not in block:
        raise ValueError('reference_distance: expected {pixels: [[u1, v1], [u2, v2]], '
                         'meters: distance}')
    pixels = _matrix_field(block, 'pixels', 2, 2, 'reference_distance.pixels')
    try:
        meters = float(block['meters'])
    except (TypeError, ValueError) as err:
        raise ValueError(f'reference_distance.meters: not a number ({err})') from err
    if not np.isfinite(meters) or meters <= 0.0:
        raise ValueError(f'reference_distance.meters: must be positive and finite, '
                         f'got {meters}')
    if np.allclose(pixels[0], pixels[1]):
        raise ValueError('reference_distance.pixels: the two pixels are the same point')
    return ReferenceDistance(pixels, meters)


def _self_calibration_field(d: dict) -> dict | None:
    """
    Read the optional ``self_calibration`` block.

    Parameters
    ----------
    d : dict
        Calibration dictionary.

    Returns
    -------
    dict or None
        The block as read, or None if absent.

    Raises
    ------
    ValueError
        If it is not a mapping, its ``method`` is unknown, or ``method:
        auto`` comes without ``extrinsics``.

    """
    block = d.get('self_calibration')
    if block is None:
        return None
    if not isinstance(block, dict):
        raise ValueError('self_calibration: expected a mapping {method: ground_points|auto, '
                         '...}')
    method = block.get('method')
    if method not in SELF_CALIBRATION_METHODS:
        raise ValueError(f'self_calibration.method: must be one of '
                         f'{", ".join(SELF_CALIBRATION_METHODS)}, got {method!r}')
    if d.get('extrinsics') is None or 'camera_matrix' not in d:
        raise ValueError('self_calibration: describes a camera found without a chessboard, '
                         'but the file has no camera_matrix and extrinsics')
    return dict(block)


def _check_camera_sees_road(camera: CameraModel, field_name: str) -> None:
    """
    Refuse a pose with the camera on or below the road, or facing away from it.

    Parameters
    ----------
    camera : CameraModel
        The camera to check.
    field_name : str
        Field named in the message.

    Raises
    ------
    ValueError
        If ``C_z <= 0`` or no sampled image pixel sees the road plane.

    """
    cz = camera.camera_center[2]
    if cz <= 0.0:
        raise ValueError(f'{field_name}: the camera is at z = {cz:.3f} m, below or inside '
                         f'the road plane (z up; the camera must be above the road, z > 0)')
    u, v = np.meshgrid(_VIEW_SAMPLES * (camera.width - 1), _VIEW_SAMPLES * (camera.height - 1))
    x, _ = camera.image_to_road(u, v)
    if not np.any(np.isfinite(x)):
        raise ValueError(f'{field_name}: the road plane is behind the camera (no pixel of '
                         f'the image sees the road)')


def calibration_from_dict(d: dict) -> Calibration:
    """
    Build a calibration from a parsed calibration file.

    Parameters
    ----------
    d : dict
        The file's content (see the module docstring and ``DESIGN.md``).

    Returns
    -------
    Calibration
        The validated calibration with its mapping.

    Raises
    ------
    ValueError
        If the road plane cannot be located or a field is inconsistent; the
        message starts with the field's name.

    """
    width, height = _image_size(d)
    name = str(d.get('camera_name') or '')
    intrinsics = intrinsics_from_dict(d) if 'camera_matrix' in d else None
    pixels, world = _ground_points_field(d)
    reference = _reference_field(d)
    extrinsics = d.get('extrinsics')
    self_calibration = _self_calibration_field(d)

    camera = None
    homography = None
    errors = None
    if extrinsics is not None:
        if intrinsics is None:
            raise ValueError('extrinsics: given without camera_matrix; the full model '
                             'needs the intrinsics')
        if not isinstance(extrinsics, dict) or 'rotation' not in extrinsics \
                or 'translation' not in extrinsics:
            raise ValueError('extrinsics: expected {rotation: {rows: 3, cols: 3, data}, '
                             'translation: [tx, ty, tz]}')
        R = _matrix_field(extrinsics, 'rotation', 3, 3, 'extrinsics.rotation')
        t = _matrix_field(extrinsics, 'translation', 3, 1, 'extrinsics.translation').ravel()
        camera = _camera(intrinsics, R, t, 'extrinsics')
        mode = 'auto' if self_calibration is not None and \
            self_calibration['method'] == 'auto' else 'extrinsics'
        if pixels is not None:
            # Points given as well: report how well the pose explains them.
            u, v = camera.road_to_image(world[:, 0], world[:, 1])
            errors = np.hypot(u - pixels[:, 0], v - pixels[:, 1])
            if not np.all(np.isfinite(errors)):
                raise ValueError('ground_points: some road points are behind the camera '
                                 'given in extrinsics')
    elif pixels is not None:
        if intrinsics is not None:
            fit = solve_pose(pixels, world, intrinsics.camera_matrix, intrinsics.dist_coeffs)
            camera = _camera(intrinsics, fit.rotation, fit.translation, 'ground_points')
            errors = fit.errors_px
            mode = 'pose_from_points'
        else:
            if d.get('distortion_coefficients') is not None and \
                    np.any(_dist_field(d, d.get('distortion_model') or 'plumb_bob')):
                raise ValueError('distortion_coefficients: given without camera_matrix; '
                                 'distortion cannot be undone without the intrinsics')
            fit = fit_homography(pixels, world)
            homography = fit.homography
            errors = fit.errors_px
            mode = 'homography'
    else:
        raise ValueError('calibration: cannot locate the road plane; give extrinsics (with '
                         'camera_matrix) or at least 4 ground_points')

    base = camera if camera is not None else HomographyMapping(homography, width, height)
    scale = 1.0
    mapping = base
    if reference is not None:
        x, y = base.image_to_road(reference.pixels[:, 0], reference.pixels[:, 1])
        if not np.all(np.isfinite(x)):
            raise ValueError('reference_distance.pixels: a pixel does not map to the road '
                             '(it is above the horizon)')
        # Eq. 5.1: ctod = d_manual / d_calculated.
        d_calculated = float(np.hypot(x[1] - x[0], y[1] - y[0]))
        if d_calculated <= 1e-12:
            raise ValueError('reference_distance.pixels: the two pixels map to the same '
                             'road point')
        scale = reference.meters / d_calculated
        mapping = ScaledMapping(base, scale)
    rms = None if errors is None else float(np.sqrt(np.mean(errors ** 2)))
    return Calibration(mapping=mapping, camera=camera, mode=mode, reprojection_error_px=rms,
                       scale=scale, width=width, height=height, camera_name=name,
                       intrinsics=intrinsics, ground_pixels=pixels, ground_world=world,
                       point_errors_px=errors, reference=reference, homography=homography,
                       extrinsics_given=extrinsics is not None,
                       self_calibration=self_calibration)


def ground_calibration_dict(pixels: Any, world: Any, *,
                            intrinsics: Intrinsics | None = None,
                            size: tuple[int, int] | None = None,
                            reference: dict | None = None,
                            camera_name: str | None = None,
                            self_calibrate: bool = True,
                            noise_px: float | None = None) -> tuple[dict, str | None]:
    """
    Return the calibration file's content solved from ground points, and why f is unknown.

    With ``intrinsics`` the file holds them and the points (the pose is
    solved on loading, ``pose_from_points``). Without them, and with
    ``self_calibrate``, the focal length and the pose are solved from the
    points' homography (principal point at the image centre, square pixels;
    :func:`vspeed_ros.core.camera.self_calibration.self_calibrate`) and written as
    intrinsics, extrinsics and a ``self_calibration`` block; where the view
    leaves the focal length unobservable (a near top-down view), or without
    ``self_calibrate``, the file is a plane homography.

    Parameters
    ----------
    pixels, world : array_like
        ``(N, 2)`` pixels ``(u, v)`` and road points ``(x, y)`` in metres.
    intrinsics : Intrinsics, optional
        Camera intrinsics; the image size is theirs.
    size : tuple of int, optional
        ``(width, height)`` of the image; required without ``intrinsics``.
    reference : dict, optional
        A ``reference_distance`` block.
    camera_name : str, optional
        ``camera_name`` written to the file.
    self_calibrate : bool
        Solve the focal length without intrinsics (False: a plane homography).
    noise_px : float, optional
        Pixel noise the self-calibration's uncertainties assume.

    Returns
    -------
    tuple
        ``(content, unobservable)``: the dict :func:`calibration_from_dict`
        loads, and the reason the focal length was not solved (None when it
        was, or was not asked for).

    Raises
    ------
    ValueError
        Naming the field: malformed points or no image size.

    """
    # Imported here: self_calibration's fit is a layer above the file format.
    from vspeed_ros.core.camera.self_calibration import (DEFAULT_NOISE_PX, self_calibrate as solve,
                                                         self_calibration_block)
    unobservable = None
    if intrinsics is not None:
        d = intrinsics_to_dict(intrinsics)
    elif size is not None:
        d = {'image_width': size[0], 'image_height': size[1]}
    else:
        raise ValueError('image_width/image_height: the image size is needed without '
                         'the intrinsics')
    if camera_name:
        d['camera_name'] = camera_name
    px, wd = (np.asarray(a, dtype=np.float64) for a in (pixels, world))
    px, wd = (a.reshape(0, 2) if a.size == 0 else a for a in (px, wd))
    if px.ndim != 2 or wd.ndim != 2 or len(px) != len(wd):
        raise ValueError(f'ground_points: expected (N, 2) pixels and (N, 2) road points, '
                         f'got shapes {px.shape} and {wd.shape}')
    if intrinsics is None and self_calibrate:
        width, height = size
        fit = solve(px, wd, width, height,
                    noise_px=DEFAULT_NOISE_PX if noise_px is None else noise_px)
        if fit.observable:
            d.update(intrinsics_to_dict(Intrinsics(fit.camera_matrix, np.zeros(5), 'plumb_bob',
                                                   width, height, camera_name or '')))
            if not camera_name:
                d.pop('camera_name', None)
            d['extrinsics'] = {'rotation': {'rows': 3, 'cols': 3,
                                            'data': [float(v) for v in fit.rotation.ravel()]},
                               'translation': [float(v) for v in fit.translation]}
            d['self_calibration'] = self_calibration_block(fit)
        else:
            unobservable = fit.reason
    d['ground_points'] = [{'pixel': p.tolist(), 'world': w.tolist()} for p, w in zip(px, wd)]
    if reference is not None:
        d['reference_distance'] = reference
    return d, unobservable


def solve_ground_calibration(pixels: Any, world: Any, *,
                             intrinsics: Intrinsics | None = None,
                             size: tuple[int, int] | None = None,
                             reference: dict | None = None,
                             camera_name: str | None = None,
                             self_calibrate: bool = True) -> Calibration:
    """
    Solve the road calibration from ground points: what ``calibrate road`` computes.

    This is the one solving entry point of ``calibrate road`` and ``calibrate
    page``: with ``intrinsics`` the camera pose is solved
    (``pose_from_points``), without them the focal length and the pose
    (:func:`ground_calibration_dict`), or a plane homography where the view
    leaves the focal length unobservable; an
    optional reference distance then rescales road coordinates by ``ctod``
    (eq. 5.1). The result saves, with :func:`save_calibration`, to the file of
    ``DESIGN.md``.

    Parameters
    ----------
    pixels : array_like
        ``(N, 2)`` observed pixels ``(u, v)``.
    world : array_like
        ``(N, 2)`` road points ``(x, y)`` in metres.
    intrinsics : Intrinsics, optional
        Camera intrinsics; the image size is theirs.
    size : tuple of int, optional
        ``(width, height)`` of the image; required without ``intrinsics``.
    reference : dict, optional
        A ``reference_distance`` block, ``{'pixels': [[u1, v1], [u2, v2]],
        'meters': d}``.
    camera_name : str, optional
        ``camera_name`` written to the file (default: that of the intrinsics).
    self_calibrate : bool
        Solve the focal length without intrinsics (False: a plane homography).

    Returns
    -------
    Calibration
        The solved calibration (its ``ground_pixels``, ``point_errors_px``...).

    Raises
    ------
    ValueError
        Naming the field: too few or degenerate points, no pose in front of
        the camera, a bad reference, or no image size.

    """
    d, _ = ground_calibration_dict(pixels, world, intrinsics=intrinsics, size=size,
                                   reference=reference, camera_name=camera_name,
                                   self_calibrate=self_calibrate)
    return calibration_from_dict(d)


def _camera(intrinsics: Intrinsics, R: np.ndarray, t: np.ndarray,
            field_name: str) -> CameraModel:
    """
    Build and check a camera model from intrinsics and a pose.

    Parameters
    ----------
    intrinsics : Intrinsics
        Validated intrinsics.
    R, t : numpy.ndarray
        Rotation and translation (road to optical frame).
    field_name : str
        Field named in error messages.

    Returns
    -------
    CameraModel
        The camera.

    Raises
    ------
    ValueError
        If ``R`` is not a rotation, or the camera does not see the road.

    """
    try:
        camera = CameraModel(intrinsics.camera_matrix, intrinsics.dist_coeffs, R, t,
                             intrinsics.width, intrinsics.height,
                             distortion_model=intrinsics.distortion_model)
    except ValueError as err:
        message = str(err)
        if not message.startswith(field_name):
            message = f'{field_name}: {message}'
        raise ValueError(message) from err
    _check_camera_sees_road(camera, field_name)
    return camera


# ------------------------------------------------------------------------ writing
def _matrix_block(matrix: np.ndarray) -> dict:
    """
    Format a matrix as a ROS ``{rows, cols, data}`` block.

    Parameters
    ----------
    matrix : numpy.ndarray
        2-D array.

    Returns
    -------
    dict
        The block with plain Python floats.

    """
    m = np.atleast_2d(np.asarray(matrix, dtype=np.float64))
    return {'rows': int(m.shape[0]), 'cols': int(m.shape[1]),
            'data': [float(v) for v in m.ravel()]}


def intrinsics_to_dict(intrinsics: Intrinsics) -> dict:
    """
    Return intrinsics as a ROS camera_calibration dictionary.

    Parameters
    ----------
    intrinsics : Intrinsics
        The intrinsics.

    Returns
    -------
    dict
        ``image_width`` ... ``projection_matrix`` (``P = [K | 0]``,
        ``rectification_matrix = I``), readable by the ROS tools.

    """
    K = np.asarray(intrinsics.camera_matrix, dtype=np.float64)
    return {
        'image_width': int(intrinsics.width),
        'image_height': int(intrinsics.height),
        'camera_name': intrinsics.camera_name or 'camera',
        'camera_matrix': _matrix_block(K),
        'distortion_model': intrinsics.distortion_model,
        'distortion_coefficients': _matrix_block(np.asarray(intrinsics.dist_coeffs)[None, :]),
        'rectification_matrix': _matrix_block(np.eye(3)),
        'projection_matrix': _matrix_block(np.column_stack([K, np.zeros(3)])),
    }


def calibration_to_dict(cal: Calibration) -> dict:
    """
    Return a calibration as a dictionary in the file schema.

    The blocks the calibration was built from are written (a pose solved from
    ground points is re-solved on loading, so its mode is kept).

    Parameters
    ----------
    cal : Calibration
        The calibration.

    Returns
    -------
    dict
        Ready for ``yaml.safe_dump``.

    """
    if cal.intrinsics is not None:
        d = intrinsics_to_dict(cal.intrinsics)
        if not cal.camera_name:
            d.pop('camera_name')
    else:
        d = {'image_width': int(cal.width), 'image_height': int(cal.height)}
    if cal.camera_name:
        d['camera_name'] = cal.camera_name
    if cal.mode in ('extrinsics', 'auto') and cal.camera is not None:
        d['extrinsics'] = {'rotation': _matrix_block(cal.camera.R),
                           'translation': [float(v) for v in cal.camera.t]}
    if cal.ground_pixels is not None:
        d['ground_points'] = [{'pixel': [float(p[0]), float(p[1])],
                               'world': [float(w[0]), float(w[1])]}
                              for p, w in zip(cal.ground_pixels, cal.ground_world)]
    if cal.reference is not None:
        d['reference_distance'] = {'pixels': [[float(v) for v in p]
                                              for p in cal.reference.pixels],
                                   'meters': float(cal.reference.meters)}
    if cal.self_calibration is not None:
        d['self_calibration'] = cal.self_calibration
    return d


def _dump(d: dict, path: str | Path) -> None:
    """
    Write a dictionary as YAML (leaf lists in flow style).

    Parameters
    ----------
    d : dict
        Content.
    path : str or pathlib.Path
        Output file.

    """
    Path(path).write_text(yaml.safe_dump(d, sort_keys=False, default_flow_style=None))


def save_calibration(cal: Calibration, path: str | Path) -> None:
    """
    Write a calibration file.

    Parameters
    ----------
    cal : Calibration
        The calibration.
    path : str or pathlib.Path
        Output YAML file.

    """
    _dump(calibration_to_dict(cal), path)


def save_intrinsics(intrinsics: Intrinsics, path: str | Path) -> None:
    """
    Write an intrinsics file that the ROS camera_calibration tools can read.

    Parameters
    ----------
    intrinsics : Intrinsics
        The intrinsics.
    path : str or pathlib.Path
        Output YAML file.

    """
    _dump(intrinsics_to_dict(intrinsics), path)


def _load_file(path: str | Path, parse: Callable[[dict], Any]) -> Any:
    """
    Read a YAML calibration file and build an object from its mapping.

    Parameters
    ----------
    path : str or pathlib.Path
        Input file.
    parse : callable
        ``calibration_from_dict`` or ``intrinsics_from_dict``.

    Returns
    -------
    object
        What ``parse`` returns.

    Raises
    ------
    ValueError
        If the file cannot be read or parsed, or ``parse`` refuses it; the
        message names the file.

    """
    d = load_yaml_file(path, 'calibration file')
    try:
        return parse(d)
    except ValueError as err:
        raise ValueError(f'{path}: {err}') from err


def load_calibration(path: str | Path) -> Calibration:
    """
    Load and validate a calibration file.

    Parameters
    ----------
    path : str or pathlib.Path
        YAML calibration file.

    Returns
    -------
    Calibration
        The calibration.

    Raises
    ------
    ValueError
        If the file cannot be read or is refused; the message names the
        file and the field.

    """
    return _load_file(path, calibration_from_dict)


def load_intrinsics(path: str | Path) -> Intrinsics:
    """
    Load the intrinsics of a (ROS camera_calibration or vspeed_ros) file.

    Parameters
    ----------
    path : str or pathlib.Path
        YAML file.

    Returns
    -------
    Intrinsics
        The intrinsics.

    Raises
    ------
    ValueError
        If the file cannot be read or its intrinsics are invalid.

    """
    return _load_file(path, intrinsics_from_dict)


def check_image_size(cal: Calibration, width: int, height: int) -> None:
    """
    Refuse a calibration made for another image size.

    Parameters
    ----------
    cal : Calibration
        The calibration.
    width, height : int
        Size of the frames it is applied to.

    Raises
    ------
    ValueError
        If the sizes differ.

    """
    if (int(width), int(height)) != (cal.width, cal.height):
        raise ValueError(f'image_width/image_height: the calibration is for '
                         f'{cal.width}x{cal.height} images, the frames are {width}x{height}')
