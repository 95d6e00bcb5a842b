"""
Fault injection, time: duplicate and backward stamps, long gaps, sim time without /clock.

speed_node tracks one box moving 3 px per frame at 25 frames/s (exactly 75
px/s) whose stamps are then duplicated, stepped back a little, interrupted
for 5 s and thrown back 10 s (a bag loop or a clock reset). No speed may be
negative or infinite, dropped frames are counted per cause, and the backward
jump ends every track. intake_node with ``use_sim_time`` and no ``/clock``
must wait for valid time instead of stamping frames with 0.
"""

import math

import cv2
import numpy as np
from proc_utils import wait_for
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.ros.codec import seconds_to_stamp
from vspeed_ros.ros.intake_node import IntakeNode
from vspeed_ros.ros.speed_node import SpeedNode

FPS = 25.0
STEP_PX = 3.0


@pytest.fixture
def context():
    """Yield a private, initialised rclpy context."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def _blob(k: int) -> np.ndarray:
    """One 30x25 blob whose left edge is at 10 + 3k px (row 40)."""
    blob = np.zeros(1, BLOB_DTYPE)
    x0 = 10.0 + STEP_PX * (k % 30)
    blob[0] = (x0 + 14.5, 52.0, x0, 40.0, 30.0, 25.0, 750.0, STEP_PX, 0.0, 0)
    return blob


def test_bad_stamps_never_give_a_bad_speed(context):
    node = SpeedNode(context=context, subscribe=False)
    outputs = []
    node.vehicles_out.listeners.append(lambda vehicles, header, index: outputs.append(vehicles))
    stamps = [20.0 + k / FPS for k in range(12)]
    plan = [(k, t) for k, t in enumerate(stamps)]
    plan += [(12, stamps[-1]), (12, stamps[-1] - 0.02)]  # duplicate, a little back
    plan += [(12 + k, stamps[-1] + 5.0 + k / FPS) for k in range(1, 11)]  # after a 5 s gap
    ids_before_reset = set()
    try:
        for k, t in plan:
            node.process_blobs(_blob(k), Header(stamp=seconds_to_stamp(t), frame_id='cam'), k)
        ids_before_reset = {int(i) for v in outputs for i in v['id']}
        n_before = len(outputs)
        # Thrown back 10 s: a new time line.
        back = stamps[-1] + 5.0 - 10.0
        for j in range(8):
            node.process_blobs(_blob(j), Header(stamp=seconds_to_stamp(back + j / FPS)), 100 + j)
        after = outputs[n_before:]
        counts = node.diagnostics.drops.counts
        assert counts.get('stamp_duplicate') == 1 and counts.get('stamp_backward') == 1
        assert node.step.timebase.counts.reset == 1
        # The jump ended every track: the tracks after it are new ones.
        ids_after = {int(i) for v in after for i in v['id']}
        assert ids_after and not ids_after & ids_before_reset
    finally:
        node.destroy_node()
    speeds = np.concatenate([v['speed'] for v in outputs])
    assert np.all(np.isfinite(speeds)) and np.all(speeds >= 0)
    for vehicle in node.vehicles_done:
        speed = vehicle['speed_mps']
        assert speed is None or (math.isfinite(speed) and speed >= 0)
        if speed is not None and vehicle['n_frames'] >= 8:
            assert speed == pytest.approx(STEP_PX * FPS, rel=0.05)


def test_sim_time_without_clock_waits_for_valid_time(context, tmp_path):
    video = tmp_path / 'clip.avi'
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*'MJPG'), FPS, (32, 24))
    for k in range(10):
        writer.write(np.full((24, 32, 3), 20 * k, np.uint8))
    writer.release()
    node = IntakeNode(context=context, parameter_overrides=[
        Parameter('source', value=str(video)), Parameter('use_sim_time', value=True),
        Parameter('rate', value=5.0)])
    peer = rclpy.create_node('clock_peer', context=context)
    images: list[Image] = []
    peer.create_subscription(Image, 'image_raw', images.append,
                             QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT))
    clock = peer.create_publisher(Clock, '/clock', 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(peer)

    def spin(timeout: float) -> None:
        executor.spin_once(timeout_sec=timeout)

    try:
        wait_for(lambda: bool(images), 1.5, spin=spin)
        assert not images, 'frames were published before /clock gave a valid time'
        assert wait_for(lambda: clock.get_subscription_count() > 0, 5, spin=spin)
        start = 100.0

        def tick() -> bool:
            clock.publish(Clock(clock=seconds_to_stamp(start)))
            return bool(images)

        assert wait_for(tick, 10, spin=spin)
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()
    assert all(m.header.stamp.sec >= start for m in images)
