"""
speed_node numbering frames on camera_info: no image_raw without an overlay subscriber.

With ``frame_index.topic: camera_info`` the frame indices count camera_info
messages, image_raw is subscribed from the moment a camera_info publisher is
matched to its first message (a source waiting for its image_raw subscribers
waits for this node, at the start or restarted) and otherwise only while
``overlay`` is subscribed. A frame whose
blobs never come (dropped between the camera and blob_node) still takes its
index, as with image_raw numbering.
"""

import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_msgs.msg import Header

from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.ros.codec import image_to_numpy, numpy_to_image, seconds_to_stamp, \
    table_to_cloud
from vspeed_ros.ros.node_common import reliable_qos
from vspeed_ros.ros.speed_node import SpeedNode

FPS = 25.0
T0 = 500.0
OVERRIDES = [Parameter('qos.reliability', value='reliable'), Parameter('qos.depth', value=100),
             Parameter('frame_index.topic', value='camera_info')]


@pytest.fixture
def context():
    """Yield a private, initialised rclpy context."""
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


class Camera:
    """speed_node and a peer publishing camera_info, image_raw and blobs, on one executor."""

    def __init__(self, context: Context) -> None:
        self.speed = SpeedNode(context=context, parameter_overrides=OVERRIDES)
        self.peer = Node('camera_peer', context=context)
        qos = reliable_qos(100)
        self.info_pub = self.peer.create_publisher(CameraInfo, 'camera_info', qos)
        self.image_pub = self.peer.create_publisher(Image, 'image_raw', qos)
        self.blobs_pub = self.peer.create_publisher(PointCloud2, 'blobs', qos)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.speed)
        self.executor.add_node(self.peer)
        # The indices speed_node tracks each frame at.
        self.indices: list[int] = []
        process = self.speed.step.process
        self.speed.step.process = lambda blobs, stamp, index: (
            self.indices.append(index), process(blobs, stamp, index))[1]

    def spin_until(self, predicate, timeout: float = 20.0) -> bool:
        """Spin until ``predicate()`` holds or ``timeout`` seconds pass."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def frame(self, k: int, image: np.ndarray, blobs: bool = True) -> None:
        """
        Publish frame ``k``'s camera_info and image, then its (empty) blobs unless told not.

        The blobs go out once speed_node has counted the camera_info, as in a
        graph, where they come a flow computation after it.
        """
        header = Header(stamp=seconds_to_stamp(T0 + k / FPS), frame_id='cam')
        counted = self.speed._image_count + 1
        self.info_pub.publish(CameraInfo(header=header, width=image.shape[1],
                                         height=image.shape[0]))
        self.image_pub.publish(numpy_to_image(image, 'bgr8', header))
        assert self.spin_until(lambda: self.speed._image_count == counted)
        if blobs:
            self.blobs_pub.publish(table_to_cloud(np.zeros(0, BLOB_DTYPE), header))
        self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        """Destroy both nodes."""
        self.executor.shutdown()
        self.speed.destroy_node()
        self.peer.destroy_node()


def image(k: int) -> np.ndarray:
    """Return a 48x64 BGR frame different for each ``k``."""
    return np.random.default_rng(k).integers(0, 256, (48, 64, 3), np.uint8)


def test_frames_numbered_on_camera_info_without_receiving_images(context):
    camera = Camera(context)
    try:
        assert camera.spin_until(lambda: camera.info_pub.get_subscription_count() >= 1
                                 and camera.blobs_pub.get_subscription_count() >= 1)
        # camera_info matched: image_raw is subscribed until the first camera_info, so a
        # source that waits for its image_raw subscribers waits for speed_node.
        assert camera.spin_until(lambda: camera.image_pub.get_subscription_count() >= 1)
        camera.frame(0, image(0), blobs=False)
        # Then no image_raw subscription: no frame is received only to be counted.
        assert camera.spin_until(lambda: camera.speed.image_sub is None
                                 and camera.image_pub.get_subscription_count() == 0)
        for k in range(1, 10):
            # Frame 3's blobs never come (dropped before blob_node): it keeps its index.
            camera.frame(k, image(k), blobs=k != 3)
        assert camera.spin_until(lambda: len(camera.indices) == 8)
        assert camera.indices == [1, 2, 4, 5, 6, 7, 8, 9]
        assert camera.image_pub.get_subscription_count() == 0
        assert camera.peer.count_subscribers('image_raw') == 0
        assert camera.speed.report()['frames'] == 10
        # The camera restarts: its new camera_info publisher gets image_raw held again
        # (it may wait for its subscribers before its first frame), until it publishes.
        camera.peer.destroy_publisher(camera.info_pub)
        assert camera.spin_until(lambda: camera.speed.info_sub.get_publisher_count() == 0)
        camera.info_pub = camera.peer.create_publisher(CameraInfo, 'camera_info',
                                                       reliable_qos(100))
        assert camera.spin_until(lambda: camera.image_pub.get_subscription_count() >= 1)
        camera.frame(10, image(10))
        assert camera.spin_until(lambda: camera.speed.image_sub is None
                                 and camera.image_pub.get_subscription_count() == 0)
        assert camera.spin_until(lambda: len(camera.indices) == 9)
        assert camera.indices[-1] == 10 and camera.speed.report()['frames'] == 11
    finally:
        camera.close()


def test_overlay_subscriber_brings_image_raw_back_and_gets_every_frame(context):
    camera = Camera(context)
    overlays: list[Image] = []
    try:
        assert camera.spin_until(lambda: camera.info_pub.get_subscription_count() >= 1
                                 and camera.blobs_pub.get_subscription_count() >= 1)
        camera.frame(0, image(0), blobs=False)
        assert camera.spin_until(lambda: camera.speed.image_sub is None)
        viewer = camera.peer.create_subscription(Image, 'overlay', overlays.append,
                                                 reliable_qos(100))
        assert camera.spin_until(lambda: camera.image_pub.get_subscription_count() >= 1
                                 and camera.speed.overlay_out.wanted())
        for k in range(1, 6):
            camera.frame(k, image(k))
        assert camera.spin_until(lambda: len(overlays) == 5)
        stamps = [seconds_to_stamp(T0 + k / FPS) for k in range(1, 6)]
        assert [m.header.stamp for m in overlays] == stamps
        # No blob, no track: each overlay is its own frame, drawn unchanged.
        for k, msg in zip(range(1, 6), overlays):
            np.testing.assert_array_equal(image_to_numpy(msg), image(k))
        assert camera.indices == [1, 2, 3, 4, 5]
        # The viewer leaves: image_raw is given up again.
        camera.peer.destroy_subscription(viewer)
        assert camera.spin_until(lambda: camera.speed.image_sub is None
                                 and camera.image_pub.get_subscription_count() == 0)
        camera.frame(6, image(6))
        assert camera.spin_until(lambda: len(camera.indices) == 6)
        assert camera.indices[-1] == 6 and camera.speed.report()['frames'] == 7
    finally:
        camera.close()
