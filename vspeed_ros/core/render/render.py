"""
Render a scene frame by frame, with its ground truth and image effects.

Frame ``k`` is the scene at ``t = k / fps``. The road is rendered once (the
camera is fixed); each frame copies it and redraws only the canvas region the
vehicles and their shadows cover. A scene with disturbances of a real
camera (:mod:`.environment`: sky gradient and clouds, vegetation, a cloud
shadow) is rendered from its still canvas, the swaying foliage and the
clouds drawn in before the vehicles, the cloud shadow applied after. Effects
follow, in the order a camera applies them: motion blur (mean of sub-frame
renders over the shutter ``[t - e/2, t + e/2]``, ``e = shutter / fps``),
camera shake (a per-frame image translation: independent per frame, or
correlated frame to frame as an AR(1) process with ``effects.shake_corr_s``),
global gain ``g(t) = 1 + A sin(2 pi t / T)``, additive Gaussian noise, JPEG
compression. Every random draw of frame ``k`` comes from a generator seeded
with ``(seed, k)`` (the correlated shake: from generators seeded with
``(seed, block)`` for blocks of frames, the process run from frame 0), so any
frame renders the same alone or in a sequence.
"""

from typing import Iterable, Iterator

import cv2
import numpy as np

from vspeed_ros.core.camera.camera import CameraModel
from vspeed_ros.core.intake.frame import Frame
from vspeed_ros.core.render.environment import Environment
from vspeed_ros.core.render.rasterize import (
    draw_region, draw_vehicles, fixed_point, fold_radius2, project_vehicle,
    render_background, SHIFT, vehicle_geometry)
from vspeed_ros.core.render.scene import Scene
from vspeed_ros.core.render.textures import road_texture
from vspeed_ros.core.render.truth import frame_truth, FrameTruth
from vspeed_ros.core.render.vehicles import vehicle_state

#: Frames per block of innovations of the correlated shake.
_SHAKE_BLOCK = 1024


def scene_camera(scene: Scene) -> CameraModel:
    """
    Build the scene's camera as a :class:`~vspeed_ros.core.camera.camera.CameraModel`.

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
        self.environment = None
        if not scene.sky.default or scene.vegetation.sides or scene.cloud_shadow.strength > 0:
            self.environment = Environment(scene, self.camera, self.texture, self.S)
            self.background = self.environment.background
        else:
            self.background = render_background(self.camera, scene.road, self.texture, self.S)
        self._dynamic = self.environment is not None
        self._shake = np.zeros((0, 2))
        if self.environment is not None:
            self.background_image = self.environment.background_image
        else:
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

    def shake_at(self, index: int) -> tuple:
        """
        Camera shake of frame ``index``.

        Independent draws (``effects.shake_corr_s == 0``) come from the
        frame's own generator; a correlated shake is the AR(1) process
        ``s_k = r s_(k-1) + sqrt(1 - r^2) sigma e_k``, ``s_0 = sigma e_0``,
        ``r = exp(-1 / (fps shake_corr_s))``, run from frame 0 (kept).

        Parameters
        ----------
        index : int
            0-based frame index.

        Returns
        -------
        tuple of float
            ``(du, dv)`` image translation, pixels.

        """
        effects = self.scene.effects
        if effects.shake_px <= 0.0:
            return (0.0, 0.0)
        if effects.shake_corr_s <= 0.0:
            rng = np.random.default_rng([self.scene.seed, index])
            du, dv = rng.normal(0.0, effects.shake_px, size=2)
            return (float(du), float(dv))
        r = float(np.exp(-1.0 / (self.scene.fps * effects.shake_corr_s)))
        gain = effects.shake_px * float(np.sqrt(1.0 - r * r))
        while len(self._shake) <= index:
            block = len(self._shake) // _SHAKE_BLOCK
            rng = np.random.default_rng([self.scene.seed, 0x5AE, block])
            steps = rng.standard_normal((_SHAKE_BLOCK, 2))
            values = np.empty_like(steps)
            previous = None if block == 0 else self._shake[-1]
            for k in range(_SHAKE_BLOCK):
                if previous is None:
                    previous = effects.shake_px * steps[0]
                else:
                    previous = r * previous + gain * steps[k]
                values[k] = previous
            self._shake = np.vstack([self._shake, values])
        du, dv = self._shake[index]
        return (float(du), float(dv))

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
        if self._dynamic:
            return self._render_disturbed(t, shake, projected)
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

    def _render_disturbed(self, t: float, shake: tuple, projected: list) -> np.ndarray:
        """
        Render an instant of a scene with disturbances (:mod:`.environment`).

        The still image gets the swaying foliage and the clouds; the vehicles
        are drawn on the canvas over the still background as usual, and put
        over the moving image by their coverage ``a`` (the area average of
        their silhouettes): ``out = vehicles + (1 - a) (moving - still)``.
        The shake translates the image (bilinear), the cloud shadow scales it.

        Parameters
        ----------
        t : float
            Time in seconds.
        shake : tuple of float
            Image translation ``(du, dv)`` in pixels.
        projected : list of ProjectedVehicle
            The vehicles at ``t``.

        Returns
        -------
        numpy.ndarray
            ``(H, W, 3)`` uint8 BGR image.

        """
        S, scene, env = self.S, self.scene, self.environment
        image = self.background_image.copy()
        env.apply_image(image, t)
        region = draw_region(projected, S, self.background.shape[:2])
        if region is not None:
            x0, y0, x1, y1 = region
            canvas = self.background[y0:y1, x0:x1].copy()
            draw_vehicles(canvas, projected, S, (x0, y0), scene.sun.shadow)
            cover = np.zeros(canvas.shape[:2], dtype=np.uint8)
            for item in projected:
                cv2.fillConvexPoly(cover, fixed_point(item.hull, S, (x0, y0)), 255,
                                   cv2.LINE_8, SHIFT)
            size = ((x1 - x0) // S, (y1 - y0) // S)
            drawn = cv2.resize(canvas, size, interpolation=cv2.INTER_AREA)
            cover = cv2.resize(cover, size, interpolation=cv2.INTER_AREA)
            u0, v0 = x0 // S, y0 // S
            part = image[v0:v0 + size[1], u0:u0 + size[0]]
            still = self.background_image[v0:v0 + size[1], u0:u0 + size[0]]
            moving = part.astype(np.float32) - still
            keep = (255.0 - cover.astype(np.float32)) / 255.0
            out = drawn + moving * keep[:, :, None]
            part[:] = np.clip(out + 0.5, 0.0, 255.0).astype(np.uint8)
        if shake != (0.0, 0.0):
            warp = np.array([[1.0, 0.0, shake[0]], [0.0, 1.0, shake[1]]])
            image = cv2.warpAffine(image, warp, (scene.width, scene.height),
                                   flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
        gain = env.shadow_gain(t, shake)
        if gain is not None:
            image = cv2.multiply(image, cv2.merge([gain, gain, gain]), dtype=cv2.CV_8U)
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
            if effects.shake_corr_s > 0.0:
                shake = self.shake_at(index)
            else:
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
            if gain != 1.0:
                image *= gain
            if effects.noise_std > 0.0:
                # In place, the same values as image += sigma * N(0, 1).
                noise = rng.standard_normal(image.shape, dtype=np.float32)
                noise *= np.float32(effects.noise_std)
                image += noise
            image += 0.5
            image = np.clip(image, 0.0, 255.0, out=image).astype(np.uint8)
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
