"""A rendered road with a known camera for the `calibrate page` tests: frames, truth points."""

import functools
from pathlib import Path

import cv2
import numpy as np
from vspeed_ros.core.camera.calibration import Intrinsics, save_intrinsics
from vspeed_ros.core.render import load_preset, render_scene, scene_camera
from vspeed_ros.core.render.calibration_files import ground_points

#: The scene: 640x360, lens distortion k1 = -0.28, camera 6.5 m above the road.
PRESET = 'urban'
#: Frames rendered (two, so the page has a slider).
FRAMES = (0, 30)


@functools.lru_cache(maxsize=None)
def scene_and_camera() -> tuple:
    """Return the preset scene and its exact camera."""
    scene = load_preset(PRESET)
    return scene, scene_camera(scene)


@functools.lru_cache(maxsize=None)
def rendered_frames() -> tuple:
    """Return the rendered BGR frames (once per test run)."""
    scene, _ = scene_and_camera()
    return tuple(frame.image for frame, _ in render_scene(scene, list(FRAMES)))


def truth_points(count: int = 12) -> tuple:
    """Return road points at whole centimetres in view and their exact pixels."""
    scene, camera = scene_and_camera()
    points = ground_points(scene, camera, count)
    return (np.array([p['pixel'] for p in points]), np.array([p['world'] for p in points]))


def write_clip(folder: Path) -> Path:
    """Write the frames as an MJPG AVI and return its path."""
    scene, _ = scene_and_camera()
    path = Path(folder) / 'clip.avi'
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), scene.fps,
                             (scene.width, scene.height))
    for image in rendered_frames():
        writer.write(image)
    writer.release()
    return path


def write_frame(folder: Path) -> Path:
    """Write the first frame as PNG and return its path."""
    path = Path(folder) / 'frame.png'
    cv2.imwrite(str(path), rendered_frames()[0])
    return path


def intrinsics() -> Intrinsics:
    """Return the scene camera's intrinsics."""
    scene, camera = scene_and_camera()
    return Intrinsics(camera.K, camera.dist, camera.distortion_model, scene.width,
                      scene.height, 'urban')


def write_intrinsics(folder: Path) -> Path:
    """Write the intrinsics as camera.yaml and return its path."""
    path = Path(folder) / 'camera.yaml'
    save_intrinsics(intrinsics(), path)
    return path
