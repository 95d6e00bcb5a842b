"""
Synthetic traffic scenes with exact ground truth (ROS-free).

:func:`load_preset` or :func:`load_scene` give a :class:`Scene`;
:func:`render_scene` renders it frame by frame with the truth of each frame.

May import: formats, intake, camera.
"""

from vspeed_ros.core.render.presets import load_preset, PRESETS
from vspeed_ros.core.render.render import render_scene, scene_camera, SceneRenderer
from vspeed_ros.core.render.scene import load_scene, Scene, scene_from_dict
from vspeed_ros.core.render.truth import FrameTruth, TruthRecorder, VehicleFrameTruth

__all__ = ['FrameTruth', 'PRESETS', 'Scene', 'SceneRenderer', 'TruthRecorder',
           'VehicleFrameTruth', 'load_preset', 'load_scene', 'render_scene', 'scene_camera',
           'scene_from_dict']
