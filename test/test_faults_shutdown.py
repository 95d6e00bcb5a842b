"""
Fault injection, shutdown: SIGINT and SIGTERM mid-run to the nodes, pipeline, bag_record, estimate.

The node graph (intake_node on a looping folder, flow_node, blob_node,
speed_node writing a report), a ``pipeline`` in its own namespace and a
``bag_record`` of ``/vehicles`` run until vehicles flow; then each gets the
signal. Each must exit with status 0 and no traceback, the reports must be
complete JSON and the bag readable. ``estimate`` interrupted mid-run writes
its report of the frames so far and exits with its documented status 130.
"""

import json
import signal
import subprocess

import cv2
import nodes_synthetic
from proc_utils import executable, stop, wait_for
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2

from vspeed_ros.core.output.report import validate_report
from vspeed_ros.ros.bag_io import BagReader

SIGNALS = (signal.SIGINT, signal.SIGTERM)


@pytest.fixture
def context():
    """Yield a private, initialised rclpy context."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def _start(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait(proc: subprocess.Popen, timeout: float = 30.0) -> int | None:
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        return None


def _ros(*params: str) -> list[str]:
    return ['--ros-args', *[a for p in params for a in ('-p', p)]]


@pytest.mark.slow
@pytest.mark.parametrize('sig', SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_signal_mid_run_exits_cleanly_with_outputs_complete(sig, context, tmp_path):
    frames = nodes_synthetic.write_frames(tmp_path / 'frames')
    report, pipeline_report = tmp_path / 'report.json', tmp_path / 'pipeline.json'
    bag = tmp_path / 'vehicles_bag'
    source = [f'source:={frames}', 'loop:=true', f'fps:={nodes_synthetic.FPS}']
    procs = {
        'intake_node': _start([executable('intake_node'), *_ros(*source)]),
        'flow_node': _start([executable('flow_node')]),
        'blob_node': _start([executable('blob_node')]),
        'speed_node': _start([executable('speed_node'), *_ros(f'report.path:={report}')]),
        'pipeline': _start([executable('pipeline'), *_ros(
            *source, f'report.path:={pipeline_report}'), '-r', '__ns:=/p']),
        'bag_record': _start([executable('bag_record'), '-o', str(bag), '--quiet',
                              '/vehicles:sensor_msgs/msg/PointCloud2']),
    }
    listener = rclpy.create_node('shutdown_listener', context=context)
    got = {'/vehicles': 0, '/p/vehicles': 0}
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    for topic in got:
        listener.create_subscription(
            PointCloud2, topic, lambda msg, t=topic: got.__setitem__(t, got[t] + 1), qos)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(listener)
    try:
        # Mid-run: bag_record subscribed (a second subscriber of /vehicles), then 50 more
        # vehicle tables from each graph (2 s: the graph shows bag_record's reader before
        # speed_node's writer has matched it, by up to a second on a loaded machine).
        assert wait_for(lambda: listener.count_subscribers('/vehicles') >= 2, 90,
                        spin=lambda t: executor.spin_once(timeout_sec=t))
        got.update(dict.fromkeys(got, 0))
        running = wait_for(lambda: min(got.values()) >= 50 or any(
            p.poll() is not None for p in procs.values()), 90,
            spin=lambda t: executor.spin_once(timeout_sec=t))
        assert running and all(p.poll() is None for p in procs.values()), \
            {n: p.poll() for n, p in procs.items()}
        # One signal each, all at once (a second Ctrl-C is another story).
        for proc in procs.values():
            proc.send_signal(sig)
        status = {name: _wait(proc) for name, proc in procs.items()}
    finally:
        for proc in procs.values():
            stop(proc, signal.SIGKILL)
        executor.shutdown()
        listener.destroy_node()
    errors = {name: proc.stderr.read() for name, proc in procs.items()}
    # The lines that explain a failure (not the per-vehicle log).
    problems = {name: [line for line in err.splitlines() if 'vehicle ' not in line
                       and 'rosout' not in line][-5:] for name, err in errors.items()}
    assert status == dict.fromkeys(procs, 0), (status, problems)
    assert not [name for name, err in errors.items() if 'Traceback' in err], errors
    for path in (report, pipeline_report):
        document = json.loads(path.read_text())
        validate_report(document)
        assert document['frames'] > 0
    with BagReader(bag) as reader:
        assert reader.message_count > 0
        assert sum(1 for _ in reader.messages()) == reader.message_count


@pytest.mark.parametrize('sig', SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_estimate_interrupted_keeps_its_report(sig, tmp_path):
    video = tmp_path / 'long.avi'
    images = nodes_synthetic.frames(40)
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*'MJPG'), 25.0, (160, 120))
    for k in range(600):
        writer.write(cv2.cvtColor(images[k % 40], cv2.COLOR_GRAY2BGR))
    writer.release()
    report = tmp_path / 'report.json'
    proc = _start([executable('estimate'), str(video), '--report', str(report)])
    try:
        line = proc.stderr.readline()
        while line and 'estimate: frame' not in line:
            line = proc.stderr.readline()
        assert line, 'estimate ended before its first progress line'
        proc.send_signal(sig)
        status = _wait(proc)
    finally:
        stop(proc, signal.SIGKILL)
    err = proc.stderr.read()
    assert status == 130, err
    assert 'Traceback' not in err
    document = json.loads(report.read_text())
    validate_report(document)
    assert 0 < document['frames'] < 600
