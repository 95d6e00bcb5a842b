"""
The exact calibration of a rendered scene, in the calibration-file schema.

Three variants (``DESIGN.md`` schema, readable by
:func:`vspeed_ros.core.camera.calibration.load_calibration`):

* ``extrinsics``: intrinsics, distortion and the pose ``x_cam = R x_road + t``;
* ``points``: intrinsics and distortion with ground points (the pose is
  solved from them on loading);
* ``homography``: ground points alone (a distortion-free plane homography,
  exact only when the scene has no lens distortion).

Ground points are road points at whole centimetres (of the scene's scale)
spread over the road part of the image; their pixels are their exact
projections, written with full float precision.
"""

import numpy as np

from vspeed_ros.core.camera.camera import CameraModel
from vspeed_ros.core.render.scene import Scene

VARIANTS = ('extrinsics', 'points', 'homography')


def _matrix(values: np.ndarray) -> dict:
    """
    Write a matrix as a ``{rows, cols, data}`` block (row-major).

    Parameters
    ----------
    values : numpy.ndarray
        2-D array.

    Returns
    -------
    dict
        The block.

    """
    array = np.atleast_2d(np.asarray(values, dtype=np.float64))
    return {'rows': int(array.shape[0]), 'cols': int(array.shape[1]),
            'data': [float(v) for v in array.ravel()]}


def ground_points(scene: Scene, camera: CameraModel, count: int = 12) -> list:
    """
    Road points in view and their exact pixels.

    A 4 x 4 grid of pixels over the part of the image below the horizon is
    mapped to the road, each road point rounded to a round grid (1 cm for
    metre-sized scenes, 1 mm for the toy track) and projected back.

    Parameters
    ----------
    scene : Scene
        The scene.
    camera : CameraModel
        Its camera.
    count : int
        Largest number of points returned.

    Returns
    -------
    list of dict
        ``{'pixel': [u, v], 'world': [x, y]}``.

    Raises
    ------
    ValueError
        If fewer than 4 points are in view.

    """
    width, height = scene.width, scene.height
    v_all = np.linspace(0.0, height - 1.0, 200)
    u_mid = np.full_like(v_all, 0.5 * (width - 1))
    x_all, _ = camera.image_to_road(u_mid, v_all)
    ground_rows = v_all[np.isfinite(x_all)]
    if ground_rows.size == 0:
        raise ValueError(f'scene {scene.name!r}: the camera does not see the road')
    top = max(ground_rows.min() + 0.15 * height, 0.3 * height)
    us = np.linspace(0.1, 0.9, 4) * (width - 1)
    vs = np.linspace(top, 0.92 * (height - 1), 4)
    u, v = np.meshgrid(us, vs)
    x, y = camera.image_to_road(u.ravel(), v.ravel())
    keep = np.isfinite(x)
    step = 0.001 if scene.road.lane_width < 1.0 else 0.01
    # Round road coordinates, as surveyed marks would be, then project exactly.
    world = np.column_stack([np.round(x[keep] / step) * step, np.round(y[keep] / step) * step])
    pu, pv = camera.road_to_image(world[:, 0], world[:, 1])
    inside = (np.isfinite(pu) & (pu >= 0) & (pu <= width - 1)
              & (pv >= 0) & (pv <= height - 1))
    world, pixels = world[inside], np.column_stack([pu, pv])[inside]
    if len(world) < 4:
        raise ValueError(f'scene {scene.name!r}: only {len(world)} ground points in view '
                         f'(need 4)')
    return [{'pixel': [float(p[0]), float(p[1])],
             'world': [round(float(w[0]), 6), round(float(w[1]), 6)]}
            for p, w in zip(pixels[:count], world[:count])]


def calibration_dict(scene: Scene, camera: CameraModel, variant: str = 'extrinsics') -> dict:
    """
    Build the scene's calibration file content.

    Parameters
    ----------
    scene : Scene
        The scene.
    camera : CameraModel
        Its camera (:func:`~.render.scene_camera`).
    variant : str
        ``'extrinsics'``, ``'points'`` or ``'homography'``.

    Returns
    -------
    dict
        Ready for ``yaml.safe_dump``.

    Raises
    ------
    ValueError
        On an unknown variant.

    """
    if variant not in VARIANTS:
        raise ValueError(f'variant: must be one of {VARIANTS}, got {variant!r}')
    d = {'image_width': scene.width, 'image_height': scene.height,
         'camera_name': f'sim_{scene.name}'}
    if variant != 'homography':
        d['camera_matrix'] = _matrix(camera.K)
        d['distortion_model'] = camera.distortion_model
        d['distortion_coefficients'] = _matrix(camera.dist[None, :])
    if variant == 'extrinsics':
        d['extrinsics'] = {'rotation': _matrix(camera.R),
                           'translation': [float(v) for v in camera.t]}
    else:
        d['ground_points'] = ground_points(scene, camera)
    return d
