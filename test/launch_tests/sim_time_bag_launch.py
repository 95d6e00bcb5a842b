"""
vspeed.launch.py with use_sim_time on a bag replay: /clock time, no frame lost.

A bag of the first 40 frames of a shared clip (video_to_bag, stamps from
100 s) is replayed by bag_play with /clock into intake_node
(``source:=topic:/replay/image_raw``). intake_node subscribes to the replay
only once flow_node and speed_node subscribe to image_raw, and bag_play waits
for that subscription, so all 40 frames reach the report, whose stamps are
the bag's; every node runs with ``use_sim_time`` true.
"""

import json
import os
import subprocess
import unittest

from launch import LaunchDescription
from launch.actions import ExecuteProcess, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch_support import check_environment, check_shutdown, installed_launch_file, \
    launch_test_dir, launch_test_setup, Observer, replay_params, shared_clip
import launch_testing
from launch_testing.actions import ReadyToTest
from proc_utils import executable
from vspeed_ros.core.output.report import validate_report
from vspeed_ros.ros.bag_io import iter_image_frames

FRAMES = 40
START_S = 100.0
NODES = ('/intake_node', '/flow_node', '/blob_node', '/speed_node')


def generate_test_description():
    """Write the bag, then launch the nodes with use_sim_time and bag_play --clock."""
    folder = launch_test_dir()
    bag = folder / 'clip_bag'
    subprocess.run([executable('video_to_bag'), shared_clip('highway_cctv_320x240.avi'),
                    '-o', str(bag), '--end-frame', str(FRAMES), '--start-time', str(START_S),
                    '--grayscale', '--quiet'], check=True, timeout=300, env=os.environ.copy())
    stamps = [frame.stamp for frame in iter_image_frames(bag)]
    params = replay_params(folder / 'replay.yaml', depth=100)
    report = folder / 'report.json'
    play = ExecuteProcess(
        cmd=[executable('bag_play'), str(bag), '--clock', '--topics', '/image_raw',
             '--remap', '/image_raw:=/replay/image_raw', '--wait-for', '/replay/image_raw',
             '--wait-timeout', '300', '--quiet'],
        name='bag_play', output='screen')
    description = LaunchDescription(launch_test_setup() + [
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(installed_launch_file('vspeed.launch.py')),
            launch_arguments={'source': 'topic:/replay/image_raw', 'use_sim_time': 'true',
                              'report': str(report), 'params_file': str(params)}.items()),
        play,
        ReadyToTest()])
    return description, {'report': report, 'stamps': stamps, 'play': play}


class TestSimTimeBag(unittest.TestCase):
    """While the nodes run: sim time everywhere, the last bag frame tracked."""

    def test_bag_frames_on_sim_time(self, proc_info, stamps, play):
        observer = Observer(tables=['/vehicles'], transient_local=True)
        try:
            check_environment(self, proc_info, len(NODES) + 1)
            self.assertEqual(len(stamps), FRAMES)
            last_ns = int(round(stamps[-1] * 1e9))
            through = observer.wait_for(lambda: last_ns in observer.stamps('/vehicles'), 400.0)
            self.assertTrue(through, f'the last bag frame never reached /vehicles: '
                                     f'{len(observer.stamps("/vehicles"))} tables; nodes: '
                                     f'{observer.messages} {observer.status}')
            proc_info.assertWaitForShutdown(process=play, timeout=120)
            self.assertEqual(proc_info[play].returncode, 0)
            self.assertIn('rosgraph_msgs/msg/Clock', observer.topics().get('/clock', []))
            for node in NODES:
                self.assertEqual(observer.parameters(node, ['use_sim_time']),
                                 {'use_sim_time': True}, node)
        finally:
            observer.close()


@launch_testing.post_shutdown_test()
class TestSimTimeBagShutdown(unittest.TestCase):
    """After SIGINT: clean exits, none left, a report of the bag's 40 frames."""

    def test_clean_exit(self, proc_info):
        check_shutdown(self, proc_info, len(NODES) + 1)

    def test_report_of_every_bag_frame(self, report, stamps):
        document = json.loads(report.read_text())
        validate_report(document)
        self.assertEqual(document['frames'], FRAMES)
        self.assertEqual(document['stamps']['accepted'], FRAMES - 1)
        for vehicle in document['vehicles']:
            self.assertGreaterEqual(vehicle['first_stamp'], stamps[0])
            self.assertLessEqual(vehicle['last_stamp'], stamps[-1])
