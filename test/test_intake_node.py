"""Tests of intake_node: in-process with a private Context, and its command line."""

import os
import re
import subprocess

import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from proc_utils import executable, wait_for
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image

from vspeed_ros.ros.codec import image_to_numpy, numpy_to_image
from vspeed_ros.ros.intake_node import IntakeNode, validate_update, waits_for_subscribers

FPS = 20.0
N_FRAMES = 8


@pytest.fixture
def video(tmp_path):
    path = tmp_path / 'clip.avi'
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), FPS, (64, 48))
    for k in range(N_FRAMES):
        writer.write(np.full((48, 64, 3), 25 * k, np.uint8))
    writer.release()
    return path


@pytest.fixture
def calibration(tmp_path):
    path = tmp_path / 'cal.yaml'
    path.write_text('image_width: 32\nimage_height: 24\n'
                    'camera_matrix: {rows: 3, cols: 3, data: [40, 0, 16, 0, 40, 12, 0, 0, 1]}\n')
    return path


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def _run_intake(context, overrides, n_expected):
    """Spin intake with a reliable listener until it is done; return what was received."""
    node = IntakeNode(context=context, parameter_overrides=overrides)
    listener = rclpy.create_node('listener', context=context)
    got = {'image': [], 'info': [], 'diag': []}
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    listener.create_subscription(CameraInfo, 'camera_info', got['info'].append, qos)
    listener.create_subscription(DiagnosticArray, '/diagnostics', got['diag'].append, 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(listener)
    try:
        # The node waits for image_raw's subscriber only: camera_info must be matched
        # first (writer side), or its first messages may go out before discovery ends.
        assert wait_for(lambda: node.info_pub.get_subscription_count() >= 1, 30,
                        spin=lambda t: executor.spin_once(timeout_sec=t))
        listener.create_subscription(Image, 'image_raw', got['image'].append, qos)
        assert wait_for(node.done.done, 60, spin=lambda t: executor.spin_once(timeout_sec=t))
        # Statuses published while the file was read say less than the final one.
        got['diag'].clear()
        wait_for(lambda: len(got['image']) >= n_expected and got['diag'], 10,
                 spin=lambda t: executor.spin_once(timeout_sec=t))
        # Nothing more arrives after the end: the last frame is never republished.
        wait_for(lambda: False, 0.3, spin=lambda t: executor.spin_once(timeout_sec=t))
    finally:
        executor.shutdown()
        node.destroy_node()
        listener.destroy_node()
    return node, got


def test_file_frames_published_once_with_file_timing(context, video, calibration):
    overrides = [Parameter('source', value=str(video)), Parameter('rate', value=0.0),
                 Parameter('exit_when_done', value=True), Parameter('frame_id', value='cam7'),
                 Parameter('width', value=32), Parameter('grayscale', value=True),
                 Parameter('calibration_path', value=str(calibration))]
    node, got = _run_intake(context, overrides, N_FRAMES)
    images = got['image']
    assert len(images) == N_FRAMES and node.published == N_FRAMES
    decoded = [image_to_numpy(m) for m in images]
    assert all(m.encoding == 'mono8' and (m.width, m.height) == (32, 24) for m in images)
    assert [round(float(d.mean()) / 25) for d in decoded] == list(range(N_FRAMES))
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in images]
    # Stamps: start time + presentation time, 1/fps apart (to the nanosecond).
    assert np.diff(stamps).tolist() == [10**9 // int(FPS)] * (N_FRAMES - 1)
    assert {m.header.frame_id for m in images} == {'cam7'}
    assert len(got['info']) == N_FRAMES
    assert list(got['info'][0].k) == [40, 0, 16, 0, 40, 12, 0, 0, 1]
    assert got['info'][3].header == images[3].header
    # Only this node's statuses: other nodes of the run may share /diagnostics.
    mine = [st for msg in got['diag'] for st in msg.status if 'intake_node' in st.name]
    assert mine, [st.name for msg in got['diag'] for st in msg.status]
    status = mine[-1]
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.OK
    assert values['frames_published'] == str(N_FRAMES) and values['dropped'] == '0'


def test_camera_info_without_calibration_is_uncalibrated_one_per_frame(context, video):
    # speed_node can number the frames on camera_info (frame_index.topic) without one.
    overrides = [Parameter('source', value=str(video)), Parameter('rate', value=0.0),
                 Parameter('exit_when_done', value=True), Parameter('width', value=32)]
    node, got = _run_intake(context, overrides, N_FRAMES)
    images, infos = got['image'], got['info']
    assert len(images) == len(infos) == N_FRAMES
    assert [i.header for i in infos] == [m.header for m in images]
    assert {(i.width, i.height) for i in infos} == {(32, 24)}
    assert all(not any(i.k) and not any(i.p) and not any(i.r) and not list(i.d)
               for i in infos)


def test_start_end_frames(context, video):
    overrides = [Parameter('source', value=str(video)), Parameter('rate', value=0.0),
                 Parameter('exit_when_done', value=True), Parameter('start_frame', value=2),
                 Parameter('end_frame', value=5)]
    _, got = _run_intake(context, overrides, 3)
    assert [round(float(image_to_numpy(m).mean()) / 25) for m in got['image']] == [2, 3, 4]
    assert got['image'][0].encoding == 'bgr8'


def test_parameter_updates_validated(context, video):
    node = IntakeNode(context=context, parameter_overrides=[
        Parameter('source', value=str(video)), Parameter('rate', value=0.0)])
    try:
        result = node.set_parameters([Parameter('frame_id', value='  ')])[0]
        assert not result.successful and 'frame_id' in result.reason
        assert node.get_parameter('frame_id').value == 'camera'
        result = node.set_parameters([Parameter('rate', value=-1.0)])[0]
        assert not result.successful
        result = node.set_parameters([Parameter('source', value='other.avi')])[0]
        assert not result.successful and 'read-only' in result.reason
        assert node.set_parameters([Parameter('rate', value=2.5)])[0].successful
        assert node.values['rate'] == 2.5
    finally:
        node.destroy_node()


def test_validate_update_is_pure():
    current = {'rate': 1.0, 'width': 0, 'height': 0, 'frame_id': 'camera'}
    assert validate_update({'rate': 0.0}, current)['rate'] == 0.0
    assert current['rate'] == 1.0
    with pytest.raises(ValueError, match='parameter rate'):
        validate_update({'rate': float('nan')}, current)
    with pytest.raises(ValueError, match='parameter height'):
        validate_update({'height': -2}, current)


def test_bad_source_refused(context, tmp_path):
    with pytest.raises(ValueError, match='missing.avi'):
        IntakeNode(context=context, parameter_overrides=[
            Parameter('source', value=str(tmp_path / 'missing.avi'))])
    with pytest.raises(ValueError, match='parameter source'):
        IntakeNode(context=context)


def _run(*args):
    return subprocess.run([executable('intake_node'), *args], env=os.environ.copy(),
                          capture_output=True, text=True, timeout=60)


def test_help_lists_parameters_without_ros():
    proc = _run('--help')
    assert proc.returncode == 0
    for name in ('source', 'rate', 'loop', 'exit_when_done', 'qos.reliability', 'max_pixels'):
        assert f'  {name} (' in proc.stdout


def test_bad_source_one_line_error(tmp_path):
    proc = _run('--ros-args', '-p', f'source:={tmp_path / "none.mp4"}')
    assert proc.returncode == 1 and 'Traceback' not in proc.stderr
    assert 'none.mp4: no such file' in proc.stderr.strip().splitlines()[-1]


def test_waits_for_subscribers_decides_by_source_kind():
    # auto: files, folders and replayed topics wait; live cameras and streams do not.
    assert waits_for_subscribers('auto', 'clip.mp4', live=False)
    assert waits_for_subscribers('auto', 'topic:/replay/image_raw', live=False)
    assert not waits_for_subscribers('auto', '/dev/video0', live=True)
    assert not waits_for_subscribers('auto', 'rtsp://cam/stream', live=True)
    assert waits_for_subscribers('always', 'rtsp://cam/stream', live=True)
    assert not waits_for_subscribers('never', 'clip.mp4', live=False)


def _frame_numbers(images):
    """Return the frame index each received image encodes (25 * index grey)."""
    return [round(float(image_to_numpy(m).mean()) / 25) for m in images]


@pytest.mark.parametrize('source_kind', ['file', 'topic'])
def test_first_frame_waits_for_every_subscriber(context, video, source_kind):
    # The file played at its own rate (best effort), or a replayed topic republished:
    # nothing goes out while only one of the two subscribers is there, then the second
    # subscriber too gets every frame from frame 0.
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    feeder = rclpy.create_node('feeder', context=context)
    replay = feeder.create_publisher(Image, '/replay/image_raw', qos)
    source = str(video) if source_kind == 'file' else 'topic:/replay/image_raw'
    node = IntakeNode(context=context, parameter_overrides=[
        Parameter('source', value=source), Parameter('rate', value=4.0),
        Parameter('qos.reliability', value='reliable'), Parameter('qos.depth', value=100),
        Parameter('wait_for_subscribers.count', value=2)])
    first = rclpy.create_node('first', context=context)
    second = rclpy.create_node('second', context=context)
    got = {'first': [], 'second': []}
    first.create_subscription(Image, 'image_raw', got['first'].append, qos)
    executor = SingleThreadedExecutor(context=context)
    for n in (feeder, node, first, second):
        executor.add_node(n)
    spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731
    try:
        assert wait_for(lambda: node.image_pub.get_subscription_count() == 1, 30, spin=spin)
        # One of two: the node holds the first frame (a replay stays unsubscribed).
        wait_for(lambda: False, 1.0, spin=spin)
        assert node.published == 0 and not got['first']
        assert replay.get_subscription_count() == 0
        assert node.status_message == 'waiting for 2 subscriber(s) of image_raw'
        second.create_subscription(Image, 'image_raw', got['second'].append, qos)
        if source_kind == 'topic':
            assert wait_for(lambda: replay.get_subscription_count() == 1, 30, spin=spin)
            for k in range(N_FRAMES):
                replay.publish(numpy_to_image(np.full((48, 64, 3), 25 * k, np.uint8), 'bgr8'))
        assert wait_for(lambda: len(got['second']) == N_FRAMES, 30, spin=spin)
        assert wait_for(lambda: len(got['first']) == N_FRAMES, 10, spin=spin)
        assert _frame_numbers(got['first']) == list(range(N_FRAMES))
        assert _frame_numbers(got['second']) == list(range(N_FRAMES))
    finally:
        executor.shutdown()
        for n in (node, first, second, feeder):
            n.destroy_node()


def test_wait_times_out_and_starts_anyway(context, video):
    # timeout_s: with one subscriber of two, the frames start after the timeout.
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    node = IntakeNode(context=context, parameter_overrides=[
        Parameter('source', value=str(video)), Parameter('rate', value=4.0),
        Parameter('qos.reliability', value='reliable'), Parameter('qos.depth', value=100),
        Parameter('wait_for_subscribers.count', value=2),
        Parameter('wait_for_subscribers.timeout_s', value=1.0)])
    listener = rclpy.create_node('listener', context=context)
    images = []
    listener.create_subscription(Image, 'image_raw', images.append, qos)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(listener)
    try:
        assert wait_for(lambda: len(images) == N_FRAMES, 60,
                        spin=lambda t: executor.spin_once(timeout_sec=t))
        assert _frame_numbers(images) == list(range(N_FRAMES))
    finally:
        executor.shutdown()
        node.destroy_node()
        listener.destroy_node()


FAULT_CLIP = ('faults', 'bgslibrary_demo_48x48.avi')


@pytest.mark.parametrize('exit_when_done', ['true', 'false'])
def test_decoder_crash_on_a_file_ends_the_node_with_status_1(shared_data, exit_when_done):
    # OpenCV's bundled FFmpeg corrupts the heap on this clip: its decoder child dies
    # (where glibc notices varies, so the frame is any of the clip's 51).
    clip = shared_data.joinpath(*FAULT_CLIP)
    proc = _run('--ros-args', '-p', f'source:={clip}', '-p', 'decoder:=opencv', '-p',
                'rate:=100.0', '-p', 'wait_for_subscribers.mode:=never', '-p',
                f'exit_when_done:={exit_when_done}')
    assert proc.returncode == 1 and 'Traceback' not in proc.stderr, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    found = re.fullmatch(
        rf'intake_node: source {clip}: opencv decoder killed by signal \d+ \(SIG[A-Z]+\) '
        r'at frame (\d+)(: .*)?', last)
    assert found and 0 <= int(found.group(1)) <= 51, proc.stderr


def test_same_file_decoded_by_pyav_ends_with_status_0(shared_data):
    # The control: PyAV decodes the clip's 51 frames and the node ends normally.
    clip = shared_data.joinpath(*FAULT_CLIP)
    proc = _run('--ros-args', '-p', f'source:={clip}', '-p', 'rate:=100.0', '-p',
                'wait_for_subscribers.mode:=never', '-p', 'exit_when_done:=true')
    assert proc.returncode == 0, proc.stderr
    assert f'finished {clip}: 51 frames' in proc.stderr, proc.stderr
