"""
bag_play: replay a rosbag2 (sqlite3 or mcap) by publishing each message's raw CDR.

Each topic gets an rclpy publisher of its recorded type and the stored bytes
are published as they are (``Publisher.publish(bytes)``), paced by the
recorded receive times divided by ``--rate``. Options: start offset, loop,
topic selection and remapping, QoS per topic, ``/clock`` for nodes running
with ``use_sim_time``, and waiting for subscribers before the first message.
Messages whose CDR does not decode are skipped and counted.
"""

import argparse
from dataclasses import dataclass
import importlib
import sys
import time
from typing import Any

from builtin_interfaces.msg import Time
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from vspeed_ros.core.pipeline.process_setup import setup_frame_process
from vspeed_ros.ros.bag_io import absolute, BagError, BagReader, deserialize, typestore
from vspeed_ros.ros.node_main import non_ros_args

#: QoS of played topics unless ``--qos`` says otherwise: reliable, keep last.
DEFAULT_DEPTH = 100


@dataclass(frozen=True)
class QosSpec:
    """
    The QoS of one played topic.

    Attributes
    ----------
    reliable : bool
        Reliable (default) or best effort.
    depth : int
        Keep-last history depth.
    transient_local : bool
        Late joiners get the last ``depth`` messages.

    """

    reliable: bool = True
    depth: int = DEFAULT_DEPTH
    transient_local: bool = False


def parse_qos(text: str) -> tuple[str, QosSpec]:
    """
    Parse ``TOPIC=reliable|best_effort[,depth=N][,transient_local]``.

    Parameters
    ----------
    text : str
        The ``--qos`` argument.

    Returns
    -------
    tuple
        ``(topic, QosSpec)``.

    Raises
    ------
    ValueError
        Malformed text.

    """
    topic, sep, spec = text.partition('=')
    if not sep or not topic:
        raise ValueError(f'--qos {text!r}: expected TOPIC=reliable|best_effort[,depth=N]'
                         f'[,transient_local]')
    reliable, depth, transient = True, DEFAULT_DEPTH, False
    for item in spec.split(','):
        item = item.strip()
        if item in ('reliable', 'best_effort'):
            reliable = item == 'reliable'
        elif item == 'transient_local':
            transient = True
        elif item.startswith('depth='):
            try:
                depth = int(item[len('depth='):])
            except ValueError as err:
                raise ValueError(f'--qos {text!r}: depth must be an integer') from err
            if depth < 1:
                raise ValueError(f'--qos {text!r}: depth must be >= 1')
        else:
            raise ValueError(f'--qos {text!r}: unknown item {item!r}')
    return absolute(topic), QosSpec(reliable, depth, transient)


def parse_remap(text: str) -> tuple[str, str]:
    """
    Parse ``OLD:=NEW``.

    Parameters
    ----------
    text : str
        The ``--remap`` argument.

    Returns
    -------
    tuple of str
        Absolute old and new names.

    Raises
    ------
    ValueError
        Without ``:=``.

    """
    old, sep, new = text.partition(':=')
    if not sep or not old or not new:
        raise ValueError(f'--remap {text!r}: expected OLD:=NEW')
    return absolute(old), absolute(new)


def message_class(msgtype: str) -> Any:
    """
    Import the rclpy message class of ``pkg/msg/Type``.

    Parameters
    ----------
    msgtype : str
        Type name as stored in bags.

    Returns
    -------
    type
        The generated message class.

    Raises
    ------
    ValueError
        When no Python message package provides the type.

    """
    try:
        from rosidl_runtime_py.utilities import get_message
    except ImportError:
        get_message = None
    if get_message is not None:
        try:
            return get_message(msgtype)
        except (AttributeError, ModuleNotFoundError, ValueError) as err:
            raise ValueError(f'unknown message type {msgtype}: {err}') from err
    parts = msgtype.split('/')
    if len(parts) != 3:
        raise ValueError(f'unknown message type {msgtype}: expected pkg/msg/Type')
    try:
        module = importlib.import_module(f'{parts[0]}.{parts[1]}')
        return getattr(module, parts[2])
    except (ImportError, AttributeError) as err:
        raise ValueError(f'unknown message type {msgtype} (no Python message package '
                         f'provides it)') from err


def build_parser() -> argparse.ArgumentParser:
    """
    Build the command-line parser of bag_play.

    Returns
    -------
    argparse.ArgumentParser
        The parser.

    """
    parser = argparse.ArgumentParser(
        prog='bag_play',
        description='Replay a rosbag2 (sqlite3 or mcap) on ROS topics, publishing the recorded '
                    'CDR with the recorded timing. Exits 0 at the end.',
        epilog='example: bag_play road.bag --until-subscribed --remap /image_raw:=/cam1/'
               'image_raw --qos /image_raw=reliable,depth=200')
    parser.add_argument('bag', help='bag directory (with metadata.yaml) or .mcap/.db3 file')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback rate factor (default 1.0: recorded timing; 2 = twice '
                             'as fast)')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help='skip the first S seconds of the bag (default 0)')
    parser.add_argument('--loop', action='store_true', help='play again after the end')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='play only these topics (default: all)')
    parser.add_argument('--remap', action='append', default=[], metavar='OLD:=NEW',
                        help='publish topic OLD as NEW (repeatable)')
    parser.add_argument('--qos', action='append', default=[],
                        metavar='TOPIC=reliable|best_effort[,depth=N][,transient_local]',
                        help=f'QoS of one topic (repeatable; default reliable, depth '
                             f'{DEFAULT_DEPTH}, volatile). TOPIC is the published name.')
    parser.add_argument('--clock', action='store_true',
                        help='publish /clock (rosgraph_msgs/Clock) with the bag time, for '
                             'nodes with use_sim_time')
    parser.add_argument('--until-subscribed', action='store_true',
                        help='wait until every played topic has a subscriber before starting')
    parser.add_argument('--wait-for', action='append', default=[], metavar='TOPIC',
                        help='wait until TOPIC (published name) has a subscriber before '
                             'starting (repeatable)')
    parser.add_argument('--wait-timeout', type=float, default=60.0, metavar='S',
                        help='give up (exit 1) when subscribers are missing after S seconds '
                             '(default 60)')
    parser.add_argument('--no-check', action='store_true',
                        help='do not decode each message to skip corrupt ones (faster)')
    parser.add_argument('--quiet', action='store_true', help='no progress on stderr')
    return parser


class Player:
    """
    Publishers for the played topics of one bag, and the replay loop.

    Parameters
    ----------
    node : rclpy.node.Node
        Node owning the publishers.
    topics : dict
        Bag topic -> msgtype of the topics to play.
    remap : dict
        Bag topic -> published topic.
    qos : dict
        Published topic -> :class:`QosSpec`.
    clock : bool
        Whether to publish ``/clock``.

    """

    def __init__(self, node: Any, topics: dict[str, str], remap: dict[str, str],
                 qos: dict[str, QosSpec], clock: bool) -> None:
        self.node = node
        self.publishers: dict[str, Any] = {}
        self.names: dict[str, str] = {}
        for topic, msgtype in topics.items():
            name = remap.get(topic, topic)
            spec = qos.get(name, QosSpec())
            profile = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
                reliability=ReliabilityPolicy.RELIABLE if spec.reliable
                else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                else DurabilityPolicy.VOLATILE)
            self.publishers[topic] = node.create_publisher(message_class(msgtype), name, profile)
            self.names[topic] = name
        self.clock_pub = None
        if clock:
            self.clock_pub = node.create_publisher(Clock, '/clock', 10)

    def wait_for_subscribers(self, names: list[str], timeout: float) -> list[str]:
        """
        Wait until each published topic in ``names`` has a subscriber.

        Parameters
        ----------
        names : list of str
            Published topic names.
        timeout : float
            Seconds to wait at most.

        Returns
        -------
        list of str
            The topics still without a subscriber (empty on success).

        """
        by_name = {self.names[t]: pub for t, pub in self.publishers.items()}
        deadline = time.monotonic() + timeout
        while True:
            missing = [n for n in names if by_name[n].get_subscription_count() == 0]
            if not missing or time.monotonic() >= deadline:
                return missing
            time.sleep(0.02)

    def publish_clock(self, timestamp_ns: int) -> None:
        """
        Publish the bag time on ``/clock`` (when enabled).

        Parameters
        ----------
        timestamp_ns : int
            Bag time in nanoseconds.

        """
        if self.clock_pub is None:
            return
        self.clock_pub.publish(Clock(clock=Time(sec=timestamp_ns // 1_000_000_000,
                                                nanosec=timestamp_ns % 1_000_000_000)))

    def flush(self, timeout: float = 10.0) -> None:
        """
        Wait until reliable subscribers acknowledged everything published.

        Parameters
        ----------
        timeout : float
            Seconds per publisher at most.

        """
        for publisher in self.publishers.values():
            publisher.wait_for_all_acked(Duration(seconds=timeout))


def _select_topics(bag: BagReader, wanted: list[str] | None) -> dict[str, str]:
    """
    Choose the topics to play and check that each has messages.

    Parameters
    ----------
    bag : BagReader
        The open bag.
    wanted : list of str or None
        ``--topics``.

    Returns
    -------
    dict
        Bag topic -> msgtype.

    Raises
    ------
    BagError
        An unknown topic, a chosen topic with no messages, or a bag with none.

    """
    summary = bag.topics
    if wanted:
        chosen = [bag.resolve_topic(t) for t in wanted]
        for name in chosen:
            if summary[name].count == 0:
                raise BagError(f'bag {bag.path}: topic {name} has no messages')
    else:
        chosen = [name for name, info in summary.items() if info.count > 0]
        if not chosen:
            raise BagError(f'bag {bag.path}: has no messages')
        for name, info in summary.items():
            if info.count == 0:
                print(f'bag_play: bag {bag.path}: topic {name} has no messages; skipped',
                      file=sys.stderr)
    return {name: summary[name].msgtype for name in chosen}


def play(bag: BagReader, player: Player, args: argparse.Namespace) -> tuple[int, int]:
    """
    Publish the bag's messages with their recorded timing.

    Parameters
    ----------
    bag : BagReader
        The open bag.
    player : Player
        The publishers.
    args : argparse.Namespace
        ``rate``, ``start_offset``, ``loop``, ``no_check``, ``quiet``.

    Returns
    -------
    tuple of int
        Messages published and messages skipped as corrupt.

    Raises
    ------
    BagError
        A storage file that breaks off mid-way.

    """
    start_ns = bag.start_time_ns + int(args.start_offset * 1e9)
    topics = list(player.publishers)
    check = not args.no_check
    known = typestore().fielddefs
    published = bad = 0
    while True:
        wall0 = bag0 = None
        for topic, msgtype, timestamp, raw in bag.messages(topics, start_ns=start_ns):
            if wall0 is None:
                wall0, bag0 = time.monotonic(), timestamp
            # Due time: the recorded offset from the first message, over the rate.
            delay = wall0 + (timestamp - bag0) * 1e-9 / args.rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            if check and msgtype in known:
                try:
                    deserialize(raw, msgtype, where=f'bag {bag.path}')
                except BagError as err:
                    bad += 1
                    print(f'bag_play: skipped message on {topic}: {err}', file=sys.stderr)
                    continue
            player.publish_clock(timestamp)
            player.publishers[topic].publish(raw)
            published += 1
            if not args.quiet and published % 100 == 0:
                print(f'bag_play: {published} messages published', file=sys.stderr)
        if not args.loop or wall0 is None:
            return published, bad


def main(args: list[str] | None = None) -> int:
    """
    Run bag_play.

    Parameters
    ----------
    args : list of str, optional
        Command-line arguments without the program name (default
        ``sys.argv[1:]``); ROS arguments after ``--ros-args`` are passed on.

    Returns
    -------
    int
        0 at the end of the bag or on Ctrl-C; 1 for a bad bag, missing
        subscribers or a bad argument.

    """
    argv = list(sys.argv[1:] if args is None else args)
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    options = build_parser().parse_args(argv[:len(argv) - len(ros_args)])
    try:
        if not options.rate > 0:
            raise ValueError(f'--rate must be > 0, got {options.rate}')
        if options.start_offset < 0:
            raise ValueError(f'--start-offset must be >= 0, got {options.start_offset}')
        remap = dict(parse_remap(r) for r in options.remap)
        qos = dict(parse_qos(q) for q in options.qos)
        bag = BagReader(options.bag)
    except ValueError as err:
        print(f'bag_play: {err}', file=sys.stderr)
        return 1
    setup_frame_process()
    with bag:
        try:
            topics = _select_topics(bag, options.topics)
            for topic, msgtype in topics.items():
                try:
                    message_class(msgtype)
                except ValueError as err:
                    raise BagError(f'bag {bag.path}: topic {topic}: {err}') from err
        except BagError as err:
            print(f'bag_play: {err}', file=sys.stderr)
            return 1
        return _run(bag, topics, remap, qos, options, ros_args)


def _run(bag: BagReader, topics: dict[str, str], remap: dict[str, str],
         qos: dict[str, QosSpec], options: argparse.Namespace, ros_args: list[str]) -> int:
    """
    Start ROS, wait for subscribers, play, and shut down.

    Parameters
    ----------
    bag : BagReader
        The open bag.
    topics : dict
        Bag topic -> msgtype to play.
    remap : dict
        Bag topic -> published name.
    qos : dict
        Published name -> QoS.
    options : argparse.Namespace
        The parsed options.
    ros_args : list of str
        ``--ros-args ...`` for ``rclpy.init``.

    Returns
    -------
    int
        Exit status.

    """
    # Parsed first: rclpy.init would log rcl's error and raise a bare RCLError.
    if non_ros_args('bag_play', ['bag_play', *ros_args]) is None:
        return 1
    rclpy.init(args=['bag_play', *ros_args])
    node = None
    status = 0
    try:
        node = rclpy.create_node('bag_play')
        player = Player(node, topics, remap, qos, options.clock)
        waits = [absolute(t) for t in options.wait_for]
        if options.until_subscribed:
            waits += list(player.names.values())
        unknown = [w for w in waits if w not in player.names.values()]
        if unknown:
            raise ValueError(f'--wait-for {unknown[0]}: not a played topic '
                             f'({", ".join(player.names.values())})')
        missing = player.wait_for_subscribers(sorted(set(waits)), options.wait_timeout)
        if missing:
            raise ValueError(f'no subscriber on {", ".join(missing)} after '
                             f'{options.wait_timeout:g} s')
        published, bad = play(bag, player, options)
        player.flush()
        if not options.quiet or bad:
            print(f'bag_play: {bag.path}: published {published} messages'
                  + (f', skipped {bad} corrupt' if bad else ''), file=sys.stderr)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        # SIGINT/SIGTERM shut the context down at once, before Python sees the signal: the
        # publish under way then fails ("publisher's context is invalid"). That is Ctrl-C.
        if rclpy.ok():
            raise
    except ValueError as err:  # BagError too
        print(f'bag_play: {err}', file=sys.stderr)
        status = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
