"""
Fault injection, tampered CDR: on every input topic, and inside bags.

Serialised messages whose length fields say 0xFFFFFFFF (or another lie) or
that are cut short are published as raw bytes on ``image_raw``, ``flow`` and
``blobs``; messages that decode but whose contents lie (PointCloud2 sizes and
fields) follow. No node may crash or allocate without bound: each still
processes the good messages that come after. The same tampered messages in a
bag are skipped and counted by ``bag_play`` and ``estimate``.
"""

import json
import resource
import struct

import nodes_synthetic
import numpy as np
from proc_utils import executable, running, wait_for
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image, PointCloud2, PointField
from std_msgs.msg import Header

from vspeed_ros.cli import estimate
from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.ros.bag_io import BagWriter, image_cdr
from vspeed_ros.ros.blob_node import BlobNode
from vspeed_ros.ros.codec import numpy_to_image, seconds_to_stamp, table_to_cloud
from vspeed_ros.ros.flow_node import FlowNode
from vspeed_ros.ros.speed_node import SpeedNode

# Growth of the test process's peak resident memory allowed over the whole test.
MAX_RSS_GROWTH_MB = 150
LIES = (0xFFFFFFFF, 0x7FFFFFFF, 0x10000000)
# Bytes of a message tampered word by word.
HEAD_BYTES = 160


@pytest.fixture
def context():
    """Yield a private, initialised rclpy context."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def tampered(raw: bytes) -> list[bytes]:
    """
    Return variants of a CDR message: every aligned word set to each lie, and truncations.

    Parameters
    ----------
    raw : bytes
        A valid serialised message.

    Returns
    -------
    list of bytes
        The tampered messages.

    """
    variants = []
    # The length and size fields all lie in the first words (data follows them).
    for offset in range(4, min(len(raw), HEAD_BYTES) - 3, 4):
        for lie in LIES:
            bad = bytearray(raw)
            bad[offset:offset + 4] = struct.pack('<I', lie)
            variants.append(bytes(bad))
    variants += [raw[:n] for n in range(0, len(raw), max(1, len(raw) // 12))]
    return variants


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _header(seconds: float) -> Header:
    return Header(stamp=seconds_to_stamp(seconds), frame_id='camera')


def _lying_clouds() -> list[PointCloud2]:
    """PointCloud2 messages that deserialise but whose sizes or fields lie."""
    # Stamps one second apart: none is dropped for its stamp before it is decoded.
    clouds = []
    lies = ({'width': 2 ** 31}, {'height': 2 ** 31}, {'point_step': 0},
            {'point_step': 2 ** 31}, {'row_step': 2 ** 32 - 1}, {'row_step': 0},
            {'data': b''}, {'fields': []},
            {'fields': [PointField(name='u', offset=0, datatype=99, count=1)]},
            {'is_bigendian': True, 'data': b'\x01'})
    for k, change in enumerate(lies):
        cloud = table_to_cloud(np.zeros(2, BLOB_DTYPE), _header(10.0 + k))
        for key, value in change.items():
            setattr(cloud, key, value)
        clouds.append(cloud)
    clouds.append(table_to_cloud(np.zeros(2, BLOB_DTYPE), _header(10.0 + len(clouds))))
    return clouds


def test_tampered_cdr_on_every_input_topic(context):
    # transient_local on both sides: a link whose reader matches after the writer did
    # (a loaded machine) still delivers every message from the writer's history.
    reliable = [Parameter('qos.reliability', value='reliable'),
                Parameter('qos.depth', value=200),
                Parameter('qos.durability', value='transient_local')]
    flow = FlowNode(context=context, parameter_overrides=reliable)
    blobs = BlobNode(context=context, parameter_overrides=reliable)
    speed = SpeedNode(context=context, parameter_overrides=reliable)
    peer = rclpy.create_node('tamper_peer', context=context)
    qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    publishers = {'image_raw': peer.create_publisher(Image, 'image_raw', qos),
                  'flow': peer.create_publisher(Image, 'flow', qos),
                  'blobs': peer.create_publisher(PointCloud2, 'blobs', qos)}
    executor = SingleThreadedExecutor(context=context)
    for node in (flow, blobs, speed, peer):
        executor.add_node(node)

    def spin(timeout: float) -> None:
        executor.spin_once(timeout_sec=timeout)

    images = nodes_synthetic.frames(3)
    good = {
        'image_raw': [numpy_to_image(images[k], 'mono8', _header(1.0 + k / 25)) for k in (0, 1)],
        'flow': [numpy_to_image(np.zeros((120, 160, 2), np.float32), '32FC2', _header(2.0))],
        'blobs': [table_to_cloud(np.zeros(0, BLOB_DTYPE), _header(30.0 + k)) for k in (0, 1)],
    }
    rss0 = _rss_mb()
    try:
        # image_raw reaches flow_node and speed_node (two subscriptions).
        assert wait_for(lambda: publishers['image_raw'].get_subscription_count() >= 2 and
                        publishers['flow'].get_subscription_count() >= 1 and
                        publishers['blobs'].get_subscription_count() >= 1, 10, spin=spin)
        # The lying clouds first: a tampered stamp that still decodes (up to
        # 2^31 - 1 s) would make any later one a backward stamp, dropped before
        # it is decoded.
        for cloud in _lying_clouds():
            publishers['blobs'].publish(cloud)
            spin(0.0)
        for topic, publisher in publishers.items():
            for raw in tampered(serialize_message(good[topic][0])):
                publisher.publish(raw)
                spin(0.0)
        for topic, messages in good.items():
            for msg in messages:
                publishers[topic].publish(msg)
        # Every node still processes good input after the tampered one.
        assert wait_for(lambda: flow.diagnostics.frames >= 1 and blobs.diagnostics.frames >= 1
                        and speed.diagnostics.frames >= 2, 20, spin=spin)
        # The lying clouds that decoded were counted (the valid one was processed).
        assert speed.diagnostics.drops.counts.get('blobs', 0) >= len(_lying_clouds()) - 1, \
            speed.diagnostics.drops.counts
    finally:
        executor.shutdown()
        for node in (flow, blobs, speed, peer):
            node.destroy_node()
    assert _rss_mb() - rss0 < MAX_RSS_GROWTH_MB


def _tampered_images(raw: bytes, frame_id: str, n_data: int) -> list[bytes]:
    """Length fields of an Image set to lies, and truncations (no other bytes change)."""
    encoding_len_at = 12 + 4 + (len(frame_id) + 1 + 3) // 4 * 4 + 8
    data_len_at = len(raw) - n_data - 4
    variants = []
    for offset in (12, encoding_len_at, data_len_at):
        for lie in LIES:
            bad = bytearray(raw)
            bad[offset:offset + 4] = struct.pack('<I', lie)
            variants.append(bytes(bad))
    return variants + [raw[:n] for n in (0, 3, 11, 30, len(raw) // 2, len(raw) - 1)]


@pytest.fixture
def tampered_bag(tmp_path):
    """Write a bag of synthetic frames with tampered messages among them; (path, good, bad)."""
    path = tmp_path / 'tampered_bag'
    images = nodes_synthetic.frames(12)
    n_bad = 0
    with BagWriter(path) as writer:
        writer.add_topic('/image_raw', 'sensor_msgs/msg/Image')
        for k, image in enumerate(images):
            stamp = int(1e9 + k * 1e9 / nodes_synthetic.FPS)
            raw = image_cdr(image, 'mono8', stamp, 'camera')
            writer.write('/image_raw', stamp, raw)
            if k == 4:
                for j, bad in enumerate(_tampered_images(raw, 'camera', image.size)):
                    writer.write('/image_raw', stamp + j + 1, bad)
                    n_bad += 1
    return path, len(images), n_bad


def test_estimate_skips_tampered_bag_messages(tampered_bag, tmp_path, capsys):
    path, n_good, _ = tampered_bag
    report = tmp_path / 'report.json'
    status = estimate.main([str(path), '--report', str(report), '--quiet'])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert 'Traceback' not in captured.err
    assert json.loads(report.read_text())['frames'] == n_good


def test_bag_play_skips_tampered_messages(tampered_bag, context):
    path, n_good, n_bad = tampered_bag
    listener = rclpy.create_node('tamper_listener', context=context)
    received: list[Image] = []
    qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
    listener.create_subscription(Image, '/image_raw', received.append, qos)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(listener)
    try:
        with running([executable('bag_play'), str(path), '--rate', '20', '--quiet',
                      '--wait-for', '/image_raw', '--wait-timeout', '30']) as proc:
            assert wait_for(lambda: proc.poll() is not None, 60,
                            spin=lambda t: executor.spin_once(timeout_sec=t))
            wait_for(lambda: len(received) >= n_good, 5,
                     spin=lambda t: executor.spin_once(timeout_sec=t))
            err = proc.stderr.read()
        assert proc.returncode == 0, err
    finally:
        executor.shutdown()
        listener.destroy_node()
    assert 'Traceback' not in err
    assert f'skipped {n_bad} corrupt' in err
    assert len(received) == n_good
