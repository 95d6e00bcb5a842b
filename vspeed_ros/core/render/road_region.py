"""
The road region of a rendered scene as an image polygon (``blobs.roi``).

A pixel belongs to the road region when its ray passes through the volume a
vehicle can fill: the carriageway (lanes, median and shoulders, plus a
margin) along the rendered road, from the road plane z = 0 up to a vehicle
height. The ray is sampled on a few planes z = h between the two, each mapped
with the camera's ``image_to_road`` (distortion undone), the pixels inside
the carriageway on any plane are kept, and the region's outer contour
(:func:`cv2.findContours`, simplified by :func:`cv2.approxPolyDP`) is the
polygon, clipped to the image by construction.
"""

import cv2
import numpy as np
from vspeed_ros.core.camera.camera import CameraModel
from vspeed_ros.core.render.scene import Scene
import yaml

#: Planes sampled between the road and the top of the tallest vehicle.
_N_PLANES = 5


def road_region_mask(scene: Scene, camera: CameraModel, *, height_m: float = 4.0,
                     margin_m: float = 1.0) -> np.ndarray:
    """
    Rasterise the road region of a scene.

    Parameters
    ----------
    scene : Scene
        The scene.
    camera : CameraModel
        Its camera.
    height_m : float
        Top of the region above the road (the tallest vehicle), metres.
    margin_m : float
        Extra width beyond each shoulder, metres.

    Returns
    -------
    numpy.ndarray
        ``(height, width)`` uint8 mask, 255 inside.

    Raises
    ------
    ValueError
        On a negative height or margin.

    """
    if not height_m >= 0.0 or not margin_m >= 0.0:
        raise ValueError(f'road region: height_m and margin_m must be >= 0, got '
                         f'{height_m}, {margin_m}')
    road = scene.road
    # Carriageway: -(forward half width + shoulder) <= y <= backward half width + shoulder.
    y_min = -(road.half_width_forward + road.shoulder + margin_m)
    y_max = road.half_width_backward + road.shoulder + margin_m
    x_min, x_max = road.x_range
    v, u = np.mgrid[0:scene.height, 0:scene.width].astype(np.float64)
    inside = np.zeros(u.shape, bool)
    for h in np.linspace(0.0, height_m, _N_PLANES):
        x, y = camera.image_to_road(u, v, h)
        with np.errstate(invalid='ignore'):
            inside |= (x >= x_min) & (x <= x_max) & (y >= y_min) & (y <= y_max)
    return np.where(inside, np.uint8(255), np.uint8(0))


def road_polygon(scene: Scene, camera: CameraModel, *, height_m: float = 4.0,
                 margin_m: float = 1.0, tolerance_px: float = 1.0) -> list[float]:
    """
    Return the road region as a polygon ``[u1, v1, u2, v2, ...]``.

    Parameters
    ----------
    scene : Scene
        The scene.
    camera : CameraModel
        Its camera.
    height_m, margin_m : float
        See :func:`road_region_mask`.
    tolerance_px : float
        Largest distance of the polygon from the region's outline, pixels.

    Returns
    -------
    list of float
        The largest region's outer contour (>= 3 points), pixels.

    Raises
    ------
    ValueError
        If the camera sees no road.

    """
    mask = road_region_mask(scene, camera, height_m=height_m, margin_m=margin_m)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        raise ValueError(f'scene {scene.name!r}: the camera does not see the road')
    outline = max(contours, key=cv2.contourArea)
    polygon = cv2.approxPolyDP(outline, tolerance_px, True).reshape(-1, 2)
    if len(polygon) < 3:
        raise ValueError(f'scene {scene.name!r}: the road region is degenerate')
    return [float(c) for c in polygon.ravel()]


def roi_params_text(polygon: list[float]) -> str:
    """
    Write a ROS 2 parameter file that sets ``blobs.roi`` for every node.

    Parameters
    ----------
    polygon : list of float
        ``[u1, v1, u2, v2, ...]``.

    Returns
    -------
    str
        YAML text (``/**: ros__parameters: blobs: roi: [...]``).

    """
    document = {'/**': {'ros__parameters': {'blobs': {'roi': [float(c) for c in polygon]}}}}
    return yaml.safe_dump(document, default_flow_style=None, width=99)
