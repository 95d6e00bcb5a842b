"""A node started as a separate process is seen over DDS, on loopback only."""

import os

from proc_utils import executable, running, wait_for
import rclpy
from rclpy.context import Context
from rclpy.node import Node


def test_environment_keeps_dds_on_this_machine():
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 0 <= int(os.environ['ROS_DOMAIN_ID']) <= 232
    assert os.path.isfile(os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'])


def test_node_in_subprocess_is_discovered():
    context = Context()
    rclpy.init(context=context)
    try:
        node = Node('dds_probe', context=context)
        with running([executable('flow_node')]) as proc:
            def seen() -> bool:
                return 'flow_node' in node.get_node_names()
            assert wait_for(seen, timeout=60.0), proc.stderr.read() if proc.poll() else 'not seen'
            assert proc.poll() is None
        assert proc.returncode == 0
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
