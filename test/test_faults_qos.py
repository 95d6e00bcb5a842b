"""
Fault injection, QoS: a best-effort publisher against a reliable subscription, and the reverse.

A reliable subscription never matches a best-effort publisher: flow_node must
say so in an error naming the topic and the exact fix. The reverse (a
reliable publisher, a best-effort subscription) is compatible and frames
flow.
"""

import nodes_synthetic
from proc_utils import wait_for
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from vspeed_ros.ros.codec import numpy_to_image
from vspeed_ros.ros.flow_node import FlowNode


@pytest.fixture
def context():
    """Yield a private, initialised rclpy context."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def _graph(context, node_reliability, publisher_reliability):
    node = FlowNode(context=context, parameter_overrides=[
        Parameter('qos.reliability', value=node_reliability)])
    peer = rclpy.create_node('qos_peer', context=context)
    publisher = peer.create_publisher(Image, 'image_raw', QoSProfile(
        depth=10, reliability=publisher_reliability))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(peer)
    return node, peer, publisher, executor


def test_best_effort_publisher_reliable_subscription_logs_the_fix(context, capfd):
    node, peer, publisher, executor = _graph(context, 'reliable', ReliabilityPolicy.BEST_EFFORT)
    log = []

    def logged() -> bool:
        log.append(capfd.readouterr().err)
        return 'qos.reliability:=best_effort' in ''.join(log)

    try:
        assert wait_for(logged, 15, spin=lambda t: executor.spin_once(timeout_sec=t))
        publisher.publish(numpy_to_image(nodes_synthetic.frames(1)[0], 'mono8'))
        wait_for(lambda: False, 0.5, spin=lambda t: executor.spin_once(timeout_sec=t))
        assert node.diagnostics.frames == 0 and publisher.get_subscription_count() == 0
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()
    line = next(x for x in ''.join(log).splitlines() if 'qos.reliability:=best_effort' in x)
    assert 'image_raw' in line and 'RELIABILITY' in line


def test_reliable_publisher_best_effort_subscription_delivers(context):
    node, peer, publisher, executor = _graph(context, 'best_effort', ReliabilityPolicy.RELIABLE)
    images = nodes_synthetic.frames(6)
    try:
        assert wait_for(lambda: publisher.get_subscription_count() > 0, 10,
                        spin=lambda t: executor.spin_once(timeout_sec=t))
        for image in images:
            publisher.publish(numpy_to_image(image, 'mono8'))
            executor.spin_once(timeout_sec=0.05)
        assert wait_for(lambda: node.diagnostics.frames >= 3, 10,
                        spin=lambda t: executor.spin_once(timeout_sec=t))
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()
