"""
Rasterisation: the road by inverse mapping, vehicles as projected convex faces.

All drawing is done on a canvas ``S`` times the image resolution. Canvas pixel
``j`` (centre) sits at image coordinate ``u = (j + 0.5) / S - 0.5``, so an
``S x S`` area average (``cv2.resize(..., INTER_AREA)``) gives the image with
OpenCV's pixel-centre convention and sub-pixel positions are kept.

* Road: for every canvas pixel, ``CameraModel.image_to_road`` gives the road
  point it sees (lens distortion included), whose texel is looked up with
  ``cv2.remap``; rays above the horizon see the sky, distant ground fades into
  it (``f = 1 - exp(-d / D)``). The camera is fixed, so this is done once.
* Vehicles: box corners and decals are projected with ``CameraModel.project``
  and filled with ``cv2.fillConvexPoly`` at 1/16 canvas-pixel precision
  (``shift = 4``), faces turned away from the camera culled, boxes and
  vehicles in painter's order (far first). Faces are Lambert-shaded,
  ``c (a + (1 - a) max(0, n . s))``, and each vehicle casts the shadow of its
  boxes along the sun direction ``s`` onto ``z = 0``.
"""

from dataclasses import dataclass
import math

import cv2
import numpy as np

from vspeed_ros.core.camera.camera import CameraModel
from vspeed_ros.core.render.scene import RoadSpec, SunSpec, VehicleSpec
from vspeed_ros.core.render.textures import texel_coordinates
from vspeed_ros.core.render.vehicles import (
    box_corners, face_normal, face_quad, FACES, rotate_to_road, to_road, vehicle_boxes,
    VehicleState)

#: Sky colour (BGR).
SKY = (215, 200, 185)
#: Fixed-point bits of the polygon coordinates given to OpenCV.
SHIFT = 4
#: Vehicles closer than this to the camera plane (metres) are not drawn.
NEAR_M = 0.05


def canvas_coordinates(uv: np.ndarray, supersample: int) -> np.ndarray:
    """
    Image pixel coordinates to canvas coordinates, ``j = (u + 0.5) S - 0.5``.

    Parameters
    ----------
    uv : numpy.ndarray
        ``(..., 2)`` image coordinates.
    supersample : int
        Canvas scale ``S``.

    Returns
    -------
    numpy.ndarray
        Canvas coordinates, same shape.

    """
    return (uv + 0.5) * supersample - 0.5


def render_background(camera: CameraModel, road: RoadSpec, texture: np.ndarray,
                      supersample: int) -> np.ndarray:
    """
    Render the empty road (no vehicles) on the supersampled canvas.

    Parameters
    ----------
    camera : CameraModel
        The camera.
    road : RoadSpec
        The road (texture placement).
    texture : numpy.ndarray
        Road texture from :func:`~.textures.road_texture`.
    supersample : int
        Canvas scale ``S``.

    Returns
    -------
    numpy.ndarray
        ``(S H, S W, 3)`` uint8 canvas.

    """
    S = supersample
    width, height = camera.width * S, camera.height * S
    # Image coordinate of each canvas pixel centre: u = (j + 0.5) / S - 0.5.
    u = ((np.arange(width) + 0.5) / S - 0.5)[None, :]
    v = ((np.arange(height) + 0.5) / S - 0.5)[:, None]
    u, v = np.broadcast_arrays(u, v)
    x, y = camera.image_to_road(u, v)
    ground = np.isfinite(x)
    col, row = texel_coordinates(road, np.where(ground, x, road.x_range[0]),
                                 np.where(ground, y, 0.0))
    image = cv2.remap(texture, col, row, cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REFLECT_101).astype(np.float32)
    # Aerial perspective: f = 1 - exp(-d / D), D = 40 camera heights.
    center = camera.camera_center
    with np.errstate(invalid='ignore'):
        distance = np.sqrt((x - center[0]) ** 2 + (y - center[1]) ** 2 + center[2] ** 2)
    fog = np.where(ground, 1.0 - np.exp(-distance / (40.0 * center[2])), 1.0)
    fog = fog.astype(np.float32)[:, :, None]
    image = image * (1.0 - fog) + np.asarray(SKY, dtype=np.float32) * fog
    return np.clip(image + 0.5, 0, 255).astype(np.uint8)


def fold_radius2(dist_coeffs: np.ndarray) -> float:
    """
    Largest squared normalised radius where the radial distortion is monotonic.

    Beyond it ``r (1 + k1 r^2 + k2 r^4 + k3 r^6)`` folds back and far-away
    points would be drawn inside the image; vehicles reaching past it are
    not drawn.

    Parameters
    ----------
    dist_coeffs : numpy.ndarray
        ``plumb_bob`` coefficients ``(k1, k2, p1, p2, k3)``.

    Returns
    -------
    float
        ``0.9^2`` times the squared fold radius, at most 100.

    """
    k1, k2, k3 = dist_coeffs[0], dist_coeffs[1], dist_coeffs[4]
    r = np.linspace(1e-3, 10.0, 20000)
    r2 = r * r
    # d/dr [r (1 + k1 r^2 + k2 r^4 + k3 r^6)] = 1 + 3 k1 r^2 + 5 k2 r^4 + 7 k3 r^6.
    slope = 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 ** 2 + 7.0 * k3 * r2 ** 3
    bad = np.nonzero(slope <= 0.0)[0]
    if bad.size == 0:
        return 100.0
    return float((0.9 * r[bad[0]]) ** 2)


@dataclass(frozen=True)
class VehicleGeometry:
    """
    A vehicle model flattened for projection: points and polygons.

    Attributes
    ----------
    points : numpy.ndarray
        ``(N, 3)`` vehicle-frame points: all box corners first, then four
        points per polygon.
    n_corners : int
        Number of box corners at the start of ``points``.
    polygons : tuple
        ``(box_index, face, start, color)`` in drawing order within a box:
        each face then its decals; ``start`` indexes ``points``.
    box_centers : numpy.ndarray
        ``(B, 3)`` box centres, vehicle frame.
    face_centers : dict
        ``(box_index, face) -> (3,)`` face centre, vehicle frame.

    """

    points: np.ndarray
    n_corners: int
    polygons: tuple
    box_centers: np.ndarray
    face_centers: dict


def vehicle_geometry(vehicle: VehicleSpec) -> VehicleGeometry:
    """
    Flatten a vehicle's boxes and decals into points and polygons.

    Parameters
    ----------
    vehicle : VehicleSpec
        The vehicle.

    Returns
    -------
    VehicleGeometry
        Its geometry.

    """
    boxes = vehicle_boxes(vehicle)
    points = [box_corners(box) for box in boxes]
    n_corners = 8 * len(boxes)
    polygons = []
    face_centers = {}
    start = n_corners
    for b, box in enumerate(boxes):
        for face in FACES:
            quad = face_quad(box, face)
            face_centers[(b, face)] = quad.mean(axis=0)
            entries = [(quad, box.color)] + [(face_quad(box, face, rect), color)
                                             for name, rect, color in box.decals
                                             if name == face]
            for quad_points, color in entries:
                points.append(quad_points)
                polygons.append((b, face, start, tuple(color)))
                start += 4
    centers = np.array([0.5 * (np.asarray(bx.lo) + np.asarray(bx.hi)) for bx in boxes])
    return VehicleGeometry(np.vstack(points), n_corners, tuple(polygons), centers, face_centers)


@dataclass(frozen=True)
class ProjectedVehicle:
    """
    One vehicle of one frame, projected and ready to draw.

    Attributes
    ----------
    vehicle : VehicleSpec
        The vehicle.
    state : VehicleState
        Its pose and speed.
    depth : float
        Distance from the camera to its centre, metres (painter's order).
    polygons : tuple
        ``((4, 2) image points, BGR color)`` in drawing order.
    hull : numpy.ndarray
        ``(K, 2)`` convex hull of the projected box corners (its silhouette),
        image pixels.
    shadow : numpy.ndarray or None
        ``(K, 2)`` cast shadow polygon in image pixels (None without sun shadow).

    """

    vehicle: VehicleSpec
    state: VehicleState
    depth: float
    polygons: tuple
    hull: np.ndarray
    shadow: np.ndarray | None


def project_vehicle(camera: CameraModel, geometry: VehicleGeometry, vehicle: VehicleSpec,
                    state: VehicleState, sun: SunSpec,
                    max_radius2: float) -> ProjectedVehicle | None:
    """
    Project a vehicle at a pose: visible faces, shading, silhouette, shadow.

    Parameters
    ----------
    camera : CameraModel
        The camera.
    geometry : VehicleGeometry
        The vehicle's geometry (:func:`vehicle_geometry`).
    vehicle : VehicleSpec
        The vehicle.
    state : VehicleState
        Its pose.
    sun : SunSpec
        Light direction and shading constants.
    max_radius2 : float
        Vehicles with a point beyond this squared normalised radius (or
        behind the camera) are not drawn (see :func:`fold_radius2`).

    Returns
    -------
    ProjectedVehicle or None
        None when the vehicle cannot be drawn (behind the camera, beyond the
        distortion fold, or entirely outside the image).

    """
    road_points = to_road(geometry.points, state)
    cam_points = road_points @ camera.R.T + camera.t
    z = cam_points[:, 2]
    if np.any(z <= NEAR_M):
        return None
    r2 = (cam_points[:, 0] ** 2 + cam_points[:, 1] ** 2) / (z * z)
    if np.any(r2 > max_radius2):
        return None
    image_points = camera.project(road_points)
    hull = cv2.convexHull(image_points[:geometry.n_corners].astype(np.float32)).reshape(-1, 2)
    lo, hi = hull.min(axis=0), hull.max(axis=0)
    if hi[0] < -1 or hi[1] < -1 or lo[0] > camera.width or lo[1] > camera.height:
        return None
    center = camera.camera_center
    sun_dir = np.asarray(sun.direction)
    # Boxes far to near; within a box the faces that look at the camera.
    box_centers = to_road(geometry.box_centers, state)
    box_order = np.argsort(-np.linalg.norm(box_centers - center, axis=1), kind='stable')
    visible = {}
    shade = {}
    for (b, face), face_center in geometry.face_centers.items():
        normal = rotate_to_road(face_normal(face), state)
        position = to_road(face_center[None, :], state)[0]
        visible[(b, face)] = float(normal @ (center - position)) > 0.0
        # Lambert: c (a + (1 - a) max(0, n . s)).
        shade[(b, face)] = sun.ambient + (1.0 - sun.ambient) * max(0.0, float(normal @ sun_dir))
    polygons = []
    for b in box_order:
        for box_index, face, start, color in geometry.polygons:
            if box_index != b or not visible[(b, face)]:
                continue
            k = shade[(b, face)]
            polygons.append((image_points[start:start + 4],
                             tuple(min(255.0, c * k) for c in color)))
    shadow = None
    if sun.shadow > 0.0:
        corners = road_points[:geometry.n_corners]
        # Shadow of P on z = 0 along s: P - (P_z / s_z) s.
        ground = corners - (corners[:, 2:3] / sun_dir[2]) * sun_dir[None, :]
        outline = cv2.convexHull(ground[:, :2].astype(np.float32)).reshape(-1, 2)
        shadow_3d = np.column_stack([outline.astype(np.float64), np.zeros(len(outline))])
        shadow_uv = camera.project(shadow_3d)
        if np.all(np.isfinite(shadow_uv)):
            shadow = shadow_uv
    depth = float(math.dist((state.x, state.y, 0.0), center))
    return ProjectedVehicle(vehicle, state, depth, tuple(polygons), hull, shadow)


def fixed_point(uv: np.ndarray, supersample: int, offset: tuple) -> np.ndarray:
    """
    Image points to fixed-point canvas coordinates of a region.

    Parameters
    ----------
    uv : numpy.ndarray
        ``(K, 2)`` image points.
    supersample : int
        Canvas scale.
    offset : tuple of int
        Canvas ``(x, y)`` of the region's top-left pixel.

    Returns
    -------
    numpy.ndarray
        ``(K, 2)`` int32 coordinates scaled by ``2^SHIFT``.

    """
    canvas = canvas_coordinates(uv, supersample) - np.asarray(offset, dtype=np.float64)
    # Keep far-off vertices inside int32 after the 2^SHIFT scaling.
    canvas = np.clip(canvas, -1e6, 1e6)
    return np.round(canvas * (1 << SHIFT)).astype(np.int32)


def draw_vehicles(canvas: np.ndarray, projected: list, supersample: int, offset: tuple,
                  shadow_strength: float) -> None:
    """
    Draw shadows, then vehicles far to near, onto a canvas region in place.

    Parameters
    ----------
    canvas : numpy.ndarray
        ``(h, w, 3)`` uint8 region of the supersampled canvas.
    projected : list of ProjectedVehicle
        The vehicles to draw.
    supersample : int
        Canvas scale.
    offset : tuple of int
        Canvas ``(x, y)`` of the region's top-left pixel.
    shadow_strength : float
        Fraction of light removed in shadow.

    """
    order = sorted(projected, key=lambda p: -p.depth)
    shadows = [p.shadow for p in order if p.shadow is not None]
    if shadows and shadow_strength > 0.0:
        mask = np.zeros(canvas.shape[:2], dtype=np.uint8)
        for shadow in shadows:
            cv2.fillConvexPoly(mask, fixed_point(shadow, supersample, offset), 1,
                               cv2.LINE_8, SHIFT)
        # Darken only the shadows' bounding box (the same bytes, less work).
        x, y, w, h = cv2.boundingRect(mask)
        if w > 0 and h > 0:
            part = canvas[y:y + h, x:x + w]
            darker = (part * (1.0 - shadow_strength)).astype(np.uint8)
            np.copyto(part, darker, where=mask[y:y + h, x:x + w, None].astype(bool))
    for item in order:
        for quad, color in item.polygons:
            cv2.fillConvexPoly(canvas, fixed_point(quad, supersample, offset), color,
                               cv2.LINE_8, SHIFT)


def draw_region(projected: list, supersample: int, canvas_shape: tuple) -> tuple | None:
    """
    Canvas region (aligned to ``S``) covering every vehicle and shadow.

    Parameters
    ----------
    projected : list of ProjectedVehicle
        The vehicles.
    supersample : int
        Canvas scale.
    canvas_shape : tuple of int
        ``(H S, W S)``.

    Returns
    -------
    tuple of int or None
        ``(x0, y0, x1, y1)`` canvas pixels, multiples of ``S``; None if empty.

    """
    if not projected:
        return None
    shadows = [p.shadow for p in projected if p.shadow is not None]
    outlines = [p.hull for p in projected] + shadows
    points = canvas_coordinates(np.vstack(outlines), supersample)
    S = supersample
    x0 = max(0, int(np.floor(points[:, 0].min() / S) - 1) * S)
    y0 = max(0, int(np.floor(points[:, 1].min() / S) - 1) * S)
    x1 = min(canvas_shape[1], int(np.ceil(points[:, 0].max() / S) + 2) * S)
    y1 = min(canvas_shape[0], int(np.ceil(points[:, 1].max() / S) + 2) * S)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1
