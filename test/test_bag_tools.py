"""Tests of bag_play, bag_record and video_to_bag as processes (loopback DDS only)."""

import os
import signal
import subprocess

import cv2
import numpy as np
from proc_utils import executable, running, stop, wait_for
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.typesys import get_types_from_msg
from sensor_msgs.msg import Image
from test_bag_io import write_bag

from vspeed_ros.ros.bag_io import BagReader, BagWriter, iter_image_frames, typestore

STORAGES = ['mcap', 'sqlite3']


def run_tool(name, *args, timeout=60):
    """Run an installed tool to completion; return (rc, stderr)."""
    proc = subprocess.run([executable(name), *map(str, args)], env=os.environ.copy(),
                          capture_output=True, text=True, timeout=timeout)
    return proc.returncode, proc.stderr


@pytest.fixture
def ros_context():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bag_test_listener', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def _listen(node, topic, received):
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    return node.create_subscription(Image, topic, received.append, qos)


@pytest.mark.parametrize('storage', STORAGES)
def test_bag_play_delivers_every_message_in_order(tmp_path, storage, ros_context):
    node, executor = ros_context
    bag = write_bag(tmp_path / 'bag', storage, n=20, with_info=False)
    received = []
    _listen(node, '/cam1/image_raw', received)
    with running([executable('bag_play'), str(bag), '--until-subscribed', '--rate', '4',
                  '--remap', '/image_raw:=/cam1/image_raw', '--wait-timeout', '30']) as proc:
        assert wait_for(lambda: proc.poll() is not None, 60, spin=lambda t:
                        executor.spin_once(timeout_sec=t))
        wait_for(lambda: len(received) == 20, 10, spin=lambda t: executor.spin_once(timeout_sec=t))
        assert proc.returncode == 0, proc.stderr.read()
    assert [int(m.data[0]) for m in received] == list(range(20))
    assert [m.header.stamp.nanosec for m in received] == [k * 40_000_000 for k in range(20)]


@pytest.mark.parametrize('storage', STORAGES)
def test_bag_record_reads_back_identically(tmp_path, storage):
    source = write_bag(tmp_path / 'source', 'mcap', n=15)
    out = tmp_path / 'recorded'
    with running([executable('bag_record'), '-o', str(out), '-s', storage,
                  '/image_raw:sensor_msgs/msg/Image',
                  '/camera_info:sensor_msgs/msg/CameraInfo']) as recorder:
        rc, err = run_tool('bag_play', source, '--until-subscribed', '--rate', '5')
        assert rc == 0, err
        # SIGTERM closes the bag like Ctrl-C: metadata written, nothing lost.
        assert stop(recorder, signal.SIGTERM) == 0, recorder.stderr.read()
    with BagReader(source) as a, BagReader(out) as b:
        assert {t: (i.msgtype, i.count) for t, i in a.topics.items()} == \
            {t: (i.msgtype, i.count) for t, i in b.topics.items()}
        for topic, info in a.topics.items():
            # Same content, message for message (CDR padding bytes may differ).
            original = [_canonical(m[3], info.msgtype) for m in a.messages([topic])]
            recorded = [_canonical(m[3], info.msgtype) for m in b.messages([topic])]
            assert recorded == original
    assert (out / 'metadata.yaml').is_file()


def _canonical(raw, msgtype):
    """Deserialise and serialise again: the bytes of the content, padding zeroed."""
    store = typestore()
    return bytes(store.serialize_cdr(store.deserialize_cdr(raw, msgtype), msgtype))


def _unknown_type_bag(path):
    store = typestore()
    store.register(get_types_from_msg('int32 value', 'vspeed_test_msgs/msg/Thing'))
    with BagWriter(path, 'mcap') as writer:
        writer.add_topic('/thing', 'vspeed_test_msgs/msg/Thing')
        writer.write('/thing', 1, bytes(store.serialize_cdr(
            store.types['vspeed_test_msgs/msg/Thing'](value=3), 'vspeed_test_msgs/msg/Thing')))
    return path


def _truncated(path, storage):
    write_bag(path, storage)
    data = next(p for p in path.iterdir() if p.suffix in ('.mcap', '.db3'))
    data.write_bytes(data.read_bytes()[:data.stat().st_size // 2])
    return path


def _empty_topic(path):
    with BagWriter(path, 'sqlite3') as writer:
        writer.add_topic('/image_raw', 'sensor_msgs/msg/Image')
    return path


@pytest.mark.parametrize('make,extra,match', [
    (lambda p: p, [], 'does not exist'),
    (lambda p: p.mkdir() or p, [], 'empty directory'),
    (lambda p: (write_bag(p, 'mcap'), (p / 'metadata.yaml').write_text('{: ]')) and p, [],
     'broken metadata.yaml'),
    (lambda p: _truncated(p, 'mcap'), [], 'truncated'),
    (lambda p: _truncated(p, 'sqlite3'), [], 'truncated'),
    (_unknown_type_bag, [], 'unknown message type vspeed_test_msgs/msg/Thing'),
    (_empty_topic, ['--topics', '/image_raw'], 'topic /image_raw has no messages'),
    (_empty_topic, [], 'has no messages'),
])
def test_bag_play_bad_input_one_line_error(tmp_path, make, extra, match):
    path = make(tmp_path / 'bag')
    rc, err = run_tool('bag_play', path, *extra)
    assert rc != 0
    assert 'Traceback' not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and str(path) in lines[0] and match in lines[0], err


def test_bag_play_skips_and_counts_corrupt_messages(tmp_path, ros_context):
    node, executor = ros_context
    bag = write_bag(tmp_path / 'bag', 'mcap', n=6, corrupt=(1, 4), with_info=False)
    received = []
    _listen(node, '/image_raw', received)
    with running([executable('bag_play'), str(bag), '--until-subscribed']) as proc:
        assert wait_for(lambda: proc.poll() is not None, 60, spin=lambda t:
                        executor.spin_once(timeout_sec=t))
        wait_for(lambda: len(received) == 4, 10, spin=lambda t: executor.spin_once(timeout_sec=t))
        err = proc.stderr.read()
    assert proc.returncode == 0, err
    assert [int(m.data[0]) for m in received] == [0, 2, 3, 5]
    assert 'skipped 2 corrupt' in err


def test_video_to_bag_keeps_video_timing(tmp_path):
    video = tmp_path / 'clip.avi'
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*'MJPG'), 20.0, (32, 24))
    for k in range(8):
        writer.write(np.full((24, 32, 3), 30 * k, np.uint8))
    writer.release()
    cal = tmp_path / 'cal.yaml'
    cal.write_text('image_width: 32\nimage_height: 24\n'
                   'camera_matrix: {rows: 3, cols: 3, data: [30, 0, 16, 0, 30, 12, 0, 0, 1]}\n')
    out = tmp_path / 'bag'
    rc, err = run_tool('video_to_bag', video, '-o', out, '--calibration', cal, '-s', 'sqlite3')
    assert rc == 0, err
    frames = list(iter_image_frames(out))
    np.testing.assert_allclose([f.stamp for f in frames], np.arange(8) / 20.0, atol=1e-9)
    assert [round(float(f.image.mean()) / 30) for f in frames] == list(range(8))
    with BagReader(out) as bag:
        assert bag.topics['/camera_info'].count == 8
        log_times = [m[2] for m in bag.messages(['/image_raw'])]
        raw = next(bag.messages(['/image_raw']))[3]
    assert log_times == [round(k / 20.0 * 1e9) for k in range(8)]
    assert deserialize_message(raw, Image).encoding == 'bgr8'


def test_video_to_bag_simulate_directory(tmp_path):
    writer = cv2.VideoWriter(str(tmp_path / 'video.avi'), cv2.VideoWriter_fourcc(*'MJPG'),
                             10.0, (16, 12))
    for k in range(3):
        writer.write(np.full((12, 16, 3), 60 * k, np.uint8))
    writer.release()
    (tmp_path / 'calibration_extrinsics.yaml').write_text(
        'image_width: 16\nimage_height: 12\n'
        'camera_matrix: {rows: 3, cols: 3, data: [9, 0, 8, 0, 9, 6, 0, 0, 1]}\n')
    rc, err = run_tool('video_to_bag', tmp_path, '-o', tmp_path / 'bag')
    assert rc == 0, err
    with BagReader(tmp_path / 'bag') as bag:
        assert bag.topics['/image_raw'].count == 3
        assert bag.topics['/camera_info'].count == 3


@pytest.mark.parametrize('args,match', [
    (['missing.avi'], 'missing.avi: no such file'),
    (['clip.avi', '--calibration', 'nocal.yaml'], 'nocal.yaml'),
])
def test_video_to_bag_bad_input(tmp_path, args, match):
    (tmp_path / 'clip.avi').write_text('not a video')
    rc, err = run_tool('video_to_bag', *[str(tmp_path / a) if '.' in a else a for a in args],
                       '-o', tmp_path / 'out')
    assert rc == 1 and 'Traceback' not in err
    assert len(err.strip().splitlines()) == 1 and match in err
