"""
Tests fed by recorded roads: a rendered scene as a bag, replayed into the four node processes.

A 3.5 s scene with one vehicle in each direction and exact truth is turned
into a bag (mcap and sqlite3), played with ``bag_play`` into ``intake_node``
-> ``flow_node`` -> ``blob_node`` -> ``speed_node`` (separate processes,
loopback DDS, reliable QoS), ``vehicles`` is recorded with ``bag_record``,
and the speeds are checked against the truth and against ``estimate`` on
the same bag. Then ``demo`` runs end to end on the same scene.
"""

import contextlib
import json
import math
import os
from pathlib import Path
import subprocess
import sys

import cv2
import numpy as np
from proc_utils import executable, stop, wait_for
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import PointCloud2

from vspeed_ros.cli import demo, estimate, simulate, video_to_bag
from vspeed_ros.core.formats.tables import VEHICLE_DTYPE
from vspeed_ros.core.output.report import accuracy_table, read_truth_csv, validate_report
from vspeed_ros.core.render.presets import preset_dict
from vspeed_ros.core.render.scene import scene_from_dict
from vspeed_ros.ros.bag_io import BagReader
from vspeed_ros.ros.codec import cloud_to_table
from vspeed_ros.ros.node_common import reliable_qos

STORAGES = ['mcap', 'sqlite3']
NODES = ('intake_node', 'flow_node', 'blob_node', 'speed_node')
#: Bound reached on this scene: every vehicle within 3 % of its true speed
#: (measured 0.1 % forward, 1.6 % backward at the old 0.7 m centroid height;
#: estimate on this video with the footprint-relative height: 0.03 %, 0.48 %).
TRUTH_PCT = 3.0
#: The same bag through estimate: the same vehicles, speeds within 0.5 %.
SAME_PCT = 0.5
#: Longest wait for starting, connecting and draining, in seconds.
TIMEOUT = 90.0
FRAMES = 105


def scene_dict() -> dict:
    """Return the test scene: the demo road, 3.5 s, 54 km/h forward and backward."""
    data = preset_dict('demo')
    data.update(name='replay_test', frames=FRAMES, seed=11)
    data['vehicles'] = [
        {'id': 1, 'speed_mps': 15.0, 'direction': 'forward', 'x0': -5.0, 't0': 0.0},
        {'id': 2, 'speed_mps': 15.0, 'direction': 'backward', 'x0': 50.0, 't0': 0.0},
    ]
    return data


@pytest.fixture(scope='module')
def scene(tmp_path_factory) -> Path:
    """Render the scene once: video.avi, calibrations, truth.csv, scene.yaml."""
    folder = tmp_path_factory.mktemp('scene')
    simulate.simulate(scene_from_dict(scene_dict()), folder, progress=False)
    return folder


class Probe:
    """A listener on a private context: counts ``vehicles`` and sees the graph."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node('replay_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.tables: list[np.ndarray] = []
        self.node.create_subscription(
            PointCloud2, '/vehicles',
            lambda msg: self.tables.append(cloud_to_table(msg, VEHICLE_DTYPE)),
            reliable_qos(100))

    def spin(self, seconds: float) -> None:
        """Serve callbacks once (at most ``seconds``)."""
        self.executor.spin_once(timeout_sec=seconds)

    def wired(self) -> bool:
        """Tell whether every link of the chain and the recorder have met."""
        node = self.node
        return (node.count_subscribers(demo.REPLAY_TOPIC) >= 1
                and node.count_subscribers('/image_raw') >= 2
                and node.count_subscribers('/flow') >= 1
                and node.count_subscribers('/blobs') >= 1
                and node.count_subscribers('/vehicles') >= 2
                and node.count_publishers('/vehicles') >= 1)

    def close(self) -> None:
        """Shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def spawn(stack: contextlib.ExitStack, name: str, args: list, log: Path) -> subprocess.Popen:
    """Start an installed program logging to ``log``; it is stopped when ``stack`` closes."""
    handle = stack.enter_context(open(log, 'wb'))
    proc = subprocess.Popen([executable(name), *map(str, args)], env=os.environ.copy(),
                            stdout=handle, stderr=subprocess.STDOUT)
    stack.callback(stop, proc)
    return proc


@pytest.fixture(scope='module', params=STORAGES)
def replay(request, scene, tmp_path_factory) -> dict:
    """
    Replay the scene's bag through the four node processes, recording ``vehicles``.

    Returns the bag, the speed_node report, the probe's tables and the
    recorded bag.
    """
    storage = request.param
    work = tmp_path_factory.mktemp(f'replay_{storage}')
    bag = work / 'bag'
    assert video_to_bag.main([str(scene / 'video.avi'), '-o', str(bag), '-s', storage,
                              '-c', str(scene / 'calibration_extrinsics.yaml'),
                              '--quiet']) == 0
    report = work / 'report.json'
    params = demo.write_node_parameters(work / 'params.yaml',
                                        scene / 'calibration_extrinsics.yaml', report, str(bag))
    recorded = work / 'vehicles_bag'
    probe = Probe()
    with contextlib.ExitStack() as stack:
        stack.callback(probe.close)
        nodes = {name: spawn(stack, name, ['--ros-args', '--params-file', params],
                             work / f'{name}.log') for name in NODES}
        # transient_local like the nodes (demo parameters): a recorder that
        # matches speed_node a little late still gets every table.
        recorder = spawn(stack, 'bag_record', ['-o', recorded, '-s', storage, '--qos',
                                               '/vehicles=reliable,depth=200,transient_local',
                                               '/vehicles:sensor_msgs/msg/PointCloud2'],
                         work / 'bag_record.log')
        assert wait_for(probe.wired, TIMEOUT, spin=probe.spin), \
            {n: p.poll() for n, p in nodes.items()}
        player = spawn(stack, 'bag_play', [bag, '--topics', '/image_raw', '--remap',
                                           f'/image_raw:={demo.REPLAY_TOPIC}', '--wait-for',
                                           demo.REPLAY_TOPIC], work / 'bag_play.log')
        assert wait_for(lambda: player.poll() is not None, TIMEOUT, spin=probe.spin)
        assert player.returncode == 0, (work / 'bag_play.log').read_text()
        # Every frame but the first (no flow yet) is tracked and published.
        assert wait_for(lambda: len(probe.tables) >= FRAMES - 1, TIMEOUT, spin=probe.spin)
        for name in NODES:
            assert stop(nodes[name]) == 0, (work / f'{name}.log').read_text()
        assert stop(recorder) == 0, (work / 'bag_record.log').read_text()
    return {'bag': bag, 'report': json.loads(report.read_text()), 'tables': probe.tables,
            'recorded': recorded, 'storage': storage}


def speeds_by_id(report: dict) -> dict:
    """Return ``{id: speed_mps}`` of the vehicles with a speed."""
    return {v['id']: v['speed_mps'] for v in report['vehicles'] if v['speed_mps'] is not None}


def test_replayed_speeds_match_the_truth(replay, scene):
    report = replay['report']
    validate_report(report)
    assert report['frames'] == FRAMES
    assert report['units'] == 'm'
    truth = read_truth_csv(scene / 'truth.csv')
    table = accuracy_table(report['vehicles'], truth)
    assert table['summary']['matched'] == 2, table
    headings = {v['id']: v['heading_deg'] for v in report['vehicles']}
    for row, true in zip(table['rows'], truth):
        assert row['pct_error'] <= TRUTH_PCT, table
        # Forward (0 degrees) and backward (180 degrees), each to within 5 degrees.
        gap = (headings[row['id']] - true['heading_deg'] + 180.0) % 360.0 - 180.0
        assert abs(gap) < 5.0, (row, headings)


def test_recorded_vehicles_read_back(replay):
    """The bag_record bag holds every ``vehicles`` table the probe received, in order."""
    with BagReader(replay['recorded']) as reader:
        assert reader.topics['/vehicles'].msgtype == 'sensor_msgs/msg/PointCloud2'
        recorded = [cloud_to_table(deserialize_message(raw, PointCloud2), VEHICLE_DTYPE)
                    for _, _, _, raw in reader.messages(['/vehicles'])]
    assert len(recorded) == len(replay['tables']) == FRAMES - 1
    for got, sent in zip(recorded, replay['tables']):
        np.testing.assert_array_equal(got, sent)
    # Every reported vehicle was a live track in the recorded tables.
    live_ids = {int(i) for table in recorded for i in table['id']}
    assert {v['id'] for v in replay['report']['vehicles']} <= live_ids


def test_estimate_on_the_same_bag_gives_the_same_vehicles(replay, scene, tmp_path):
    out = tmp_path / 'estimate.json'
    assert estimate.main([str(replay['bag']), '--calibration',
                          str(scene / 'calibration_extrinsics.yaml'), '--report', str(out),
                          '--quiet']) == 0
    offline = json.loads(out.read_text())
    assert len(offline['vehicles']) == len(replay['report']['vehicles'])
    nodes, direct = speeds_by_id(replay['report']), speeds_by_id(offline)
    assert sorted(nodes) == sorted(direct)
    for vid, speed in nodes.items():
        assert math.isclose(speed, direct[vid], rel_tol=SAME_PCT / 100.0), \
            (vid, speed, direct[vid])


def test_demo_runs_end_to_end(scene, tmp_path):
    out = tmp_path / 'out'
    proc = subprocess.run([sys.executable, '-m', 'vspeed_ros.cli.demo', '--scene',
                           str(scene / 'scene.yaml'), '--out', str(out)],
                          env=os.environ.copy(), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert 'Traceback' not in proc.stderr
    left = [line for line in proc.stdout.splitlines() if line.startswith('vehicle ')]
    assert len(left) >= 2, proc.stdout
    assert 'matched 2 of 2 vehicles' in proc.stdout
    report = json.loads((out / 'report.json').read_text())
    validate_report(report)
    table = accuracy_table(report['vehicles'], read_truth_csv(out / 'scene' / 'truth.csv'))
    assert all(row['pct_error'] <= TRUTH_PCT for row in table['rows']), table
    assert (out / 'report.csv').read_text().count('\n') == len(report['vehicles']) + 1
    assert len(list((out / 'plots').glob('*.png'))) >= 2
    video = cv2.VideoCapture(str(out / 'overlay.avi'))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == FRAMES
    video.release()
    for name in NODES:
        assert (out / 'logs' / f'{name}.log').is_file()


def test_demo_on_own_video_without_calibration_reports_pixels(scene, tmp_path):
    out = tmp_path / 'out'
    proc = subprocess.run([sys.executable, '-m', 'vspeed_ros.cli.demo', '--video',
                           str(scene / 'video.avi'), '--out', str(out), '--storage', 'sqlite3'],
                          env=os.environ.copy(), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert 'no calibration: speeds are image-space (px/s)' in proc.stdout
    assert 'no truth file: no accuracy table' in proc.stdout
    assert 'measured (speed_node) against true speeds' not in proc.stdout
    report = json.loads((out / 'report.json').read_text())
    assert report['units'] == 'px' and report['calibration'] is None
    assert report['frames'] == FRAMES
    moving = [v for v in report['vehicles'] if v['speed_mps'] is not None]
    assert moving and all(v['speed_kmh'] is None for v in moving)
    assert all(f'{v["speed_mps"]:6.1f} px/s' in proc.stdout for v in moving), proc.stdout


@pytest.mark.parametrize('args, match', [
    (['--video', 'no_such_clip.avi'], 'video no_such_clip.avi: no such file'),
    (['--calibration', 'road.yaml'], 'give --video too'),
    (['--scene', 'no_such_preset'], 'scene no_such_preset'),
    (['--rate', '0'], '--rate must be > 0'),
])
def test_demo_bad_input_one_line_error(tmp_path, capsys, args, match):
    assert demo.main(args + ['--out', str(tmp_path / 'out')]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err


def test_demo_bad_calibration_names_the_file(tmp_path, scene, capsys):
    bad = tmp_path / 'road.yaml'
    bad.write_text('image_width: 640\n')
    assert demo.main(['--video', str(scene / 'video.avi'), '--calibration', str(bad),
                      '--out', str(tmp_path / 'out')]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f'demo: calibration {bad}:'), err
