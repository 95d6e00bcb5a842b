"""
Fault injection, streams: an HTTP MJPEG camera that stalls, goes down and comes back resized.

intake_node reads the stream of :mod:`mjpeg_server` (127.0.0.1 only) and must
report ERROR on ``/diagnostics`` while the stream is down, never republish an
old frame, reconnect with backoff (not in a tight loop), and resume at the
new resolution; a stalled read gives up after ``read_timeout_s``.
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from mjpeg_server import level_serial, LEVELS, MjpegServer
from proc_utils import wait_for
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from vspeed_ros.ros.codec import image_to_numpy
from vspeed_ros.ros.intake_node import IntakeNode

READ_TIMEOUT_S = 1.0


@pytest.fixture
def context():
    """Yield a private, initialised rclpy context."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def _intake_status(arrays: list[DiagnosticArray]) -> list[DiagnosticStatus]:
    return [s for a in arrays for s in a.status if s.name.endswith('intake_node')]


def test_stream_stall_outage_and_resize(context):
    with MjpegServer(size=(64, 48), fps=20.0) as server:
        node = IntakeNode(context=context, parameter_overrides=[
            Parameter('source', value=server.url),
            Parameter('open_timeout_s', value=READ_TIMEOUT_S),
            Parameter('read_timeout_s', value=READ_TIMEOUT_S),
            Parameter('qos.reliability', value='reliable'),
            Parameter('qos.depth', value=100),
            Parameter('diagnostics.period_s', value=0.1)])
        listener = rclpy.create_node('stream_listener', context=context)
        images: list[Image] = []
        diagnostics: list[DiagnosticArray] = []
        qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        listener.create_subscription(Image, 'image_raw', images.append, qos)
        listener.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 50)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(listener)

        def spin(timeout: float) -> None:
            executor.spin_once(timeout_sec=timeout)

        def last_level() -> bytes | None:
            status = _intake_status(diagnostics)
            return status[-1].level if status else None

        try:
            # 1. Streaming.
            assert wait_for(lambda: len(images) >= 10, 30, spin=spin)
            # 2. Stall: the read gives up after read_timeout_s and the node says ERROR.
            server.set_mode('stall')
            diagnostics.clear()
            assert wait_for(lambda: last_level() == DiagnosticStatus.ERROR,
                            READ_TIMEOUT_S + 5.0, spin=spin), 'no ERROR while stalled'
            during_stall = len(images)
            # 3. Down: still ERROR, reconnect attempts spaced by backoff.
            server.set_mode('down')
            requests0 = server.requests
            wait_for(lambda: False, 3.0, spin=spin)
            attempts = server.requests - requests0
            assert 1 <= attempts <= 8, f'{attempts} reconnect attempts in 3 s'
            assert last_level() == DiagnosticStatus.ERROR
            assert len(images) == during_stall, 'a frame was published while the stream was down'
            # 4. Back, at another resolution.
            server.set_mode('serve', size=(96, 72))
            assert wait_for(lambda: images and images[-1].width == 96 and len(
                [m for m in images if m.width == 96]) >= 5, 30, spin=spin)
            diagnostics.clear()
            assert wait_for(lambda: last_level() == DiagnosticStatus.OK, 5, spin=spin)
            values = {kv.key: kv.value for kv in _intake_status(diagnostics)[-1].values}
            assert int(values['reconnects']) >= 1
            assert int(values['resolution_changes']) >= 1
        finally:
            executor.shutdown()
            node.destroy_node()
            listener.destroy_node()
    # Never an old frame again: stamps strictly increase and every frame's
    # serial number differs from the one before it.
    stamps = [m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for m in images]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    serials = [level_serial(image_to_numpy(m)) for m in images]
    assert all((b - a) % LEVELS != 0 for a, b in zip(serials, serials[1:]))
    assert {(m.width, m.height) for m in images} == {(64, 48), (96, 72)}
