"""
Render a scene frame by frame, with its ground truth and image effects.

Frame ``k`` is the scene at ``t = k / fps``. The road is rendered once (the
camera is fixed); each frame copies it and redraws only the canvas region the
vehicles and their shadows cover. Effects follow, in the order a camera
applies them: motion blur (mean of sub-frame renders over the shutter
``[t - e/2, t + e/2]``, ``e = shutter / fps``), camera shake (a per-frame image
translation), global gain ``g(t) = 1 + A sin(2 pi t / T)``, additive Gaussian
noise, JPEG compression. Every random draw of frame ``k`` comes from a
generator seeded with ``(seed, k)``, so any frame renders the same alone or in
a sequence.
"""

from typing import Iterable, Iterator

import cv2
import numpy as np

from vspeed_ros.core.camera import CameraModel
from vspeed_ros.core.frame import Frame
from vspeed_ros.core.render.rasterize import (
    draw_region, draw_vehicles, fold_radius2, project_vehicle, render_background,
    vehicle_geometry)
from vspeed_ros.core.render.scene import Scene
from vspeed_ros.core.render.textures import road_texture
from vspeed_ros.core.render.truth import frame_truth, FrameTruth
from vspeed_ros.core.render.vehicles import vehicle_state


def scene_camera(scene: Scene) -> CameraModel:
    """
    Build the scene's camera as a :class:`~vspeed_ros.core.camera.CameraModel`.

    Parameters
    ----------
    scene : Scene
        The scene.

    Returns
    -------
    CameraModel
        Camera with ``K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]``, the scene's
        distortion, looking from ``position`` at ``target``.

    """
    spec = scene.camera
    if spec.principal_point is None:
        cx, cy = 0.5 * (scene.width - 1), 0.5 * (scene.height - 1)
    else:
        cx, cy = spec.principal_point
    K = np.array([[spec.focal_px, 0.0, cx], [0.0, spec.focal_px, cy], [0.0, 0.0, 1.0]])
    return CameraModel.looking_at(spec.position, spec.target, K, scene.width, scene.height,
                                  dist_coeffs=list(spec.dist_coeffs),
                                  roll=np.radians(spec.roll_deg))


class SceneRenderer:
    """
    Renders the frames of one scene and measures their truth.

    Parameters
    ----------
    scene : Scene
        The scene.

    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.camera = scene_camera(scene)
        self.S = scene.supersample
        self.texture = road_texture(scene.road, scene.seed)
        self.background = render_background(self.camera, scene.road, self.texture, self.S)
        self.background_image = cv2.resize(self.background, (scene.width, scene.height),
                                           interpolation=cv2.INTER_AREA)
        self._geometry = {v.id: vehicle_geometry(v) for v in scene.vehicles}
        # Draw only where the lens model is sane: inside the fold radius and
        # 1.5 times the radius of the image corners.
        corners_u = np.array([0.0, scene.width - 1.0, 0.0, scene.width - 1.0])
        corners_v = np.array([0.0, 0.0, scene.height - 1.0, scene.height - 1.0])
        xn, yn = self.camera.undistort_normalized(corners_u, corners_v)
        corner_r2 = float(np.max(xn ** 2 + yn ** 2))
        self._max_r2 = min(fold_radius2(self.camera.dist), 2.25 * corner_r2)

    def project(self, t: float) -> list:
        """
        Project every drawable vehicle at time ``t``.

        Parameters
        ----------
        t : float
            Time in seconds.

        Returns
        -------
        list of ProjectedVehicle
            Vehicles (partly) inside the image.

        """
        projected = []
        for vehicle in self.scene.vehicles:
            state = vehicle_state(vehicle, self.scene.road, t)
            item = project_vehicle(self.camera, self._geometry[vehicle.id], vehicle, state,
                                   self.scene.sun, self._max_r2)
            if item is not None:
                projected.append(item)
        return projected

    def render_instant(self, t: float, shake: tuple = (0.0, 0.0),
                       projected: list | None = None) -> np.ndarray:
        """
        Render the scene at one instant, without noise, gain or compression.

        Parameters
        ----------
        t : float
            Time in seconds.
        shake : tuple of float
            Image translation ``(du, dv)`` in pixels.
        projected : list of ProjectedVehicle, optional
            The vehicles at ``t`` if already projected (:meth:`project`).

        Returns
        -------
        numpy.ndarray
            ``(H, W, 3)`` uint8 BGR image.

        """
        S, scene = self.S, self.scene
        if projected is None:
            projected = self.project(t)
        size = (scene.width, scene.height)
        if shake != (0.0, 0.0):
            canvas = self.background.copy()
            draw_vehicles(canvas, projected, S, (0, 0), scene.sun.shadow)
            # Image translation by (du, dv) is S (du, dv) on the canvas.
            warp = np.array([[1.0, 0.0, S * shake[0]], [0.0, 1.0, S * shake[1]]])
            canvas = cv2.warpAffine(canvas, warp, (canvas.shape[1], canvas.shape[0]),
                                    flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
            return cv2.resize(canvas, size, interpolation=cv2.INTER_AREA)
        image = self.background_image.copy()
        region = draw_region(projected, S, self.background.shape[:2])
        if region is None:
            return image
        x0, y0, x1, y1 = region
        canvas = self.background[y0:y1, x0:x1].copy()
        draw_vehicles(canvas, projected, S, (x0, y0), scene.sun.shadow)
        image[y0 // S:y1 // S, x0 // S:x1 // S] = cv2.resize(
            canvas, ((x1 - x0) // S, (y1 - y0) // S), interpolation=cv2.INTER_AREA)
        return image

    def render_frame(self, index: int) -> tuple:
        """
        Render frame ``index`` with every effect, and its truth.

        Parameters
        ----------
        index : int
            0-based frame index.

        Returns
        -------
        tuple
            ``(Frame, FrameTruth)``.

        """
        scene, effects = self.scene, self.scene.effects
        t = index / scene.fps
        rng = np.random.default_rng([scene.seed, index])
        projected = self.project(t)
        shake = (0.0, 0.0)
        if effects.shake_px > 0.0:
            du, dv = rng.normal(0.0, effects.shake_px, size=2)
            shake = (float(du), float(dv))
        if effects.motion_blur > 1 and effects.shutter > 0.0:
            # Sub-frame times spread evenly over the exposure, centred on t.
            n = effects.motion_blur
            exposure = effects.shutter / scene.fps
            offsets = ((np.arange(n) + 0.5) / n - 0.5) * exposure
            accumulated = np.zeros((scene.height, scene.width, 3), dtype=np.float32)
            for offset in offsets:
                accumulated += self.render_instant(t + float(offset), shake)
            image = accumulated / n
        else:
            image = self.render_instant(t, shake, projected)
        if effects.brightness_drift > 0.0 or effects.noise_std > 0.0 or image.dtype != np.uint8:
            image = image.astype(np.float32)
            # Global gain g(t) = 1 + A sin(2 pi t / T).
            phase = 2.0 * np.pi * t / effects.drift_period_s
            gain = 1.0 + effects.brightness_drift * np.sin(phase)
            image *= gain
            if effects.noise_std > 0.0:
                image += effects.noise_std * rng.standard_normal(image.shape, dtype=np.float32)
            image = np.clip(image + 0.5, 0.0, 255.0).astype(np.uint8)
        if effects.jpeg_quality is not None:
            ok, encoded = cv2.imencode('.jpg', image,
                                       [cv2.IMWRITE_JPEG_QUALITY, effects.jpeg_quality])
            if ok:
                image = cv2.imdecode(encoded, cv2.IMREAD_COLOR)
        ground = {}
        for item in projected:
            u, v = self.camera.road_to_image(item.state.x, item.state.y, 0.0)
            ground[item.vehicle.id] = (float(u), float(v))
        truth = frame_truth(index, t, projected, scene.width, scene.height, ground, shake)
        return Frame(image=image, stamp=t, index=index), truth


def render_scene(scene: Scene, frames: int | Iterable[int] | None = None
                 ) -> Iterator[tuple[Frame, FrameTruth]]:
    """
    Render a scene: an iterator of ``(Frame, FrameTruth)``.

    Parameters
    ----------
    scene : Scene
        The scene.
    frames : int or iterable of int, optional
        None: all ``scene.frames`` frames; an int ``n``: the first ``n``; an
        iterable: those frame indices.

    Returns
    -------
    iterator of tuple
        ``(Frame, FrameTruth)``: the BGR image with its stamp ``k / fps`` and
        index ``k``, and the frame's ground truth.

    Raises
    ------
    ValueError
        If a frame count or index is negative (raised at the call, before
        anything is rendered).

    """
    if frames is None:
        indices: Iterable[int] = range(scene.frames)
    elif isinstance(frames, int):
        if frames < 0:
            raise ValueError(f'frames: must not be negative, got {frames}')
        indices = range(frames)
    else:
        indices = list(frames)
        if any(int(k) < 0 for k in indices):
            raise ValueError('frames: frame indices must not be negative')
    return _render_frames(SceneRenderer(scene), indices)


def _render_frames(renderer: SceneRenderer,
                   indices: Iterable[int]) -> Iterator[tuple[Frame, FrameTruth]]:
    """
    Yield the rendered frames of ``indices`` in order.

    Parameters
    ----------
    renderer : SceneRenderer
        The scene's renderer.
    indices : iterable of int
        Frame indices.

    Yields
    ------
    tuple
        ``(Frame, FrameTruth)``.

    """
    for index in indices:
        yield renderer.render_frame(int(index))
