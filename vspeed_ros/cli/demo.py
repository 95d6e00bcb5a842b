"""
``demo``: the README's main command - a road replayed through the four node processes.

    demo [--video CLIP [--calibration ROAD.yaml] [--truth TRUTH.csv]] [--out out]

Without ``--video`` it renders the ``demo`` scene (``simulate``: 640x480,
10 s, vehicles in both directions, exact ground truth); either way the
video becomes a rosbag2 (``video_to_bag``), ``intake_node``, ``flow_node``,
``blob_node`` and ``speed_node`` are started as separate processes with
reliable QoS, and once the graph is connected ``bag_play`` replays the bag
into ``intake_node`` (``source: topic:/replay/image_raw``). A line is
printed for each vehicle as it leaves (from the report speed_node rewrites
on each finished vehicle); after SIGINT to the nodes (which flushes the
report) come the per-vehicle table and, with a truth file, the accuracy
table against the true speeds. ``out/`` receives the report (JSON + CSV),
the plots, the overlay video (every replayed frame with the tracks
speed_node published for it) and the node logs.
Every process runs with loopback-only discovery and the demo's own domain id.
"""

import argparse
from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time
from typing import Any, IO, Mapping, MutableMapping

from ament_index_python.packages import get_package_prefix, PackageNotFoundError
import cv2
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import PointCloud2

from vspeed_ros.cli import video_to_bag
from vspeed_ros.cli.simulate import resolve_scene, simulate
from vspeed_ros.core.calibration import load_calibration
from vspeed_ros.core.overlay import draw_overlay
from vspeed_ros.core.plots import write_plots
from vspeed_ros.core.report import accuracy_table, format_accuracy_table, \
    format_vehicle_table, read_truth_csv
from vspeed_ros.core.sources import SourceError
from vspeed_ros.core.tables import BLOB_DTYPE, empty_vehicles, VEHICLE_DTYPE
from vspeed_ros.ros.bag_io import BagError, BagReader, iter_image_frames
from vspeed_ros.ros.codec import cloud_to_table
from vspeed_ros.ros.node_common import reliable_qos
import yaml

# Exit statuses.
EXIT_OK, EXIT_ERROR, EXIT_INTERRUPTED = 0, 1, 130
#: The four node processes, in the order of the data flow.
NODES = ('intake_node', 'flow_node', 'blob_node', 'speed_node')
#: Topic the bag's images are replayed on; intake_node republishes them as image_raw.
REPLAY_TOPIC = '/replay/image_raw'
#: History depth of every camera-rate topic (reliable QoS: nothing is dropped).
QOS_DEPTH = 100
#: Seconds of no new tracked frame, after the replay, before the nodes are stopped.
DRAIN_IDLE_S = 5.0
#: Seconds between progress lines on stderr.
PROGRESS_S = 2.0


class DemoError(Exception):
    """A problem with an input or a process; the message is one line naming it."""


@dataclass
class DemoInput:
    """
    What the demo replays.

    Attributes
    ----------
    video : pathlib.Path
        The video (rendered or the user's).
    calibration : pathlib.Path or None
        Road calibration; None: image-space speeds (px/s).
    truth : pathlib.Path or None
        True speeds (``truth.csv`` of ``simulate``); None: no accuracy table.
    synthetic : bool
        Whether the video was rendered here.

    """

    video: Path
    calibration: Path | None
    truth: Path | None
    synthetic: bool


def build_parser() -> argparse.ArgumentParser:
    """
    Build the command-line parser.

    Returns
    -------
    argparse.ArgumentParser
        The ``demo`` options.

    """
    parser = argparse.ArgumentParser(
        prog='demo',
        description='Render a road scene (or take your video), make it a rosbag2, start '
                    'intake_node, flow_node, blob_node and speed_node as separate processes, '
                    'replay the bag through them with bag_play, print each vehicle as it '
                    'leaves and, at the end, the measured against the true speeds; writes '
                    'the report (JSON + CSV), plots, the overlay video and the node logs '
                    'into --out.',
        epilog='Exit status: 0 on success, 1 on a bad input or a failed process (one line '
               'names it), 130 when interrupted. DDS stays on this machine '
               '(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) on a domain id of its own.')
    parser.add_argument('--video', type=Path,
                        help='your own footage (video file or image folder) instead of the '
                             'rendered scene')
    parser.add_argument('--calibration', type=Path, metavar='ROAD.yaml',
                        help='road calibration of --video; without it speeds are image-space '
                             '(px/s)')
    parser.add_argument('--truth', type=Path, metavar='TRUTH.csv',
                        help='true speeds of --video (see estimate --truth) for the accuracy '
                             'table')
    parser.add_argument('--scene', default='demo',
                        help='preset or scene YAML rendered without --video (default demo)')
    parser.add_argument('--frames', type=int, default=None,
                        help="frames to render (default: the scene's)")
    parser.add_argument('--out', type=Path, default=Path('out'),
                        help='output folder (default out; its demo files are replaced)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                        help='bag storage (default mcap)')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='replay rate factor (default 1: the recorded timing)')
    parser.add_argument('--params', type=Path, metavar='PARAMS.yaml',
                        help='node parameter file (config/vspeed.yaml layout) given to every '
                             'node before the settings of the demo')
    parser.add_argument('--timeout', type=float, default=60.0, metavar='S',
                        help='longest wait for the nodes to start and connect (default 60)')
    return parser


# -- environment and processes ------------------------------------------------------


def dds_environment(env: MutableMapping[str, str]) -> MutableMapping[str, str]:
    """
    Keep DDS on this machine and on a domain of the demo's own (unless already chosen).

    Parameters
    ----------
    env : mutable mapping
        An environment (``os.environ`` or a copy), changed in place.

    Returns
    -------
    mutable mapping
        ``env``, with ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (LOCALHOST) and
        ``ROS_DOMAIN_ID`` (20..219 from the process id) set when missing.

    """
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if not env.get('ROS_DOMAIN_ID'):
        # A valid id (0..232) of this process's own, as env.sh chooses one.
        env['ROS_DOMAIN_ID'] = str(os.getpid() % 200 + 20)
    env.setdefault('MPLBACKEND', 'Agg')
    return env


def program(name: str) -> list[str]:
    """
    Return the command that runs a vspeed_ros executable.

    Parameters
    ----------
    name : str
        Entry point, e.g. ``'flow_node'``.

    Returns
    -------
    list of str
        ``<prefix>/lib/vspeed_ros/<name>`` found through the ament index (as
        ``ros2 run`` does), else ``python -m vspeed_ros.ros.<name>``.

    """
    try:
        path = Path(get_package_prefix('vspeed_ros')) / 'lib' / 'vspeed_ros' / name
    except PackageNotFoundError:
        path = None
    if path is not None and path.is_file():
        return [str(path)]
    return [sys.executable, '-m', f'vspeed_ros.ros.{name}']


def node_parameters(calibration: Path | None, report: Path, source: str) -> dict[str, Any]:
    """
    Return the demo's parameter file contents (ROS 2 ``ros__parameters`` layout).

    Parameters
    ----------
    calibration : pathlib.Path or None
        Road calibration for intake_node (camera_info) and speed_node.
    report : pathlib.Path
        speed_node's report JSON (the CSV goes beside it).
    source : str
        The ``source`` recorded in the report.

    Returns
    -------
    dict
        One section per node: reliable QoS of depth :data:`QOS_DEPTH` for
        every node, the replay topic as intake's source, and the report and
        calibration of speed_node.

    """
    calib = '' if calibration is None else str(calibration)
    # A fresh dict per node: YAML aliases are refused by rcl's parameter parser.
    # Reliable and transient_local: no frame is lost, not even while the
    # links of the graph are still matching when the replay starts.
    sections = {name: {'qos': {'reliability': 'reliable', 'depth': QOS_DEPTH,
                               'durability': 'transient_local'}}
                for name in NODES}
    sections['intake_node'].update(source=f'topic:{REPLAY_TOPIC}', calibration_path=calib)
    sections['speed_node'].update(calibration_path=calib,
                                  report={'path': str(report), 'csv': True, 'source': source})
    return {f'/**/{name}': {'ros__parameters': values} for name, values in sections.items()}


def write_node_parameters(path: Path, calibration: Path | None, report: Path,
                          source: str) -> Path:
    """
    Write the demo's parameter file for the four nodes.

    Parameters
    ----------
    path : pathlib.Path
        YAML file to write (``--params-file`` of each node).
    calibration : pathlib.Path or None
        Road calibration.
    report : pathlib.Path
        speed_node's report JSON.
    source : str
        The ``source`` recorded in the report.

    Returns
    -------
    pathlib.Path
        ``path``.

    """
    path.write_text(yaml.safe_dump(node_parameters(calibration, report, source),
                                   sort_keys=False))
    return path


class Processes:
    """
    Child processes with their logs, stopped together.

    Parameters
    ----------
    log_dir : pathlib.Path
        Folder of the ``<name>.log`` files (stdout and stderr of each child).
    env : mapping
        Their environment.

    """

    def __init__(self, log_dir: Path, env: Mapping[str, str]) -> None:
        self.log_dir = log_dir
        self.env = dict(env)
        self.children: dict[str, subprocess.Popen] = {}
        self._logs: dict[str, IO[bytes]] = {}

    def start(self, name: str, args: list[str]) -> subprocess.Popen:
        """
        Start a child whose output goes to ``<log_dir>/<name>.log``.

        Parameters
        ----------
        name : str
            Its name (and log file name).
        args : list of str
            Command line.

        Returns
        -------
        subprocess.Popen
            The child.

        """
        log = open(self.log_dir / f'{name}.log', 'wb')
        self._logs[name] = log
        self.children[name] = subprocess.Popen(args, env=self.env, stdout=log,
                                               stderr=subprocess.STDOUT,
                                               stdin=subprocess.DEVNULL)
        return self.children[name]

    def log_tail(self, name: str) -> str:
        """
        Return the last non-empty line of a child's log.

        Parameters
        ----------
        name : str
            The child.

        Returns
        -------
        str
            The line, or ``'no output'``.

        """
        try:
            lines = (self.log_dir / f'{name}.log').read_text(errors='replace').splitlines()
        except OSError:
            lines = []
        lines = [line.strip() for line in lines if line.strip()]
        return lines[-1] if lines else 'no output'

    def check_alive(self, names: tuple[str, ...]) -> None:
        """
        Raise when one of the named children has exited.

        Parameters
        ----------
        names : tuple of str
            Children that must still run.

        Raises
        ------
        DemoError
            Naming the child, its exit status and its last log line.

        """
        for name in names:
            code = self.children[name].poll()
            if code is not None:
                raise DemoError(f'{name} exited with status {code}: {self.log_tail(name)} '
                                f'(log {self.log_dir / (name + ".log")})')

    def stop(self, names: tuple[str, ...], timeout: float = 30.0) -> dict[str, int]:
        """
        Send SIGINT (Ctrl-C) to children and wait; SIGKILL those that hang.

        Parameters
        ----------
        names : tuple of str
            Children to stop (all at once, then waited for in order).
        timeout : float
            Seconds each may take to exit.

        Returns
        -------
        dict
            Exit status per child (negative: killed by that signal).

        """
        for name in names:
            if self.children[name].poll() is None:
                self.children[name].send_signal(signal.SIGINT)
        codes = {}
        for name in names:
            child = self.children[name]
            try:
                child.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait(timeout=10)
            codes[name] = child.returncode
        return codes

    def close(self) -> None:
        """Stop every child still running and close the logs."""
        self.stop(tuple(n for n, c in self.children.items() if c.poll() is None), 10.0)
        for log in self._logs.values():
            log.close()


class Watcher:
    """
    The demo's own ROS node: keeps the ``vehicles`` and ``blobs`` tables speed_node gets.

    The tables are kept by image stamp, so that the overlay video can be
    drawn afterwards on every replayed frame, exactly as tracked.

    """

    def __init__(self) -> None:
        self.context = rclpy.Context()
        # Ctrl-C stays Python's KeyboardInterrupt: the demo stops its children itself.
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('demo_watch', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.vehicles: dict[int, np.ndarray] = {}
        self.blobs: dict[int, np.ndarray] = {}
        qos = reliable_qos(QOS_DEPTH)
        self.node.create_subscription(PointCloud2, '/vehicles',
                                      lambda msg: self._keep(msg, self.vehicles, VEHICLE_DTYPE),
                                      qos)
        self.node.create_subscription(PointCloud2, '/blobs',
                                      lambda msg: self._keep(msg, self.blobs, BLOB_DTYPE), qos)

    @property
    def tables(self) -> int:
        """Return how many frames speed_node has tracked (vehicles tables received)."""
        return len(self.vehicles)

    @staticmethod
    def _keep(msg: Any, store: dict[int, np.ndarray], dtype: np.dtype) -> None:
        """Decode a table and keep it under its stamp in nanoseconds."""
        try:
            table = cloud_to_table(msg, dtype)
        except ValueError:
            return
        store[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = table

    def connected(self) -> bool:
        """
        Tell whether the node graph is wired end to end.

        Returns
        -------
        bool
            intake subscribes the replay topic, flow and speed subscribe
            ``image_raw``, blob ``flow``, speed (and this node) ``blobs``,
            and speed_node publishes the ``vehicles`` this node takes.

        """
        node = self.node
        return (node.count_subscribers(REPLAY_TOPIC) >= 1
                and node.count_publishers('/image_raw') >= 1
                and node.count_subscribers('/image_raw') >= 2
                and node.count_publishers('/flow') >= 1
                and node.count_subscribers('/flow') >= 1
                and node.count_publishers('/blobs') >= 1
                and node.count_subscribers('/blobs') >= 2
                and node.count_publishers('/vehicles') >= 1)

    def spin(self, seconds: float) -> None:
        """
        Serve callbacks for about ``seconds``.

        Parameters
        ----------
        seconds : float
            How long.

        """
        deadline = time.monotonic() + seconds
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def close(self) -> None:
        """Shut this node's context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def write_overlay(bag: Path, watcher: Watcher, units: str, path: Path, fps: float) -> int:
    """
    Draw the tracked vehicles on every replayed frame: the overlay video.

    Each frame of the bag gets the ``vehicles`` table speed_node published
    for its stamp (ids, tracked points, live speeds), the trail of each
    track so far and the frame's blobs (grey boxes), drawn with
    :func:`vspeed_ros.core.overlay.draw_overlay`.

    Parameters
    ----------
    bag : pathlib.Path
        The replayed bag.
    watcher : Watcher
        Its tables by stamp.
    units : str
        ``'m'`` or ``'px'`` (labels in km/h or px/s).
    path : pathlib.Path
        Video to write (MJPG AVI).
    fps : float
        Frame rate of its header.

    Returns
    -------
    int
        Frames written.

    """
    trails: dict[int, list[tuple[float, float]]] = {}
    writer = None
    written = 0
    try:
        for frame in iter_image_frames(bag, '/image_raw'):
            key = int(round(frame.stamp * 1e9))
            vehicles = watcher.vehicles.get(key, empty_vehicles())
            for row in vehicles:
                trails.setdefault(int(row['id']), []).append((float(row['u']), float(row['v'])))
            image = draw_overlay(frame.image, vehicles, trails=trails,
                                 blobs=watcher.blobs.get(key), units=units)
            if writer is None:
                writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), fps,
                                         (image.shape[1], image.shape[0]))
            writer.write(image)
            written += 1
    finally:
        if writer is not None:
            writer.release()
    return written


# -- what is printed ------------------------------------------------------------------


def image_direction(vehicle: Mapping[str, Any]) -> str:
    """
    Describe where a vehicle went in the image, from its first to its last tracked point.

    Parameters
    ----------
    vehicle : mapping
        A report vehicle (with ``trajectory``).

    Returns
    -------
    str
        ``'left to right'``, ``'right to left'``, ``'down the image'`` or
        ``'up the image'`` (the larger of the two image displacements), or
        ``'in place'`` for fewer than two points.

    """
    points = vehicle.get('trajectory') or []
    if len(points) < 2:
        return 'in place'
    du = points[-1]['u'] - points[0]['u']
    dv = points[-1]['v'] - points[0]['v']
    if abs(du) >= abs(dv):
        return 'left to right' if du > 0 else 'right to left'
    return 'down the image' if dv > 0 else 'up the image'


def road_direction(heading_deg: float | None) -> str:
    """
    Name the road axis nearest to a heading.

    Parameters
    ----------
    heading_deg : float or None
        Heading in degrees, counter-clockwise from +x.

    Returns
    -------
    str
        ``'+x'``, ``'+y'``, ``'-x'`` or ``'-y'``; ``'?'`` when unknown.

    """
    if heading_deg is None or not math.isfinite(heading_deg):
        return '?'
    # Quadrants of 90 degrees centred on the axes.
    return ('+x', '+y', '-x', '-y')[int(((heading_deg + 45.0) % 360.0) // 90.0)]


def vehicle_line(vehicle: Mapping[str, Any], units: str, when: str = 'left') -> str:
    """
    Return the one line printed for a finished vehicle.

    Parameters
    ----------
    vehicle : mapping
        A report vehicle.
    units : str
        ``'m'`` (road speeds) or ``'px'`` (image-space speeds).
    when : str
        ``'left'`` (track ended) or ``'still tracked at the end'``.

    Returns
    -------
    str
        Id, direction and speed (km/h and m/s, or px/s), or that no speed
        was measured.

    """
    direction = image_direction(vehicle)
    if units == 'm' and vehicle.get('heading_deg') is not None:
        direction += (f', heading {round(vehicle["heading_deg"]) % 360} deg '
                      f'({road_direction(vehicle["heading_deg"])})')
    speed = vehicle.get('speed_mps')
    if speed is None:
        text = 'too short a track for a speed'
    elif units == 'm':
        text = f'{speed * 3.6:6.1f} km/h ({speed:.2f} m/s)'
    else:
        text = f'{speed:6.1f} px/s (image space)'
    return f'vehicle {vehicle["id"]:>3} {when}: {text}, {direction}'


def read_report(path: Path) -> dict[str, Any] | None:
    """
    Read speed_node's report if it exists (it is written atomically).

    Parameters
    ----------
    path : pathlib.Path
        Report JSON.

    Returns
    -------
    dict or None
        The report, or None when it is missing or not (yet) valid.

    """
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


class VehicleFeed:
    """
    Print each vehicle once, as it appears in the rewritten report.

    Parameters
    ----------
    report_path : pathlib.Path
        speed_node's report JSON.

    """

    def __init__(self, report_path: Path) -> None:
        self.report_path = report_path
        self.printed: set[int] = set()
        self._mtime = 0.0

    def poll(self, when: str = 'left') -> dict[str, Any] | None:
        """
        Print the vehicles new in the report since the last call.

        Parameters
        ----------
        when : str
            Passed to :func:`vehicle_line`.

        Returns
        -------
        dict or None
            The report read, or None when it did not change.

        """
        try:
            mtime = self.report_path.stat().st_mtime
        except OSError:
            return None
        if mtime == self._mtime:
            return None
        report = read_report(self.report_path)
        if report is None:
            return None
        self._mtime = mtime
        for vehicle in report.get('vehicles', []):
            if vehicle['id'] not in self.printed:
                self.printed.add(vehicle['id'])
                print(vehicle_line(vehicle, report.get('units', 'm'), when), flush=True)
        return report


def progress(text: str) -> None:
    """
    Print one progress line on stderr.

    Parameters
    ----------
    text : str
        The message.

    """
    print(f'demo: {text}', file=sys.stderr, flush=True)


# -- the steps ------------------------------------------------------------------------


def prepare_input(args: argparse.Namespace, out: Path) -> DemoInput:
    """
    Check the user's footage, or render the scene into ``out/scene``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options.
    out : pathlib.Path
        Output folder.

    Returns
    -------
    DemoInput
        Video, calibration and truth.

    Raises
    ------
    DemoError
        A missing video, calibration or truth file, an invalid calibration,
        or a scene that cannot be rendered.

    """
    if args.video is not None:
        if not args.video.exists():
            raise DemoError(f'video {args.video}: no such file or folder')
        for label, path in (('calibration', args.calibration), ('truth', args.truth)):
            if path is not None and not path.is_file():
                raise DemoError(f'{label} {path}: no such file')
        if args.calibration is not None:
            try:
                load_calibration(args.calibration)
            except ValueError as err:
                raise DemoError(f'calibration {args.calibration}: {err}') from err
        return DemoInput(args.video, args.calibration, args.truth, synthetic=False)
    if args.calibration is not None or args.truth is not None:
        raise DemoError('--calibration and --truth describe --video; give --video too')
    try:
        scene = resolve_scene(args.scene, args.frames, None)
    except ValueError as err:
        raise DemoError(f'scene {args.scene}: {err}') from err
    progress(f'rendering scene {scene.name!r}: {scene.frames} frames {scene.width}x'
             f'{scene.height} at {scene.fps:g} fps, {len(scene.vehicles)} vehicles '
             f'-> {out / "scene"}')
    try:
        paths = simulate(scene, out / 'scene', progress=False)
    except (ValueError, OSError) as err:
        raise DemoError(f'scene {args.scene}: cannot render into {out / "scene"}: {err}') \
            from err
    return DemoInput(paths['video'], paths['calibration_extrinsics'], paths['truth_csv'],
                     synthetic=True)


def make_bag(inputs: DemoInput, bag: Path, storage: str) -> tuple[int, float]:
    """
    Turn the video into a bag with ``video_to_bag`` (in process).

    Parameters
    ----------
    inputs : DemoInput
        The video and its calibration.
    bag : pathlib.Path
        Bag directory; an earlier demo bag there is replaced.
    storage : str
        ``'mcap'`` or ``'sqlite3'``.

    Returns
    -------
    frames : int
        Images in the bag.
    duration : float
        Seconds from its first to its last image stamp.

    Raises
    ------
    DemoError
        When the video cannot be read or the bag written.

    """
    if bag.exists():
        if not (bag / 'metadata.yaml').is_file():
            raise DemoError(f'{bag}: exists and is not a bag; move it away')
        shutil.rmtree(bag)
    argv = [str(inputs.video), '-o', str(bag), '-s', storage, '--quiet']
    if inputs.calibration is not None:
        argv += ['-c', str(inputs.calibration)]
    try:
        video_to_bag.convert(video_to_bag.build_parser().parse_args(argv))
        with BagReader(bag) as reader:
            stamps = [t for _, _, t, _ in reader.messages(['/image_raw'])]
    except (SourceError, BagError, ValueError) as err:
        raise DemoError(f'video {inputs.video}: {err}') from err
    return len(stamps), (stamps[-1] - stamps[0]) * 1e-9


def run_demo(args: argparse.Namespace) -> int:
    """
    Run every step of the demo.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options.

    Returns
    -------
    int
        Exit status.

    Raises
    ------
    DemoError
        On bad input or a failed process.

    """
    started = time.monotonic()
    out = args.out
    logs = out / 'logs'
    logs.mkdir(parents=True, exist_ok=True)
    inputs = prepare_input(args, out)
    bag = out / 'bag'
    if inputs.calibration is None:
        progress('no calibration: speeds will be image-space (px/s), not road speeds')
    frames, duration = make_bag(inputs, bag, args.storage)
    fps = (frames - 1) / duration if frames > 1 and duration > 0 else 30.0
    progress(f'bag {bag} ({args.storage}): {frames} images over {duration:.1f} s '
             f'(ready after {time.monotonic() - started:.1f} s)')
    report_path = out / 'report.json'
    # out/ is the demo's own: last run's report (and its rotated parts) goes.
    for stale in (report_path, report_path.with_suffix('.csv'), out / 'overlay.avi',
                  *out.glob('report-[0-9][0-9][0-9][0-9].json'), *out.glob('plots/*.png')):
        if stale.exists():
            stale.unlink()
    params = write_node_parameters(logs / 'demo_params.yaml', inputs.calibration, report_path,
                                   str(inputs.video))
    files = (['--params-file', str(args.params)] if args.params else []) \
        + ['--params-file', str(params)]
    procs = Processes(logs, os.environ)
    watcher = None
    try:
        progress(f'starting {", ".join(NODES)} (logs in {logs})')
        for name in NODES:
            procs.start(name, program(name) + ['--ros-args'] + files)
        watcher = Watcher()
        wait_connected(procs, watcher, args.timeout)
        progress(f'nodes connected (after {time.monotonic() - started:.1f} s); replaying '
                 f'{bag} at rate {args.rate:g}')
        feed = VehicleFeed(report_path)
        replay(procs, watcher, feed, bag, frames - 1, args)
        progress('stopping the nodes (SIGINT: speed_node ends the live tracks and writes '
                 'the report)')
        codes = procs.stop(NODES)
        failed = {n: c for n, c in codes.items() if c != 0}
        if failed:
            name = next(iter(failed))
            raise DemoError(f'{name} exited with status {failed[name]}: '
                            f'{procs.log_tail(name)}')
        feed.poll(when='still tracked at the end')
    finally:
        if watcher is not None:
            watcher.close()
        procs.close()
    return summarize(report_path, inputs, watcher, out, frames, fps, started)


def wait_connected(procs: Processes, watcher: Watcher, timeout: float) -> None:
    """
    Wait until the node graph is wired end to end.

    Parameters
    ----------
    procs : Processes
        The running nodes.
    watcher : Watcher
        The demo's node, which sees the graph.
    timeout : float
        Longest wait in seconds.

    Raises
    ------
    DemoError
        When a node exits first, or the graph is not complete in time.

    """
    deadline = time.monotonic() + timeout
    while not watcher.connected():
        procs.check_alive(NODES)
        if time.monotonic() > deadline:
            raise DemoError(f'the nodes did not connect within {timeout:g} s '
                            f'(logs in {procs.log_dir})')
        watcher.spin(0.1)


def replay(procs: Processes, watcher: Watcher, feed: VehicleFeed, bag: Path, expected: int,
           args: argparse.Namespace) -> None:
    """
    Play the bag into intake_node and follow the vehicles until the nodes are done.

    Parameters
    ----------
    procs : Processes
        The running nodes; ``bag_play`` joins them.
    watcher : Watcher
        Counts the frames speed_node tracked.
    feed : VehicleFeed
        Prints the vehicles as they leave.
    bag : pathlib.Path
        The bag.
    expected : int
        Frames speed_node should track (all but the first, which has no flow).
    args : argparse.Namespace
        ``rate`` and ``timeout``.

    Raises
    ------
    DemoError
        When a node exits or bag_play fails.

    """
    player = procs.start('bag_play', program('bag_play') + [
        str(bag), '--topics', '/image_raw', '--remap', f'/image_raw:={REPLAY_TOPIC}',
        '--wait-for', REPLAY_TOPIC, '--wait-timeout', f'{args.timeout:g}',
        '--rate', f'{args.rate:g}'])
    last_note = time.monotonic()
    while player.poll() is None:
        procs.check_alive(NODES)
        watcher.spin(0.2)
        feed.poll()
        if time.monotonic() - last_note > PROGRESS_S:
            progress(f'{watcher.tables}/{expected} frames tracked')
            last_note = time.monotonic()
    if player.returncode != 0:
        raise DemoError(f'bag_play failed: {procs.log_tail("bag_play")}')
    # Let the pipeline finish the frames still queued behind the replay: until
    # every frame is tracked, or none more came for DRAIN_IDLE_S seconds.
    idle_since, seen = time.monotonic(), watcher.tables
    while watcher.tables < expected and time.monotonic() - idle_since < DRAIN_IDLE_S:
        procs.check_alive(NODES)
        watcher.spin(0.2)
        feed.poll()
        if watcher.tables != seen:
            idle_since, seen = time.monotonic(), watcher.tables
    progress(f'replay done: {watcher.tables}/{expected} frames tracked')


def summarize(report_path: Path, inputs: DemoInput, watcher: Watcher, out: Path,
              frames: int, fps: float, started: float) -> int:
    """
    Print the tables and write the plots once the nodes have stopped.

    Parameters
    ----------
    report_path : pathlib.Path
        speed_node's report JSON.
    inputs : DemoInput
        The input (its truth file, if any).
    watcher : Watcher
        The closed watcher (the tracked tables).
    out : pathlib.Path
        Output folder.
    frames : int
        Images in the bag.
    fps : float
        Frame rate of the bag.
    started : float
        ``time.monotonic()`` at the start.

    Returns
    -------
    int
        Exit status.

    Raises
    ------
    DemoError
        When speed_node wrote no valid report, or the truth file is bad.

    """
    report = read_report(report_path)
    if report is None:
        raise DemoError(f'speed_node wrote no report {report_path} '
                        f'(log {out / "logs" / "speed_node.log"})')
    print(f'\n{len(report["vehicles"])} vehicles; speed_node tracked {watcher.tables} of the '
          f'{frames - 1} frames with flow ({frames} images replayed)')
    if watcher.tables < frames - 1:
        print(f'warning: {frames - 1 - watcher.tables} frames did not reach speed_node (a '
              f'node fell more than {QOS_DEPTH} frames behind); try --rate 0.5')
    print(format_vehicle_table(report))
    if report.get('units') == 'px':
        print('no calibration: speeds are image-space (px/s), not road speeds')
    if inputs.truth is not None:
        try:
            truth = read_truth_csv(inputs.truth)
        except ValueError as err:
            raise DemoError(f'truth {inputs.truth}: {err}') from err
        if report.get('units') == 'px':
            print('no accuracy table: image-space speeds cannot be compared with road speeds')
        else:
            print(f'\nmeasured (speed_node) against true speeds ({inputs.truth}):')
            table = accuracy_table(report['vehicles'], truth)
            print(format_accuracy_table(table))
            matched = {row['id'] for row in table['rows']}
            extra = [v['id'] for v in report['vehicles'] if v['id'] not in matched]
            if extra:
                print(f'tracks matched to no true vehicle: '
                      f'{", ".join(str(i) for i in extra)}')
    else:
        print('no truth file: no accuracy table')
    plots = write_plots(report, out / 'plots', overwrite=True)  # out/ is the demo's own
    print(f'\nreport: {report_path} and {report_path.with_suffix(".csv")}')
    print(f'plots: {len(plots)} PNG files in {out / "plots"}')
    overlay = out / 'overlay.avi'
    count = write_overlay(out / 'bag', watcher, report.get('units', 'm'), overlay, fps)
    print(f'overlay video: {overlay} ({count} frames; the tracks speed_node published)')
    print(f'node logs: {out / "logs"}; bag: {out / "bag"}')
    progress(f'done in {time.monotonic() - started:.0f} s')
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """
    Run the demo.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 1 on a bad input or a failed process (one line on
        stderr, no traceback), 130 when interrupted.

    """
    args = build_parser().parse_args(argv)
    if not args.rate > 0:
        print(f'demo: --rate must be > 0, got {args.rate}', file=sys.stderr)
        return EXIT_ERROR
    dds_environment(os.environ)
    try:
        return run_demo(args)
    except DemoError as err:
        print(f'demo: {err}', file=sys.stderr)
        return EXIT_ERROR
    except OSError as err:
        # An output folder or file that cannot be written (the message names it).
        print(f'demo: {err}', file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        report = args.out / 'report.json'
        print('demo: interrupted' + (f'; the report of what was tracked: {report}'
                                     if report.is_file() else ''), file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == '__main__':
    sys.exit(main())
