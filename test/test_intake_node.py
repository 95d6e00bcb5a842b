"""Tests of intake_node: in-process with a private Context, and its command line."""

import os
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

from vspeed_ros.ros.codec import image_to_numpy
from vspeed_ros.ros.intake_node import IntakeNode, validate_update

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
    listener.create_subscription(Image, 'image_raw', got['image'].append, qos)
    listener.create_subscription(CameraInfo, 'camera_info', got['info'].append, qos)
    listener.create_subscription(DiagnosticArray, '/diagnostics', got['diag'].append, 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(listener)
    try:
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
