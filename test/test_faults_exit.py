"""
Fault injection, exits: a bad --params-file, SIGINT to bag_play and to speed_node with live tracks.

* Every node main (and ``bag_play``) given a missing ``--params-file`` or
  one with YAML aliases (which rcl refuses) prints one line naming the file
  and exits 1, with no traceback.
* ``bag_play`` interrupted by SIGINT while publishing exits 0 with no
  traceback (the publish that the signal's context shutdown breaks is part
  of Ctrl-C).
* ``speed_node`` stopped by SIGINT with a live track logs the vehicle and
  writes the report, without "Failed to publish log message to rosout".
"""

import json
import select
import signal
import subprocess
import sys
import time

import numpy as np
from proc_utils import executable, stop, wait_for
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.core.output.report import validate_report
from vspeed_ros.ros.bag_io import BagWriter
from vspeed_ros.ros.codec import numpy_to_image, table_to_cloud

ALIAS_YAML = ('/**:\n  ros__parameters: &common\n    qos.depth: 5\n'
              'other:\n  ros__parameters: *common\n')
MAINS = ('intake_node', 'flow_node', 'blob_node', 'speed_node', 'pipeline')


@pytest.fixture
def context():
    """Yield a private, initialised rclpy context."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def _image_bag(path, image: np.ndarray, count: int):
    """Write a bag of ``count`` bgr8 or mono8 copies of ``image`` on /image_raw, 1 ms apart."""
    encoding = 'bgr8' if image.ndim == 3 else 'mono8'
    raw = serialize_message(numpy_to_image(image, encoding))
    with BagWriter(path) as writer:
        writer.add_topic('/image_raw', 'sensor_msgs/msg/Image')
        for k in range(count):
            writer.write('/image_raw', k * 1_000_000, raw)
    return path


def _bad_params_files(tmp_path):
    """Return a missing params file and one with YAML aliases."""
    aliases = tmp_path / 'aliases.yaml'
    aliases.write_text(ALIAS_YAML)
    return [tmp_path / 'missing.yaml', aliases]


@pytest.mark.parametrize('name', MAINS)
def test_bad_params_file_is_one_line_and_exit_1(name, tmp_path):
    for path in _bad_params_files(tmp_path):
        result = subprocess.run([executable(name), '--ros-args', '--params-file', str(path)],
                                capture_output=True, text=True, timeout=30)
        assert result.returncode == 1, result.stderr
        assert 'Traceback' not in result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1, result.stderr
        assert lines[0].startswith(f'{name}: ') and str(path) in lines[0]


def test_bag_play_bad_params_file(tmp_path):
    bag = _image_bag(tmp_path / 'bag', np.zeros((4, 4), np.uint8), 1)
    for path in _bad_params_files(tmp_path):
        result = subprocess.run([executable('bag_play'), str(bag), '--ros-args',
                                 '--params-file', str(path)],
                                capture_output=True, text=True, timeout=30)
        assert result.returncode == 1, result.stderr
        assert 'Traceback' not in result.stderr
        assert str(path) in result.stderr.strip().splitlines()[-1]


def _wait_for_line(proc: subprocess.Popen, text: str, timeout: float) -> bool:
    """Read the child's stderr until a line containing ``text``, at most ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stderr], [], [], max(0.0, deadline - time.monotonic()))
        if not ready:
            return False
        line = proc.stderr.readline()
        if not line:
            return False
        if text in line:
            return True
    return False


def _ignore_sigint() -> None:
    """Ignore SIGINT in the child before it starts (what a shell does for `cmd &`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def test_bag_play_sigint_while_publishing_exits_0(tmp_path):
    # HD frames played unchecked as fast as possible in a loop: bag_play spends most of
    # its time in publish, where the signal's context shutdown makes the publish fail.
    # Started as a shell starts a background job (`bag_play ... &`: SIGINT ignored by
    # Python), the only sign of the signal is that failing publish, every time.
    bag = _image_bag(tmp_path / 'bag', np.zeros((720, 1280, 3), np.uint8), 20)
    for _ in range(3):
        proc = subprocess.Popen([executable('bag_play'), str(bag), '--loop', '--no-check',
                                 '--rate', '1000'],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                preexec_fn=_ignore_sigint)
        try:
            assert _wait_for_line(proc, '300 messages published', 30)
            status = stop(proc, signal.SIGINT)
        finally:
            if proc.poll() is None:
                proc.kill()
        err = proc.stderr.read()
        assert status == 0, err
        assert 'Traceback' not in err and 'RCLError' not in err, err


def _blob(k: int) -> np.ndarray:
    """Return the one-blob table of frame k: a 20x10 box moving 4 px/frame."""
    table = np.zeros(1, BLOB_DTYPE)
    x0 = 20.0 + 4.0 * k
    table[0] = (x0 + 10, 50, x0, 45, 20, 10, 200, 4, 0, 0)
    return table


def test_speed_node_sigint_logs_vehicle_without_rosout_error(tmp_path, context):
    report = tmp_path / 'report.json'
    proc = subprocess.Popen([executable('speed_node'), '--ros-args',
                             '-p', f'report.path:={report}'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    node = rclpy.create_node('blob_source', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(PointCloud2, 'blobs', qos)
    tracked = {}
    sub = node.create_subscription(
        PointCloud2, 'vehicles',
        lambda msg: tracked.__setitem__(msg.header.stamp.nanosec, msg.width), qos)
    try:
        # Both directions matched (each side's own view) before the first table.
        assert wait_for(lambda: pub.get_subscription_count() > 0
                        and sub.get_publisher_count() > 0, 30,
                        spin=lambda t: executor.spin_once(timeout_sec=t))
        for k in range(30):
            header = Header(frame_id='camera')
            header.stamp.sec, header.stamp.nanosec = 100, k * 25_000_000
            pub.publish(table_to_cloud(_blob(k), header))
        last = 29 * 25_000_000
        assert wait_for(lambda: last in tracked, 30,
                        spin=lambda t: executor.spin_once(timeout_sec=t))
        assert tracked[last] == 1  # the track is alive when the signal comes
        status = stop(proc, signal.SIGINT)
    finally:
        if proc.poll() is None:
            proc.kill()
        executor.shutdown()
        node.destroy_node()
    out, err = proc.communicate(timeout=10)
    logs = out + err
    assert status == 0, logs
    assert 'Failed to publish log message' not in logs, logs
    assert 'Traceback' not in logs, logs
    assert 'vehicle 1: 160.0 px/s' in logs, logs
    data = json.loads(report.read_text())
    validate_report(data)
    assert [v['id'] for v in data['vehicles']] == [1]


if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-q']))


# A node main whose timer meets what a SIGINT inside a take gives: the signal
# reaches Python's handler while rclpy converts a message, the conversion
# fails with a plain RuntimeError, and rclpy.ok() still reads True.
_TAKE_RACE = """
import signal, sys
import rclpy
from vspeed_ros.ros.node_main import run_nodes

def make_nodes():
    node = rclpy.create_node('take_race')

    def tick():
        if sys.argv[1] == 'signal':
            try:
                signal.getsignal(signal.SIGINT)(signal.SIGINT, None)
            except KeyboardInterrupt:
                pass
        raise RuntimeError('Unable to convert call argument 0 to Python object')

    node.create_timer(0.05, tick)
    return [node]

sys.exit(run_nodes(make_nodes, ['take_race'], 'take_race', 'test', []))
"""


@pytest.mark.parametrize('signalled,status', [(True, 0), (False, 1)])
def test_a_take_broken_by_sigint_is_a_shutdown_and_without_it_an_error(signalled, status):
    result = subprocess.run([sys.executable, '-c', _TAKE_RACE,
                             'signal' if signalled else 'none'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == status, result.stderr
    assert ('Unable to convert' in result.stderr) == (not signalled), result.stderr
