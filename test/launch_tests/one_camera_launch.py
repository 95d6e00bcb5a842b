"""
vspeed.launch.py as a user runs it: the installed defaults, a shared clip, Ctrl-C mid-clip.

The four nodes start in the root namespace with the installed
config/vspeed.yaml (best-effort QoS, the file's own rate); intake_node
waits for flow_node and speed_node before its first frame. While frames
flow, the test checks the graph, the environment of every process and the
parameters the nodes report, then the launch is shut down (SIGINT to every
process), normally in the middle of the clip (30 s long): every node exits with status 0 and
speed_node's report is complete and valid. That every frame gets through is
replay_launch.py's part (best effort on a loaded machine may drop frames
anywhere). Run by test/test_launch_system.py, or with ``launch_test`` on a
ROS install (VSPEED_LAUNCH_TMP, VSPEED_SHARED_DATA set).
"""

import json
import unittest

from launch import LaunchDescription
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch_support import check_environment, check_shutdown, installed_launch_file, \
    launch_test_dir, launch_test_setup, Observer, shared_clip
import launch_testing
from launch_testing.actions import ReadyToTest
from vspeed_ros.core.output.report import validate_report

CLIP = 'highway_cctv_320x240.avi'
FRAMES = 748
NODES = ('/intake_node', '/flow_node', '/blob_node', '/speed_node')


def generate_test_description():
    """Launch vspeed.launch.py on the clip with a report, default parameter file."""
    report = launch_test_dir() / 'report.json'
    clip = shared_clip(CLIP)
    description = LaunchDescription(launch_test_setup() + [
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(installed_launch_file('vspeed.launch.py')),
            launch_arguments={'source': clip, 'report': str(report)}.items()),
        ReadyToTest()])
    return description, {'report': report, 'clip': clip}


class TestOneCamera(unittest.TestCase):
    """While the nodes run: the graph, the environment, the parameters."""

    def test_graph_environment_and_parameters(self, proc_info, clip, report):
        observer = Observer(tables=['/vehicles'])
        try:
            check_environment(self, proc_info, len(NODES))
            running = observer.wait_for(lambda: len(observer.stamps('/vehicles')) >= 25, 300.0)
            self.assertTrue(running, f'no vehicles tables: {observer.status}')
            topics = observer.topics()
            for topic, kind in (('/image_raw', 'sensor_msgs/msg/Image'),
                                ('/flow', 'sensor_msgs/msg/Image'),
                                ('/blobs', 'sensor_msgs/msg/PointCloud2'),
                                ('/vehicles', 'sensor_msgs/msg/PointCloud2'),
                                ('/markers', 'visualization_msgs/msg/MarkerArray'),
                                ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')):
                self.assertIn(kind, topics.get(topic, []), topic)
            names = set(observer.node.get_node_names())
            self.assertTrue({name[1:] for name in NODES} <= names, names)
            intake = observer.parameters('/intake_node', [
                'source', 'wait_for_subscribers.mode', 'wait_for_subscribers.count', 'rate',
                'qos.reliability', 'use_sim_time'])
            self.assertEqual(intake, {'source': clip, 'wait_for_subscribers.mode': 'auto',
                                      'wait_for_subscribers.count': 3, 'rate': 1.0,
                                      'qos.reliability': 'best_effort',
                                      'use_sim_time': False})
            speed = observer.parameters('/speed_node', ['report.path', 'calibration_path',
                                                        'frame_index.topic'])
            self.assertEqual(speed, {'report.path': str(report), 'calibration_path': '',
                                     'frame_index.topic': 'camera_info'})
            # No overlay viewer: speed_node numbers the frames on camera_info and does not
            # take image_raw (flow_node and blob_node do).
            self.assertEqual(observer.node.count_subscribers('/image_raw'), 2)
            self.assertEqual(observer.node.count_subscribers('/camera_info'), 1)
            flow = observer.parameters('/flow_node', ['flow.method', 'use_sim_time'])
            self.assertEqual(flow, {'flow.method': 'hs_pyramid', 'use_sim_time': False})
        finally:
            observer.close()


@launch_testing.post_shutdown_test()
class TestOneCameraShutdown(unittest.TestCase):
    """After SIGINT mid-clip: clean exits, no process left, a valid report."""

    def test_clean_exit(self, proc_info):
        check_shutdown(self, proc_info, len(NODES))

    def test_report_is_written_on_shutdown(self, report):
        document = json.loads(report.read_text())
        validate_report(document)
        self.assertGreater(document['frames'], 25)
        self.assertLessEqual(document['frames'], FRAMES)
        self.assertEqual(document['source'], '/blobs')
