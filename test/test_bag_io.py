"""Tests of vspeed_ros.ros.bag_io: writing and reading both storages, and every bad bag."""

import sys

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo, Image

from vspeed_ros.ros.bag_io import BagError, BagReader, BagWriter, camera_info_cdr, image_cdr, \
    iter_image_frames
from vspeed_ros.ros.codec import camera_info_fields

STORAGES = ['mcap', 'sqlite3']
CAL = {'image_width': 8, 'image_height': 6,
       'camera_matrix': {'data': [10, 0, 4, 0, 10, 3, 0, 0, 1]}}


def write_bag(path, storage, n=5, corrupt=(), with_info=True):
    """Bag of n 6x8 bgr8 frames, frame k has value k and stamp k/25 s."""
    with BagWriter(path, storage) as writer:
        writer.add_topic('/image_raw', 'sensor_msgs/msg/Image')
        if with_info:
            writer.add_topic('/camera_info', 'sensor_msgs/msg/CameraInfo')
        for k in range(n):
            stamp = k * 40_000_000
            raw = image_cdr(np.full((6, 8, 3), k, np.uint8), 'bgr8', stamp, 'cam')
            if k in corrupt:
                raw = raw[:40]
            writer.write('/image_raw', stamp, raw)
            if with_info:
                writer.write('/camera_info', stamp,
                             camera_info_cdr(camera_info_fields(CAL), stamp, 'cam'))
    return path


@pytest.mark.parametrize('storage', STORAGES)
def test_frames_read_back_with_header_stamps(tmp_path, storage):
    bag = write_bag(tmp_path / 'bag', storage)
    frames = iter_image_frames(bag)
    assert frames.topic == '/image_raw' and frames.count == 5
    got = list(frames)
    assert [int(f.image[0, 0, 0]) for f in got] == [0, 1, 2, 3, 4]
    assert [f.index for f in got] == [0, 1, 2, 3, 4]
    np.testing.assert_allclose([f.stamp for f in got], np.arange(5) * 0.04)
    assert got[0].image.shape == (6, 8, 3) and frames.dropped == 0


@pytest.mark.parametrize('storage', STORAGES)
def test_messages_are_rclpy_compatible(tmp_path, storage):
    with BagReader(write_bag(tmp_path / 'bag', storage)) as bag:
        assert bag.topics['/image_raw'].count == 5
        assert bag.topics['/camera_info'].msgtype == 'sensor_msgs/msg/CameraInfo'
        messages = list(bag.messages())
    assert [m[2] for m in messages] == sorted(m[2] for m in messages)
    image = deserialize_message(messages[0][3], Image)
    assert (image.width, image.height, image.encoding, image.header.frame_id) == \
        (8, 6, 'bgr8', 'cam')
    info = deserialize_message([m for m in messages if m[0] == '/camera_info'][1][3], CameraInfo)
    assert list(info.k) == [10, 0, 4, 0, 10, 3, 0, 0, 1]
    assert info.header.stamp.nanosec == 40_000_000


def test_corrupt_messages_are_dropped_and_counted(tmp_path):
    frames = iter_image_frames(write_bag(tmp_path / 'bag', 'mcap', corrupt=(2,)))
    got = list(frames)
    assert [f.index for f in got] == [0, 1, 3, 4]
    assert frames.dropped == 1 and 'message 2' in frames.last_error


def test_bag_io_does_not_import_rclpy(tmp_path):
    import subprocess
    code = ('import sys; from vspeed_ros.ros import bag_io; '
            'print("rclpy" in sys.modules)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, timeout=60)
    assert out.stdout.strip() == 'False'


def _truncate(path, storage):
    data = next(p for p in path.iterdir() if p.suffix in ('.mcap', '.db3'))
    data.write_bytes(data.read_bytes()[:data.stat().st_size // 2])


@pytest.mark.parametrize('make,match', [
    (lambda p: p, 'does not exist'),
    (lambda p: p.mkdir() or p, 'empty directory'),
    (lambda p: (p.mkdir(), (p / 'x.txt').write_text('x')) and p, 'no metadata.yaml'),
    (lambda p: (write_bag(p, 'mcap'), (p / 'metadata.yaml').write_text('a: [')) and p,
     'broken metadata.yaml'),
    (lambda p: (write_bag(p, 'mcap'), (p / 'metadata.yaml').write_text('x: 1')) and p,
     'broken metadata.yaml'),
    (lambda p: (write_bag(p, 'mcap'), _truncate(p, 'mcap')) and p, 'truncated'),
    (lambda p: (write_bag(p, 'sqlite3'), _truncate(p, 'sqlite3')) and p, 'truncated'),
])
def test_bad_bags_give_one_line_errors_naming_the_bag(tmp_path, make, match):
    path = make(tmp_path / 'bag')
    with pytest.raises(BagError, match=match) as info:
        iter_image_frames(path)
    assert str(path) in str(info.value) and '\n' not in str(info.value)


def test_topic_problems(tmp_path):
    path = tmp_path / 'bag'
    with BagWriter(path, 'mcap') as writer:
        writer.add_topic('/image_raw', 'sensor_msgs/msg/Image')
        writer.add_topic('/chatter', 'std_msgs/msg/String')
    with pytest.raises(BagError, match='topic /image_raw has no messages'):
        iter_image_frames(path)
    with pytest.raises(BagError, match='/chatter has type std_msgs/msg/String'):
        iter_image_frames(path, 'chatter')
    with pytest.raises(BagError, match="no topic 'nothing'"):
        iter_image_frames(path, 'nothing')
    with pytest.raises(BagError, match='unknown message type foo_msgs/msg/Bar'):
        BagWriter(tmp_path / 'other', 'mcap').add_topic('/x', 'foo_msgs/msg/Bar')
    with pytest.raises(BagError, match='exists'):
        BagWriter(path, 'mcap')
    with pytest.raises(BagError, match='unknown storage'):
        BagWriter(tmp_path / 'third', 'rosbag1')
