"""
pipeline.launch.py in a namespace: the four nodes in one process, every frame reported.

The pipeline replays the first 60 frames of a shared clip in /cam3 with a
lossless replay parameter file; its nodes keep their names under the
namespace, the report counts 60 frames and the one process exits cleanly.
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

FRAMES = 60


def generate_test_description():
    """Launch pipeline.launch.py in /cam3 on the clip's first frames."""
    folder = launch_test_dir()
    params = replay_params(folder / 'replay.yaml', depth=100, end_frame=FRAMES)
    report = folder / 'cam3.json'
    clip = shared_clip('highway_cctv_320x240.avi')
    description = LaunchDescription(launch_test_setup() + [
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(installed_launch_file('pipeline.launch.py')),
            launch_arguments={'namespace': 'cam3', 'source': clip, 'report': str(report),
                              'params_file': str(params)}.items()),
        ReadyToTest()])
    return description, {'report': report, 'clip': clip}


class TestPipeline(unittest.TestCase):
    """While it runs: the four nodes in /cam3, every frame tracked."""

    def test_every_frame_in_the_namespace(self, proc_info, clip, report):
        observer = Observer()
        try:
            check_environment(self, proc_info, 1)
            done = observer.wait_for(
                lambda: observer.value('/cam3/speed_node', 'frames') == str(FRAMES - 1), 400.0)
            self.assertTrue(done, f'not every frame was tracked: {observer.status}')
            names = set(observer.node.get_fully_qualified_node_names())
            for node in ('intake_node', 'flow_node', 'blob_node', 'speed_node'):
                self.assertIn(f'/cam3/{node}', names)
            values = observer.parameters('/cam3/intake_node', ['source', 'end_frame'])
            self.assertEqual(values, {'source': clip, 'end_frame': FRAMES})
            values = observer.parameters('/cam3/speed_node', ['report.path', 'use_sim_time'])
            self.assertEqual(values, {'report.path': str(report), 'use_sim_time': False})
        finally:
            observer.close()


@launch_testing.post_shutdown_test()
class TestPipelineShutdown(unittest.TestCase):
    """After SIGINT: one clean exit, nothing left, the report of every frame."""

    def test_clean_exit(self, proc_info):
        check_shutdown(self, proc_info, 1)

    def test_report_counts_every_frame(self, report):
        document = json.loads(report.read_text())
        validate_report(document)
        self.assertEqual(document['frames'], FRAMES)
        self.assertEqual(document['source'], '/cam3/blobs')
        self.assertEqual(document['stamps']['accepted'], FRAMES - 1)
