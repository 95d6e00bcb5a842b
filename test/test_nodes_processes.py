"""
The executables as separate processes (and as one ``pipeline``), over loopback DDS.

The synthetic road of :mod:`nodes_synthetic` goes in with reliable QoS; the
speeds in the report must match the exact ones and the ``estimate`` tool's
result on the same frames; SIGINT ends every process with status 0 and a
complete report.
"""

import json
import os
from pathlib import Path
import signal
import subprocess

from diagnostic_msgs.msg import DiagnosticArray
from nodes_synthetic import FPS, FRAMES, frames, SEED_ARGS, SPEEDS_PX_S, write_frames
import numpy as np
from proc_utils import executable, running, stop, wait_for
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Header
from vspeed_ros.core.output.report import validate_report
from vspeed_ros.ros.codec import numpy_to_image, seconds_to_stamp
from vspeed_ros.ros.node_common import reliable_qos

# Lossless replay: reliable, and transient_local so that a link matched late on a loaded
# machine (flow_node to blob_node, say) still delivers every table from its history.
REPLAY = ['-p', 'qos.reliability:=reliable', '-p', 'qos.depth:=100',
          '-p', 'qos.durability:=transient_local', '-p', 'diagnostics.period_s:=0.2'] + SEED_ARGS


@pytest.fixture(scope='module')
def folder(tmp_path_factory) -> Path:
    """Return a folder with the synthetic frames as PNG files."""
    return write_frames(tmp_path_factory.mktemp('road') / 'frames')


@pytest.fixture(scope='module')
def estimate_speeds(folder, tmp_path_factory) -> list[float]:
    """Return the estimate tool's speeds on the same frames, fastest first."""
    report = tmp_path_factory.mktemp('estimate') / 'estimate.json'
    seed = Path(__file__).resolve().parents[1] / 'config' / 'vspeed_seed.yaml'
    proc = subprocess.run([executable('estimate'), str(folder), '--fps', str(FPS), '--report',
                           str(report), '--params', str(seed), '--quiet'],
                          capture_output=True, text=True, timeout=180, env=os.environ.copy())
    assert proc.returncode == 0, proc.stderr[-2000:]
    return sorted((v['speed_mps'] for v in json.loads(report.read_text())['vehicles']),
                  reverse=True)


class Observer:
    """A test node: publishes frames, counts vehicles, reads speed_node's diagnostics."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node('observer', context=self.context)
        qos = reliable_qos(100)
        qos.durability = DurabilityPolicy.TRANSIENT_LOCAL  # as the nodes under REPLAY
        self.image_pub = self.node.create_publisher(Image, 'image_raw', qos)
        self.vehicles: list[PointCloud2] = []
        self.node.create_subscription(PointCloud2, 'vehicles', self.vehicles.append, qos)
        self.speed_frames = -1
        self.speed_status: dict[str, str] = {}
        #: The last status of every node, by its name.
        self.status: dict[str, dict[str, str]] = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diagnostics, 50)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            self.status[status.name] = values
            if status.name.endswith('speed_node'):
                self.speed_status = values
                self.speed_frames = int(values['frames'])

    def linked(self, outputs: dict[str, str]) -> bool:
        """Tell whether each node's output has a matched subscription (its diagnostics)."""
        return all(int(self.status.get(node, {}).get(f'subscribers_{topic}', 0)) >= 1
                   for node, topic in outputs.items())

    def spin(self, seconds: float) -> None:
        """Process callbacks for up to ``seconds``."""
        self.executor.spin_once(timeout_sec=seconds)

    def close(self) -> None:
        """Destroy the node and its context."""
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def check_report(path: Path, estimate_speeds: list[float]) -> None:
    """Assert a node report is complete and its speeds are right."""
    report = json.loads(path.read_text())
    validate_report(report)
    speeds = sorted((v['speed_mps'] for v in report['vehicles']), reverse=True)
    assert len(speeds) == 2
    np.testing.assert_allclose(speeds, SPEEDS_PX_S, rtol=0.01)
    np.testing.assert_allclose(speeds, estimate_speeds, rtol=0.005)
    assert {v['last_frame'] for v in report['vehicles']} == {FRAMES - 1}


def test_separate_processes(tmp_path, estimate_speeds):
    report = tmp_path / 'separate.json'
    args = ['--ros-args'] + REPLAY
    observer = Observer()
    try:
        with running([executable('flow_node')] + args) as flow, \
                running([executable('blob_node')] + args) as blobs, \
                running([executable('speed_node')] + args + ['-p', f'report.path:={report}']) \
                as speed:
            node = observer.node
            # image_raw: flow_node, blob_node and speed_node (it numbers the frames on
            # image_raw by default; one frame lost before its match shifts every index).
            ready = wait_for(lambda: observer.image_pub.get_subscription_count() >= 3 and
                             node.count_subscribers('flow') >= 1 and
                             node.count_subscribers('blobs') >= 1 and
                             node.count_publishers('vehicles') >= 1, 90.0,
                             spin=observer.spin)
            assert ready, 'the nodes did not come up'
            # Every link matched from the writer's side too: a reader that joins a
            # transient-local writer late does not always get its history (Fast DDS
            # issue 3822), and flow_node -> blob_node then carried no frame at all.
            linked = wait_for(lambda: observer.linked({'/flow_node': 'flow',
                                                       '/blob_node': 'blobs'}), 60.0,
                              spin=observer.spin)
            assert linked, f'the node links did not match: {observer.status}'
            for k, image in enumerate(frames()):
                header = Header(stamp=seconds_to_stamp(500.0 + k / FPS), frame_id='road_cam')
                observer.image_pub.publish(numpy_to_image(image, 'mono8', header))
                observer.spin(0.005)
            if not wait_for(lambda: observer.speed_frames == FRAMES - 1, 90.0,
                            spin=observer.spin):
                # What each node said, to tell a lost frame from a refused one.
                names = ('flow_node', 'blob_node', 'speed_node')
                logs = {name: (stop(proc), proc.stderr.read()[-1500:])
                        for name, proc in zip(names, (flow, blobs, speed))}
                pytest.fail(f'speed_node saw {observer.speed_frames} of {FRAMES - 1} frames: '
                            f'{observer.status}; {logs}')
            assert all(m.header.frame_id == 'road_cam' for m in observer.vehicles)
            for proc in (flow, blobs, speed):
                assert stop(proc, signal.SIGINT) == 0, proc.stderr.read()[-2000:]
            log = speed.stderr.read()
            assert log.count('vehicle ') >= 2 and 'Traceback' not in log
    finally:
        observer.close()
    check_report(report, estimate_speeds)


def test_pipeline_process(tmp_path, folder, estimate_speeds):
    report = tmp_path / 'pipeline.json'
    observer = Observer()
    try:
        cmd = [executable('pipeline'), '--ros-args'] + REPLAY + [
            '-p', f'source:={folder}', '-p', f'fps:={FPS}', '-p', 'rate:=0.0',
            '-p', f'report.path:={report}']
        with running(cmd) as pipeline:
            assert wait_for(lambda: observer.speed_frames == FRAMES - 1, 120.0,
                            spin=observer.spin), f'speed_node saw {observer.speed_frames}'
            assert stop(pipeline, signal.SIGINT) == 0, pipeline.stderr.read()[-2000:]
            assert 'Traceback' not in pipeline.stderr.read()
    finally:
        observer.close()
    check_report(report, estimate_speeds)
