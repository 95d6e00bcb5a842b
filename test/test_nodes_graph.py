"""The nodes in one process on a private context: topics, headers, speeds, drops, pipeline."""

import json
from pathlib import Path
import time

from diagnostic_msgs.msg import DiagnosticArray
from nodes_synthetic import FPS, FRAMES, frames, SEED, SPEEDS_PX_S, write_frames
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from vspeed_ros.core.formats.tables import BLOB_DTYPE, VEHICLE_DTYPE
from vspeed_ros.core.intake.frame import Frame
from vspeed_ros.core.output.report import validate_report
from vspeed_ros.core.pipeline.frame_pipeline import MotionPipeline
from vspeed_ros.ros import flow_node as flow_module
from vspeed_ros.ros.blob_node import BlobNode
from vspeed_ros.ros.codec import cloud_to_table, image_to_numpy, numpy_to_image, \
    seconds_to_stamp
from vspeed_ros.ros.flow_node import FlowNode
from vspeed_ros.ros.node_common import reliable_qos
from vspeed_ros.ros.pipeline import Pipeline
from vspeed_ros.ros.speed_node import SpeedNode

T0 = 1000.0
RELIABLE = [Parameter('qos.reliability', value='reliable'), Parameter('qos.depth', value=100)]
RELIABLE += [Parameter(name, value=value) for name, value in SEED.items()]


def reference_speeds(count: int = FRAMES) -> list[float]:
    """Return the core pipeline's vehicle speeds on the synthetic frames, fastest first."""
    core = MotionPipeline(SEED)
    finished = []
    for k, image in enumerate(frames(count)):
        finished += core.process(Frame(image, T0 + k / FPS, k)).finished
    finished += core.finish()
    return sorted((core.tracking.vehicle_entry(h)['speed_mps'] for h in finished),
                  reverse=True)


class Graph:
    """flow, blob and speed nodes plus a source/sink node, on one executor."""

    def __init__(self, context: Context, report: Path, viz: bool = True) -> None:
        self.nodes = [FlowNode(context=context, parameter_overrides=RELIABLE),
                      BlobNode(context=context, parameter_overrides=RELIABLE),
                      SpeedNode(context=context, parameter_overrides=RELIABLE + [
                          Parameter('report.path', value=str(report))])]
        self.io = Node('test_io', context=context)
        qos = reliable_qos(100)
        self.image_pub = self.io.create_publisher(Image, 'image_raw', qos)
        self.got: dict[str, list] = {}
        topics = [('flow', Image), ('flow_magnitude', Image), ('motion_mask', Image),
                  ('blobs', PointCloud2), ('vehicles', PointCloud2), ('markers', MarkerArray),
                  ('overlay', Image), ('/diagnostics', DiagnosticArray)]
        if viz:
            topics.append(('flow_viz', Image))
        for topic, kind in topics:
            self.got[topic] = []
            self.io.create_subscription(kind, topic, self.got[topic].append, qos)
        self.executor = SingleThreadedExecutor(context=context)
        for node in self.nodes + [self.io]:
            self.executor.add_node(node)

    def spin_until(self, predicate, timeout: float) -> bool:
        """Spin until ``predicate()`` holds or ``timeout`` seconds pass."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def connected(self) -> bool:
        """Tell whether every link of the graph is matched."""
        links = [(self.image_pub, 2)]
        flow, blobs, speed = self.nodes
        links += [(flow.flow_out.publisher, 2), (blobs.blobs_out.publisher, 2),
                  (speed.vehicles_out.publisher, 1), (speed.overlay_out.publisher, 1)]
        return all(pub.get_subscription_count() >= n for pub, n in links)

    def publish(self, image: np.ndarray, k: int, encoding: str = 'mono8') -> None:
        """Publish frame ``k`` and let the graph process it."""
        header = Header(stamp=seconds_to_stamp(T0 + k / FPS), frame_id='road_cam')
        self.image_pub.publish(numpy_to_image(image, encoding, header))
        self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        """Destroy every node (speed_node writes its report)."""
        for node in self.nodes + [self.io]:
            node.destroy_node()


@pytest.fixture
def context():
    """Yield a private, initialised rclpy context."""
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


@pytest.fixture(scope='module')
def reference():
    """Return the core pipeline's speeds on the synthetic frames."""
    return reference_speeds()


def run_graph(context, tmp_path, viz=True):
    """Feed every synthetic frame through a graph; return it (still open) and the report."""
    report = tmp_path / 'report.json'
    graph = Graph(context, report, viz)
    assert graph.spin_until(graph.connected, 20.0), 'graph did not connect'
    for k, image in enumerate(frames()):
        graph.publish(image, k)
    outputs = ['flow', 'flow_magnitude', 'motion_mask', 'blobs', 'vehicles', 'overlay']
    assert graph.spin_until(lambda: all(len(graph.got[t]) >= FRAMES - 1 for t in outputs), 60.0)
    return graph, report


def test_graph_measures_known_speeds_and_keeps_headers(context, tmp_path, reference):
    graph, report_path = run_graph(context, tmp_path)
    try:
        stamps = {seconds_to_stamp(T0 + k / FPS).sec * 10 ** 9 +
                  seconds_to_stamp(T0 + k / FPS).nanosec for k in range(FRAMES)}
        # Frame 0 has no flow: every output exists for frames 1..N-1.
        for topic in ('flow', 'flow_magnitude', 'motion_mask', 'blobs', 'vehicles',
                      'flow_viz', 'overlay'):
            msgs = graph.got[topic]
            assert len(msgs) == FRAMES - 1, topic
            for msg in msgs:
                assert msg.header.frame_id == 'road_cam', topic
                assert msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec in stamps
        flow = image_to_numpy(graph.got['flow'][5])
        magnitude = image_to_numpy(graph.got['flow_magnitude'][5])
        assert graph.got['flow'][5].encoding == '32FC2' and flow.shape == (120, 160, 2)
        np.testing.assert_allclose(magnitude, flow[..., 0] ** 2 + flow[..., 1] ** 2,
                                   rtol=1e-5, atol=1e-6)
        mask = image_to_numpy(graph.got['motion_mask'][5])
        assert set(np.unique(mask)) <= {0, 255} and mask.any()
        assert graph.got['flow_viz'][5].encoding == 'bgr8'
        assert graph.got['overlay'][5].encoding == 'bgr8'
        assert len(cloud_to_table(graph.got['blobs'][20], BLOB_DTYPE)) == 2
        live = cloud_to_table(graph.got['vehicles'][-1], VEHICLE_DTYPE)
        assert len(live) == 2
        assert graph.got['markers'][-1].markers[0].header.frame_id == 'road_cam'
        assert graph.spin_until(lambda: any(
            s.name == '/speed_node' for a in graph.got['/diagnostics'] for s in a.status), 5.0)
        status = [s for a in graph.got['/diagnostics'] for s in a.status
                  if s.name == '/speed_node'][-1]
        values = {kv.key: kv.value for kv in status.values}
        # Both vehicles are still in view: live, none reported, none continued.
        assert (values['live_tracks'], values['vehicles_reported'],
                values['tracks_stitched']) == ('2', '0', '0')
    finally:
        graph.close()
    report = json.loads(report_path.read_text())
    validate_report(report)
    speeds = sorted((v['speed_mps'] for v in report['vehicles']), reverse=True)
    assert len(speeds) == 2
    np.testing.assert_allclose(speeds, SPEEDS_PX_S, rtol=0.01)
    np.testing.assert_allclose(speeds, reference, rtol=0.005)
    assert {v['first_frame'] for v in report['vehicles']} == {1}
    assert report['frames'] == FRAMES and report['fps'] == pytest.approx(FPS)
    assert report['units'] == 'px'
    assert report_path.with_suffix('.csv').read_text().count('\n') == 3


def test_flow_viz_only_computed_when_subscribed(context, tmp_path, monkeypatch):
    calls = []
    original = flow_module.flow_to_bgr
    monkeypatch.setattr(flow_module, 'flow_to_bgr',
                        lambda *args: calls.append(1) or original(*args))
    graph, _ = run_graph(context, tmp_path, viz=False)
    graph.close()
    assert calls == []


def test_broken_frames_dropped_and_counted(context, tmp_path):
    graph = Graph(context, tmp_path / 'r.json')
    try:
        assert graph.spin_until(graph.connected, 20.0)
        images = frames(6)
        graph.publish(images[0], 0)
        bad = numpy_to_image(images[1], 'mono8', Header(stamp=seconds_to_stamp(T0 + 0.04)))
        bad.encoding = 'yuv422'
        graph.image_pub.publish(bad)
        short = numpy_to_image(images[1], 'mono8', Header(stamp=seconds_to_stamp(T0 + 0.04)))
        short.data = bytes(short.data)[:-7]
        graph.image_pub.publish(short)
        for k in range(1, 6):
            graph.publish(images[k], k)
        flow, _, speed = graph.nodes
        assert graph.spin_until(lambda: len(graph.got['vehicles']) == 5, 20.0)
        assert flow.diagnostics.drops.counts == {'decode': 2}
        # A repeated stamp is dropped by the tracking step and counted per cause.
        speed.process_blobs(np.zeros(0, BLOB_DTYPE), Header(stamp=seconds_to_stamp(T0 + 0.2)))
        # speed_node saw the two broken images too (for the overlay).
        assert speed.diagnostics.drops.counts == {'overlay_image': 2, 'stamp_duplicate': 1}
        status = flow.diagnostics.status()
        values = {kv.key: kv.value for kv in status.values}
        assert values['dropped_decode'] == '2' and values['frames'] == '5'
        assert status.level == status.WARN
    finally:
        graph.close()


def test_pipeline_in_process_matches_separate_nodes(context, tmp_path, reference):
    folder = write_frames(tmp_path / 'frames')
    report_path = tmp_path / 'pipeline.json'
    pipe = Pipeline(context=context, parameter_overrides=RELIABLE + [
        Parameter('source', value=str(folder)), Parameter('fps', value=FPS),
        Parameter('rate', value=0.0), Parameter('exit_when_done', value=True),
        Parameter('report.path', value=str(report_path))])
    executor = SingleThreadedExecutor(context=context)
    for node in pipe.nodes:
        executor.add_node(node)
    try:
        executor.spin_until_future_complete(pipe.done, timeout_sec=60.0)
        assert pipe.done.done(), 'pipeline did not finish the folder'
        assert pipe.speed.frames == FRAMES - 1
    finally:
        for node in reversed(pipe.nodes):
            node.destroy_node()
    report = json.loads(report_path.read_text())
    validate_report(report)
    speeds = sorted((v['speed_mps'] for v in report['vehicles']), reverse=True)
    np.testing.assert_allclose(speeds, SPEEDS_PX_S, rtol=0.01)
    np.testing.assert_allclose(speeds, reference, rtol=0.005)
    assert {v['first_frame'] for v in report['vehicles']} == {1}
    assert {v['last_frame'] for v in report['vehicles']} == {FRAMES - 1}
