"""
bag_record: record ROS topics as raw CDR into a rosbag2 (mcap default, or sqlite3).

Each topic is subscribed with ``raw=True`` and every received message is
written straight into the bag (receive time of the node clock as the log
time), so nothing already received is lost: on SIGINT or SIGTERM, at
``--duration`` or after ``--max-count`` messages the bag is closed and
``metadata.yaml`` written. A topic's type is taken from the ROS graph, or
given as ``TOPIC:pkg/msg/Type`` to record before its publisher exists.
"""

import argparse
from pathlib import Path
import signal
import sys
import time
from typing import Any, Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from vspeed_ros.core.output.output_files import check_writable
from vspeed_ros.ros.bag_io import absolute, BagError, BagWriter, STORAGES
from vspeed_ros.ros.bag_play import message_class, parse_qos, QosSpec
from vspeed_ros.ros.node_main import shutdown_executor


def parse_topic(text: str) -> tuple[str, str | None]:
    """
    Parse ``TOPIC`` or ``TOPIC:pkg/msg/Type``.

    Parameters
    ----------
    text : str
        A positional argument.

    Returns
    -------
    tuple
        Absolute topic name and the type, or None to discover it.

    """
    topic, _, msgtype = text.partition(':')
    return absolute(topic), (msgtype or None)


def build_parser() -> argparse.ArgumentParser:
    """
    Build the command-line parser of bag_record.

    Returns
    -------
    argparse.ArgumentParser
        The parser.

    """
    parser = argparse.ArgumentParser(
        prog='bag_record',
        description='Record ROS topics (raw CDR) into a rosbag2 that rosbags and ros2 bag '
                    'read. Ctrl-C or SIGTERM closes the bag properly.',
        epilog='example: bag_record -o out/vehicles_bag /vehicles '
               '/image_raw:sensor_msgs/msg/Image')
    parser.add_argument('topics', nargs='+', metavar='TOPIC[:TYPE]',
                        help='topics to record; TYPE (pkg/msg/Type) when the publisher may '
                             'not exist yet')
    parser.add_argument('-o', '--output', required=True,
                        help='bag directory to create (must not exist)')
    parser.add_argument('-s', '--storage', choices=sorted(STORAGES), default='mcap',
                        help='storage format (default mcap)')
    parser.add_argument('--qos', action='append', default=[],
                        metavar='TOPIC=reliable|best_effort[,depth=N][,transient_local]',
                        help='subscription QoS of one topic (repeatable; default reliable, '
                             'depth 100: a reliable subscription does not match best-effort '
                             'publishers, use best_effort for those)')
    parser.add_argument('--max-count', type=int, default=0, metavar='N',
                        help='stop after N messages in all (default 0: no limit)')
    parser.add_argument('--duration', type=float, default=0.0, metavar='S',
                        help='stop after S seconds (default 0: until Ctrl-C)')
    parser.add_argument('--discover-timeout', type=float, default=30.0, metavar='S',
                        help='how long to wait for topics without a TYPE to appear '
                             '(default 30)')
    parser.add_argument('--quiet', action='store_true', help='no progress on stderr')
    return parser


def _profile(spec: QosSpec) -> QoSProfile:
    """
    Build the subscription profile of a :class:`QosSpec`.

    Parameters
    ----------
    spec : QosSpec
        Reliability, depth, durability.

    Returns
    -------
    rclpy.qos.QoSProfile
        Keep-last profile.

    """
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable
        else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
        else DurabilityPolicy.VOLATILE)


def discover_types(node: Any, wanted: dict[str, str | None], timeout: float,
                   stopped: Callable[[], bool] = lambda: False) -> dict[str, str]:
    """
    Fill in the types of topics given without one from the ROS graph.

    Parameters
    ----------
    node : rclpy.node.Node
        Node whose graph view is queried.
    wanted : dict
        Topic -> type or None.
    timeout : float
        Seconds to wait for the missing topics to appear.
    stopped : callable, optional
        Returns True when the wait should end (a signal arrived).

    Returns
    -------
    dict
        Topic -> type.

    Raises
    ------
    ValueError
        A topic that did not appear in time.
    KeyboardInterrupt
        When ``stopped()`` turns true while waiting.

    """
    types = {t: m for t, m in wanted.items() if m}
    deadline = time.monotonic() + timeout
    while len(types) < len(wanted):
        graph = dict(node.get_topic_names_and_types())
        for topic in wanted:
            if topic not in types and graph.get(topic):
                types[topic] = graph[topic][0]
        if len(types) == len(wanted):
            break
        if time.monotonic() >= deadline:
            missing = [t for t in wanted if t not in types]
            raise ValueError(f'topic(s) {", ".join(missing)} did not appear within '
                             f'{timeout:g} s; give TOPIC:pkg/msg/Type to record them anyway')
        if stopped():
            raise KeyboardInterrupt
        time.sleep(0.05)
    return types


class Recorder:
    """
    Raw subscriptions writing into a :class:`BagWriter`.

    Parameters
    ----------
    node : rclpy.node.Node
        Node owning the subscriptions.
    writer : BagWriter
        The open bag.
    types : dict
        Topic -> msgtype.
    qos : dict
        Topic -> :class:`QosSpec`.
    max_count : int
        Stop after this many messages (0: no limit).

    """

    def __init__(self, node: Any, writer: BagWriter, types: dict[str, str],
                 qos: dict[str, QosSpec], max_count: int) -> None:
        self.node = node
        self.writer = writer
        self.count = 0
        self.max_count = max_count
        for topic, msgtype in types.items():
            writer.add_topic(topic, msgtype)
            node.create_subscription(message_class(msgtype), topic,
                                     lambda raw, t=topic: self.on_message(t, raw),
                                     _profile(qos.get(topic, QosSpec())), raw=True)

    def on_message(self, topic: str, raw: bytes) -> None:
        """
        Write one received message with the node clock as its log time.

        Parameters
        ----------
        topic : str
            Where it came from.
        raw : bytes
            Its CDR.

        """
        if self.full:
            return
        self.writer.write(topic, self.node.get_clock().now().nanoseconds, raw)
        self.count += 1

    @property
    def full(self) -> bool:
        """
        Tell whether ``max_count`` messages have been recorded.

        Returns
        -------
        bool
            True when the limit is reached.

        """
        return 0 < self.max_count <= self.count


class StopFlag:
    """
    Set by SIGINT/SIGTERM; the spin loop checks it between callbacks.

    Setting a flag (rather than raising in the handler) never interrupts a
    write half-way, so the bag is always closed whole.
    """

    def __init__(self) -> None:
        self.signal: int | None = None

    def __call__(self, signum: int, frame: Any) -> None:
        """
        Record the signal.

        Parameters
        ----------
        signum : int
            The signal number.
        frame : frame
            Ignored.

        """
        self.signal = signum


def main(args: list[str] | None = None) -> int:
    """
    Run bag_record until Ctrl-C, SIGTERM, ``--duration`` or ``--max-count``.

    Parameters
    ----------
    args : list of str, optional
        Command-line arguments without the program name (default
        ``sys.argv[1:]``); ROS arguments after ``--ros-args`` are passed on.

    Returns
    -------
    int
        0 when the bag was closed normally, 1 on a bad argument, topic or
        output path.

    """
    argv = list(sys.argv[1:] if args is None else args)
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    options = build_parser().parse_args(argv[:len(argv) - len(ros_args)])
    try:
        wanted = dict(parse_topic(t) for t in options.topics)
        qos = dict(parse_qos(q) for q in options.qos)
        for msgtype in {m for m in wanted.values() if m}:
            message_class(msgtype)
        # The bag directory is checked before discovery (which can wait for long).
        check_writable(options.output, directory=True, what='-o/--output')
        if Path(options.output).exists():
            raise ValueError(f'{options.output}: exists (-o/--output names a new bag '
                             f'directory)')
    except ValueError as err:
        print(f'bag_record: {err}', file=sys.stderr)
        return 1
    rclpy.init(args=['bag_record', *ros_args],
               signal_handler_options=SignalHandlerOptions.NO)
    stop = StopFlag()
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    node = writer = executor = None
    status = 0
    try:
        node = rclpy.create_node('bag_record')
        types = discover_types(node, wanted, options.discover_timeout,
                               lambda: stop.signal is not None)
        writer = BagWriter(options.output, options.storage)
        recorder = Recorder(node, writer, types, qos, options.max_count)
        if not options.quiet:
            print(f'bag_record: recording {", ".join(types)} into {options.output} '
                  f'({options.storage})', file=sys.stderr)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        deadline = time.monotonic() + options.duration if options.duration > 0 else None
        while stop.signal is None and not recorder.full and \
                (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as err:  # BagError too
        print(f'bag_record: {err}', file=sys.stderr)
        status = 1
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if writer is not None:
            try:
                writer.close()
            except BagError as err:
                print(f'bag_record: {err}', file=sys.stderr)
                status = 1
            if not options.quiet:
                counts = ', '.join(f'{t}: {n}' for t, n in writer.counts.items())
                print(f'bag_record: closed {options.output} ({counts})', file=sys.stderr)
        if node is not None:
            node.destroy_node()
        shutdown_executor(executor)
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
