"""
multi_camera.launch.py: two cameras, one namespace each, one parameter file for both.

Both cameras replay the first 40 frames of a shared clip through their own
four nodes (/cam1/..., /cam2/...) with a lossless replay parameter file; each
writes its own report of 40 frames, and the eight processes exit cleanly.
"""

import json
import unittest

from launch import LaunchDescription
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch_support import check_environment, check_shutdown, installed_launch_file, \
    launch_test_dir, launch_test_setup, Observer, replay_params, shared_clip
import launch_testing
from launch_testing.actions import ReadyToTest
from vspeed_ros.core.output.report import validate_report

CAMERAS = ('cam1', 'cam2')
FRAMES = 40
NODES = ('intake_node', 'flow_node', 'blob_node', 'speed_node')


def generate_test_description():
    """Launch multi_camera.launch.py, both cameras on the clip's first frames."""
    folder = launch_test_dir()
    params = replay_params(folder / 'replay.yaml', depth=100, end_frame=FRAMES, grayscale=True)
    clip = shared_clip('highway_cctv_320x240.avi')
    reports = {camera: folder / f'{camera}.json' for camera in CAMERAS}
    arguments = {'params_file': str(params)}
    for camera in CAMERAS:
        arguments.update({f'{camera}_source': clip, f'{camera}_report': str(reports[camera])})
    description = LaunchDescription(launch_test_setup() + [
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(installed_launch_file('multi_camera.launch.py')),
            launch_arguments=arguments.items()),
        ReadyToTest()])
    return description, {'reports': reports, 'clip': clip}


class TestTwoCameras(unittest.TestCase):
    """While the nodes run: both graphs, separate, every frame through each."""

    def test_both_cameras(self, proc_info, clip, reports):
        observer = Observer()
        try:
            check_environment(self, proc_info, len(CAMERAS) * len(NODES))
            done = observer.wait_for(lambda: all(
                observer.value(f'/{camera}/speed_node', 'frames') == str(FRAMES - 1)
                for camera in CAMERAS), 400.0)
            self.assertTrue(done, f'not every frame reached both speed_nodes: {observer.status}')
            topics = observer.topics()
            for camera in CAMERAS:
                for topic in ('image_raw', 'flow', 'blobs', 'vehicles', 'markers'):
                    self.assertIn(f'/{camera}/{topic}', topics)
                values = observer.parameters(f'/{camera}/speed_node', ['report.path'])
                self.assertEqual(values, {'report.path': str(reports[camera])})
                values = observer.parameters(f'/{camera}/intake_node',
                                             ['source', 'end_frame', 'qos.reliability'])
                self.assertEqual(values, {'source': clip, 'end_frame': FRAMES,
                                          'qos.reliability': 'reliable'})
            self.assertNotIn('/vehicles', topics)
        finally:
            observer.close()


@launch_testing.post_shutdown_test()
class TestTwoCamerasShutdown(unittest.TestCase):
    """After SIGINT: eight clean exits, none left, one full report per camera."""

    def test_clean_exit(self, proc_info):
        check_shutdown(self, proc_info, len(CAMERAS) * len(NODES))

    def test_one_report_per_camera(self, reports):
        for camera, path in reports.items():
            document = json.loads(path.read_text())
            validate_report(document)
            self.assertEqual(document['frames'], FRAMES, camera)
            self.assertEqual(document['source'], f'/{camera}/blobs')
            self.assertEqual(document['stamps']['accepted'], FRAMES - 1, camera)
