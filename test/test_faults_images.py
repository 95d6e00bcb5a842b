"""
Fault injection, malformed images: dropped before allocation, counted, logged sparingly.

Each malformed ``image_raw`` message of :mod:`fault_images` (length and step
lies, empty data, unknown or mismatched encodings, zero and enormous sizes)
must be refused by the codec without a large allocation, dropped by the
nodes, counted per cause in ``/diagnostics``, warned about once per cause
(then at most every 10 s), and the next good frame must be processed.
"""

import tracemalloc

from diagnostic_msgs.msg import DiagnosticArray
import fault_images
import numpy as np
from proc_utils import wait_for
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from vspeed_ros.ros import node_common
from vspeed_ros.ros.codec import image_to_numpy, ImageDecodeError, numpy_to_image
from vspeed_ros.ros.flow_node import FlowNode

# A refusal may allocate this much at most (the error message, small objects).
REFUSAL_BYTES = 64 * 1024


@pytest.fixture
def context():
    """Yield a private, initialised rclpy context."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('cause', sorted(fault_images.malformed()))
def test_codec_refuses_malformed_image_without_allocating(cause):
    msg = fault_images.malformed()[cause]
    tracemalloc.start()
    try:
        with pytest.raises(ImageDecodeError):
            image_to_numpy(msg)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < REFUSAL_BYTES


def test_codec_max_pixels_checked_before_the_data():
    # 5000 x 5000 declared with consistent data would be 25 MB; max_pixels 1e6 refuses it
    # on the header alone.
    msg = fault_images.image(width=5000, height=5000, step=5000, data=bytes(16))
    with pytest.raises(ImageDecodeError, match='max_pixels'):
        image_to_numpy(msg, max_pixels=1_000_000)


def test_codec_padded_step_is_a_good_frame():
    pixels = np.arange(6 * 8 * 3, dtype=np.uint8).reshape(6, 8, 3)
    padded = np.zeros((6, 8 * 3 + 7), np.uint8)
    padded[:, :24] = pixels.reshape(6, 24)
    msg = fault_images.image('bgr8', step=31, data=padded.tobytes())
    np.testing.assert_array_equal(image_to_numpy(msg), pixels)


class _Logger:
    """Collects warnings like an rclpy logger."""

    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warning(self, text: str) -> None:
        self.warnings.append(text)


def test_drop_counter_logs_each_cause_once_then_rate_limited(monkeypatch):
    clock = [100.0]
    monkeypatch.setattr(node_common.time, 'monotonic', lambda: clock[0])
    logger = _Logger()
    drops = node_common.DropCounter(logger)
    for _ in range(50):
        drops.drop('decode', 'bad step')
    drops.drop('stamp_backward', 'stamp went back')
    assert drops.counts == {'decode': 50, 'stamp_backward': 1}
    assert len(logger.warnings) == 2
    clock[0] += 9.0
    drops.drop('decode', 'bad step')
    assert len(logger.warnings) == 2
    clock[0] += 1.5
    drops.drop('decode', 'bad step')
    assert len(logger.warnings) == 3 and '52 so far' in logger.warnings[-1]
    assert drops.total == 53


def _good(k: int) -> Image:
    rng = np.random.default_rng(k)
    return numpy_to_image((rng.random((48, 64)) * 255).astype(np.uint8), 'mono8')


def _run_flow_node(context, messages, overrides=()):
    """Publish messages to a flow_node; return (node, flows received, last diagnostics)."""
    node = FlowNode(context=context, parameter_overrides=[
        Parameter('qos.reliability', value='reliable'), Parameter('qos.depth', value=100),
        Parameter('diagnostics.period_s', value=0.1), *overrides])
    logger = _Logger()
    node.diagnostics.drops._logger = logger
    peer = rclpy.create_node('fault_peer', context=context)
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    publisher = peer.create_publisher(Image, 'image_raw', qos)
    flows: list[Image] = []
    diagnostics: list[DiagnosticArray] = []
    peer.create_subscription(Image, 'flow', flows.append, qos)
    peer.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 50)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(peer)

    def spin(timeout: float) -> None:
        executor.spin_once(timeout_sec=timeout)

    try:
        assert wait_for(lambda: publisher.get_subscription_count() > 0
                        and node.flow_out.publisher.get_subscription_count() > 0, 10, spin=spin)
        n_good = 0
        for msg in messages:
            publisher.publish(msg)
            n_good += msg.encoding == 'mono8' and msg.width == 64
            spin(0.01)
        wanted = len(messages) - n_good
        assert wait_for(lambda: len(flows) >= n_good - 1
                        and node.diagnostics.drops.total >= wanted, 20, spin=spin)
        diagnostics.clear()
        assert wait_for(lambda: any(s.name.endswith('flow_node')
                                    for a in diagnostics for s in a.status), 5, spin=spin)
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()
    status = [s for a in diagnostics for s in a.status if s.name.endswith('flow_node')][-1]
    return node, flows, {kv.key: kv.value for kv in status.values}, logger


def test_flow_node_drops_malformed_frames_and_processes_the_next(context):
    bad = fault_images.malformed()
    messages = [_good(0)] + [m for m in bad.values() for _ in range(3)] + [_good(1), _good(2)]
    node, flows, values, logger = _run_flow_node(context, messages)
    # good0 -> good1 and good1 -> good2: the bad frames in between change nothing.
    assert len(flows) == 2
    assert node.diagnostics.drops.total == 3 * len(bad)
    assert int(values['dropped']) == 3 * len(bad)
    assert sum(int(v) for k, v in values.items() if k.startswith('dropped_')) == 3 * len(bad)
    # One warning per cause key, not one per frame.
    assert len(logger.warnings) == len(node.diagnostics.drops.counts)


def test_flow_node_drops_non_camera_encodings_on_image_raw(context):
    flow_like = numpy_to_image(np.zeros((48, 64, 2), np.float32), '32FC2')
    depth_like = numpy_to_image(np.zeros((48, 64), np.float32), '32FC1')
    messages = [_good(0), flow_like, depth_like, _good(1), _good(2)]
    node, flows, values, _ = _run_flow_node(context, messages)
    assert node.diagnostics.drops.total == 2
    # The float frames never became the "previous frame" of the flow.
    assert len(flows) == 2


def test_flow_node_has_max_pixels(context):
    big = numpy_to_image(np.zeros((100, 200), np.uint8), 'mono8')
    messages = [_good(0), big, _good(1), _good(2)]
    node, flows, values, _ = _run_flow_node(
        context, messages, [Parameter('max_pixels', value=64 * 48)])
    assert node.diagnostics.drops.total == 1
    assert len(flows) == 2
