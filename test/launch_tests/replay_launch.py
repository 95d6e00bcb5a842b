"""
vspeed.launch.py with a parameter file and a namespace: the 748-frame clip, no frame lost.

The parameter file is config/vspeed.yaml with lossless replay QoS (reliable,
transient_local, a depth above the clip's length, ``rate: 0``). With
intake_node waiting for its three image_raw subscribers before the first frame,
every one of the 748 frames of highway_cctv_320x240.avi goes through every
node in /cam1: flow, blobs and tracking each see 747 flows (the first frame
has none) and the report counts 748 frames.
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

CLIP = 'highway_cctv_320x240.avi'
FRAMES = 748
NODES = ('/cam1/intake_node', '/cam1/flow_node', '/cam1/blob_node', '/cam1/speed_node')


def generate_test_description():
    """Launch vspeed.launch.py in /cam1 with the replay parameter file."""
    folder = launch_test_dir()
    report = folder / 'cam1.json'
    params = replay_params(folder / 'replay.yaml', depth=800, grayscale=True)
    clip = shared_clip(CLIP)
    description = LaunchDescription(launch_test_setup() + [
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(installed_launch_file('vspeed.launch.py')),
            launch_arguments={'namespace': 'cam1', 'source': clip, 'report': str(report),
                              'params_file': str(params)}.items()),
        ReadyToTest()])
    return description, {'report': report, 'clip': clip}


class TestReplay(unittest.TestCase):
    """While the nodes run: every frame through every node, the file's parameters."""

    def test_every_frame_through_every_node(self, proc_info, clip, report):
        observer = Observer()
        try:
            check_environment(self, proc_info, len(NODES))
            # Each node's diagnostics come on its own period: wait for every count,
            # not only the last node's (blob_node's status may still be a period old).
            expected = {('/cam1/intake_node', 'frames_published'): str(FRAMES),
                        ('/cam1/blob_node', 'frames'): str(FRAMES - 1),
                        ('/cam1/speed_node', 'frames'): str(FRAMES - 1)}
            done = observer.wait_for(
                lambda: all(observer.value(*key) == value for key, value in expected.items()),
                400.0)
            self.assertTrue(done, f'not every frame reached every node: {observer.status}')
            for node in NODES[1:]:
                self.assertEqual(observer.value(node, 'dropped'), '0', node)
            topics = observer.topics()
            for topic in ('/cam1/image_raw', '/cam1/flow', '/cam1/blobs', '/cam1/vehicles'):
                self.assertIn(topic, topics)
            self.assertNotIn('/image_raw', topics)
            intake = observer.parameters('/cam1/intake_node', [
                'source', 'rate', 'grayscale', 'qos.reliability', 'qos.depth',
                'qos.durability', 'wait_for_subscribers.count'])
            self.assertEqual(intake, {'source': clip, 'rate': 0.0, 'grayscale': True,
                                      'qos.reliability': 'reliable', 'qos.depth': 800,
                                      'qos.durability': 'transient_local',
                                      'wait_for_subscribers.count': 3})
            speed = observer.parameters('/cam1/speed_node', ['report.path', 'qos.depth'])
            self.assertEqual(speed, {'report.path': str(report), 'qos.depth': 800})
        finally:
            observer.close()


@launch_testing.post_shutdown_test()
class TestReplayShutdown(unittest.TestCase):
    """After SIGINT: clean exits, no process left, the report of all 748 frames."""

    def test_clean_exit(self, proc_info):
        check_shutdown(self, proc_info, len(NODES))

    def test_report_counts_every_frame(self, report):
        document = json.loads(report.read_text())
        validate_report(document)
        self.assertEqual(document['frames'], FRAMES)
        self.assertEqual(document['source'], '/cam1/blobs')
        self.assertEqual(document['stamps']['accepted'], FRAMES - 1)
        self.assertTrue(document['vehicles'])
