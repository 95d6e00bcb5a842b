"""
Running the ``demo``'s node processes: environment, parameters, processes, the graph, the replay.

The four nodes run as separate processes with reliable QoS, loopback-only
discovery and a domain id of the demo's own; :class:`Watcher`, the demo's
own node, sees the graph and keeps the tables speed_node publishes;
:func:`replay` plays the bag into ``intake_node`` and follows the vehicles.
"""

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any, IO, Mapping, MutableMapping

from ament_index_python.packages import get_package_prefix, PackageNotFoundError
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import PointCloud2

from vspeed_ros.cli.demo_input import DemoError
from vspeed_ros.cli.demo_lines import progress, VehicleFeed
from vspeed_ros.core.formats.tables import BLOB_DTYPE, VEHICLE_DTYPE
from vspeed_ros.ros.codec import cloud_to_table
from vspeed_ros.ros.node_qos import reliable_qos
import yaml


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
