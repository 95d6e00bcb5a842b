"""
What every vspeed_ros node shares: parameters, QoS, diagnostics, ``main()``.

* Parameters come from the core schema (:data:`vspeed_ros.core.params.PARAMS`):
  each :class:`~vspeed_ros.core.params.ParamSpec` becomes a ROS parameter of
  the same dotted name with a ``ParameterDescriptor`` (description, range,
  read-only). A node's own plumbing parameters (QoS, topics, files) are
  specs too, all read-only. Updates are validated whole by the core's pure
  :func:`~vspeed_ros.core.params.validate_params` in an
  ``on_set_parameters`` callback: an invalid set is rejected with the reason
  and nothing of it is applied.
* QoS: ``qos_profile_sensor_data`` (best effort, depth 5) by default for
  camera-rate topics; ``qos.reliability: reliable`` with ``qos.depth`` for
  offline replay, where no frame may be lost.
* Diagnostics: a ``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics``
  with the frame rate, the latency from the image stamp, and dropped or
  invalid frames counted per cause (each cause logged once, then at most
  every 10 s).
* :func:`run_nodes`: the Jazzy demo ``main()`` shape, with a ``--help`` that
  lists the parameters without starting ROS.
"""

import argparse
from collections import deque
import math
import sys
import time
from typing import Any, Callable, Iterable, Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import InvalidHandle, InvalidParameterTypeException, \
    InvalidParameterValueException, ParameterUninitializedException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from rclpy.task import Future
from rclpy.utilities import remove_ros_args

from vspeed_ros.core.params import PARAMS, ParamSpec, validate_params
from vspeed_ros.core.process_setup import setup_frame_process
from vspeed_ros.ros.codec import DEFAULT_MAX_PIXELS, image_to_numpy, ImageDecodeError

#: QoS of camera-rate subscriptions and image outputs (read-only: fixed at start).
QOS_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('qos.reliability', 'best_effort',
              'Reliability of camera-rate topics: best_effort (sensor data, the default '
              'for live cameras) or reliable (offline replay: no frame lost).',
              choices=('best_effort', 'reliable'), read_only=True),
    ParamSpec('qos.depth', 5,
              'History depth (keep last) of camera-rate topics; use tens of frames '
              'with reliable replay.', min=1, max=10000, read_only=True),
    ParamSpec('qos.durability', 'volatile',
              'Durability of the topics between the nodes: volatile (live cameras) or '
              'transient_local (offline replay: a link whose two ends match a little '
              'late still gets the first qos.depth messages, so no frame is lost while '
              'the graph connects). A transient_local subscription needs a '
              'transient_local publisher.',
              choices=('volatile', 'transient_local'), read_only=True),
)

#: Diagnostics publishing (read-only).
DIAGNOSTICS_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('diagnostics.period_s', 1.0,
              'Period of the /diagnostics status, in seconds.', min=0.05, max=3600.0,
              read_only=True),
)

#: Input checks of image subscriptions (read-only).
INPUT_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('max_pixels', DEFAULT_MAX_PIXELS,
              'Input images declaring more pixels (width*height) are dropped and counted '
              'before any allocation.', min=1, max=2 ** 40, read_only=True),
)

#: Start order of a node inside a graph (read-only).
CHAIN_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('wait_for_subscribers.output', False,
              'Subscribe to the input only once the main output (flow_node: flow, '
              'blob_node: blobs) has a matched subscriber, so that in a graph started at '
              'once no frame is lost between the nodes (vspeed.launch.py sets it; the '
              'intake then waits for the whole chain).', read_only=True),
)

# Largest magnitude a ROS range end may take (int64 / finite double).
_INT_LIMIT = 2 ** 62
_FLOAT_LIMIT = 1e300
# A cause of dropped frames is logged the first time, then at most this often.
_DROP_LOG_PERIOD_S = 10.0


def core_specs(groups: Iterable[str]) -> tuple[ParamSpec, ...]:
    """
    Return the core parameter specs of some groups.

    Parameters
    ----------
    groups : iterable of str
        Group names of :data:`vspeed_ros.core.params.GROUPS` (``'flow'``).

    Returns
    -------
    tuple of ParamSpec
        The specs of :data:`~vspeed_ros.core.params.PARAMS` in those groups,
        in schema order.

    """
    wanted = set(groups)
    return tuple(spec for spec in PARAMS if spec.group in wanted)


def parameter_descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """
    Build the ROS ``ParameterDescriptor`` of a spec.

    Parameters
    ----------
    spec : ParamSpec
        The parameter.

    Returns
    -------
    rcl_interfaces.msg.ParameterDescriptor
        Description, read-only flag, and an ``IntegerRange`` or
        ``FloatingPointRange`` for numbers with a range; the allowed choices
        or element range of strings and arrays in ``additional_constraints``.

    """
    descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    low = -math.inf if spec.min is None else spec.min
    high = math.inf if spec.max is None else spec.max
    if spec.kind == 'int' and (spec.min is not None or spec.max is not None):
        descriptor.integer_range = [IntegerRange(
            from_value=int(max(low, -_INT_LIMIT)), to_value=int(min(high, _INT_LIMIT)), step=0)]
    elif spec.kind == 'float' and (spec.min is not None or spec.max is not None):
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(max(low, -_FLOAT_LIMIT)), to_value=float(min(high, _FLOAT_LIMIT)),
            step=0.0)]
    elif spec.kind == 'str' and spec.choices:
        descriptor.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    elif spec.kind == 'float_array' and (spec.min is not None or spec.max is not None):
        descriptor.additional_constraints = f'each element in [{low}, {high}]'
    return descriptor


def _declare_value(spec: ParamSpec) -> Any:
    """Return what declare_parameter takes for a spec's default (arrays: a static type)."""
    if spec.kind == 'float_array':
        # An empty list has no ROS type: declare the type, the default stays ours.
        return Parameter.Type.DOUBLE_ARRAY if not spec.default else [
            float(x) for x in spec.default]
    return spec.default


def declare_specs(node: Node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """
    Declare parameters from specs and return their values (overrides applied).

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    specs : sequence of ParamSpec
        What to declare.

    Returns
    -------
    dict
        ``{name: value}``; a double array left unset is its default, as a
        tuple; other arrays are tuples too.

    Raises
    ------
    ValueError
        When an override has the wrong type or is out of range (the message
        names the parameter), or a string is not among its choices.

    """
    values: dict[str, Any] = {}
    for spec in specs:
        try:
            node.declare_parameter(spec.name, _declare_value(spec), parameter_descriptor(spec))
        except (InvalidParameterValueException, InvalidParameterTypeException) as err:
            raise ValueError(f'parameter {spec.name}: {err}') from err
        values[spec.name] = current_value(node, spec)
        if spec.choices and values[spec.name] not in spec.choices:
            raise ValueError(f'parameter {spec.name}: {values[spec.name]!r} is not one of '
                             f'{", ".join(spec.choices)}')
    return values


def current_value(node: Node, spec: ParamSpec) -> Any:
    """
    Return a declared parameter's value, arrays as tuples, unset as the default.

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    spec : ParamSpec
        The parameter.

    Returns
    -------
    object
        Its value.

    """
    try:
        value = node.get_parameter(spec.name).value
    except ParameterUninitializedException:
        return spec.default
    if spec.kind == 'float_array':
        return tuple(float(x) for x in value)
    return value


class CoreParameters:
    """
    The core parameters of one node: declared, validated, updated atomically.

    Parameters
    ----------
    node : rclpy.node.Node
        The node to declare them on.
    specs : sequence of ParamSpec
        The core specs the node uses (see :func:`core_specs`).
    apply : callable
        ``apply(values)`` with the complete validated set (every core
        parameter, :func:`~vspeed_ros.core.params.validate_params` output),
        at start and on each accepted update; it rebuilds the node's core
        step. A ``ValueError`` it raises rejects the update.

    Raises
    ------
    ValueError
        When the start values (defaults and overrides) are invalid.

    """

    def __init__(self, node: Node, specs: Sequence[ParamSpec],
                 apply: Callable[[dict[str, Any]], None]) -> None:
        self._node = node
        self._names = {spec.name for spec in specs}
        self._apply = apply
        given = declare_specs(node, specs)
        self.values = validate_params(given)
        apply(self.values)
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        """
        Validate a whole parameter update and apply it, or reject it with the reason.

        Parameters
        ----------
        parameters : list of rclpy.parameter.Parameter
            The update (ROS has already checked types, ranges, read-only).

        Returns
        -------
        rcl_interfaces.msg.SetParametersResult
            Successful, or not with the validation message as the reason.

        """
        update = {}
        for parameter in parameters:
            if parameter.name in self._names:
                value = parameter.value
                if parameter.type_ == Parameter.Type.DOUBLE_ARRAY:
                    value = tuple(float(x) for x in value)
                update[parameter.name] = value
        if not update:
            return SetParametersResult(successful=True)
        try:
            values = validate_params(update, base=self.values)
            self._apply(values)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.values = values
        self._node.get_logger().info(
            'parameters updated: ' + ', '.join(f'{k}={v!r}' for k, v in sorted(update.items())))
        return SetParametersResult(successful=True)


def _durability(values: Mapping[str, Any]) -> DurabilityPolicy:
    """Return the durability policy of the ``qos.durability`` value (volatile if absent)."""
    if values.get('qos.durability', 'volatile') == 'transient_local':
        return DurabilityPolicy.TRANSIENT_LOCAL
    return DurabilityPolicy.VOLATILE


def qos_from_values(values: Mapping[str, Any]) -> QoSProfile:
    """
    Return the QoS profile of camera-rate topics from the ``qos.*`` values.

    Parameters
    ----------
    values : mapping
        ``qos.reliability``, ``qos.depth`` and ``qos.durability`` (see
        :data:`QOS_SPECS`).

    Returns
    -------
    rclpy.qos.QoSProfile
        ``qos_profile_sensor_data`` with the given depth for best_effort;
        reliable, keep-last depth otherwise; the durability as given.

    """
    depth = int(values['qos.depth'])
    if values['qos.reliability'] == 'reliable':
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=_durability(values))
    return QoSProfile(history=qos_profile_sensor_data.history, depth=depth,
                      reliability=qos_profile_sensor_data.reliability,
                      durability=_durability(values))


def table_qos(values: Mapping[str, Any]) -> QoSProfile:
    """
    Return the profile of the table topics (blobs, vehicles) from the ``qos.*`` values.

    Parameters
    ----------
    values : mapping
        ``qos.depth`` and ``qos.durability``.

    Returns
    -------
    rclpy.qos.QoSProfile
        Reliable (tables are small), keep last ``max(qos.depth, 10)``, the
        durability as given.

    """
    profile = reliable_qos(max(int(values['qos.depth']), 10))
    profile.durability = _durability(values)
    return profile


def reliable_qos(depth: int) -> QoSProfile:
    """
    Return a reliable keep-last profile (tables and markers: small, never lost).

    Parameters
    ----------
    depth : int
        History depth.

    Returns
    -------
    rclpy.qos.QoSProfile
        Reliable, volatile, keep last ``depth``. A reliable publisher also
        serves best-effort subscribers.

    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


class Fanout:
    """
    A publisher plus in-process listeners: the pipeline's no-copy link.

    ``publish(msg, payload)`` hands ``payload`` (the decoded numpy data, or
    any object) to every listener by a direct call and serialises ``msg``
    onto the topic only when someone subscribes to it. ``msg`` may be a
    callable building the message, so nothing is encoded for nobody.

    Parameters
    ----------
    publisher : rclpy.publisher.Publisher
        The topic.

    """

    def __init__(self, publisher: Any) -> None:
        self.publisher = publisher
        self.listeners: list[Callable[..., None]] = []

    def wanted(self) -> bool:
        """
        Tell whether anyone takes the output (a subscriber or a listener).

        Returns
        -------
        bool
            True when the message or the payload has a receiver.

        """
        return bool(self.listeners) or self.publisher.get_subscription_count() > 0

    def publish(self, msg: Any, *payload: Any) -> None:
        """
        Publish to subscribers and call the listeners with ``payload``.

        Parameters
        ----------
        msg : message or callable
            The message, or a function of no arguments returning it.
        *payload : object
            Arguments of each listener call.

        """
        if self.publisher.get_subscription_count() > 0:
            self.publisher.publish(msg() if callable(msg) else msg)
        for listener in self.listeners:
            listener(*payload)


def subscribe_after_output(node: Node, output: Any, wait: bool,
                           subscribe: Callable[[], Any]) -> None:
    """
    Create a node's input subscription now, or once its output has a matched subscriber.

    Parameters
    ----------
    node : rclpy.node.Node
        The node (its timer polls the output, its logger says what happens).
    output : rclpy.publisher.Publisher
        The main output.
    wait : bool
        ``wait_for_subscribers.output``: hold the input until ``output``
        counts a matched subscription (writer side, as Fast DDS matches).
    subscribe : callable
        Creates the input subscription.

    """
    if not wait or output.get_subscription_count() > 0:
        subscribe()
        return
    node.get_logger().info(f'wait_for_subscribers.output: subscribing to the input once '
                           f'{output.topic_name} has a subscriber')
    timer = None

    def check() -> None:
        if timer is None or output.get_subscription_count() == 0:
            return
        node.destroy_timer(timer)
        node.get_logger().info(f'{output.topic_name} subscribed: subscribing to the input')
        subscribe()

    # The steady clock: with use_sim_time the node clock stands still until /clock,
    # which a replay publishes only once the graph is subscribed.
    timer = node.create_timer(0.05, check,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))


def stamp_key(stamp: Any) -> int:
    """
    Return a stamp as integer nanoseconds (a dictionary key).

    Parameters
    ----------
    stamp : builtin_interfaces.msg.Time
        A header stamp.

    Returns
    -------
    int
        ``sec * 10^9 + nanosec``.

    """
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def decode_image(msg: Any, drops: 'DropCounter', *, max_pixels: int,
                 encodings: tuple[str, ...] | None = None, cause: str = 'decode') -> Any:
    """
    Decode an input image, or count it as dropped and return None.

    Parameters
    ----------
    msg : sensor_msgs.msg.Image
        The received message.
    drops : DropCounter
        Where a refusal is counted and logged (once per cause, rate limited).
    max_pixels : int
        Largest ``width * height`` accepted, checked before any allocation.
    encodings : tuple of str, optional
        Encodings this input accepts (default: every codec encoding).
    cause : str, optional
        The drop cause counted on refusal.

    Returns
    -------
    numpy.ndarray or None
        The image, or None when it was dropped.

    """
    try:
        return image_to_numpy(msg, max_pixels=max_pixels, encodings=encodings)
    except ImageDecodeError as err:
        drops.drop(cause, str(err))
        return None


def subscription_events(node: Node, topic: str, drops: 'DropCounter',
                        setting: str = 'qos.reliability') -> SubscriptionEventCallbacks:
    """
    Return event callbacks that explain a QoS mismatch and count lost messages.

    Parameters
    ----------
    node : rclpy.node.Node
        The subscribing node (its logger).
    topic : str
        The topic, for the message.
    drops : DropCounter
        Lost messages reported by the middleware are counted as ``lost``.
    setting : str
        The parameter that sets this subscription's reliability.

    Returns
    -------
    rclpy.qos_event.SubscriptionEventCallbacks
        ``incompatible_qos`` logs an error with the fix; ``message_lost``
        counts the lost messages.

    """
    def on_incompatible(event: Any) -> None:
        policy = getattr(event.last_policy_kind, 'name', str(event.last_policy_kind))
        node.get_logger().error(
            f'{topic}: a publisher offers QoS incompatible with this subscription '
            f'(policy {policy}, {event.total_count} so far): no message will arrive. Fix: '
            f'run this node with -p {setting}:=best_effort, or make the publisher reliable')

    def on_lost(event: Any) -> None:
        if event.total_count_change > 0:
            drops.counts['lost'] = drops.counts.get('lost', 0) + int(event.total_count_change)

    return SubscriptionEventCallbacks(incompatible_qos=on_incompatible, message_lost=on_lost)


class DropCounter:
    """
    Frames dropped or invalid, counted per cause, each cause logged sparingly.

    Parameters
    ----------
    logger : rclpy.impl.rcutils_logger.RcutilsLogger
        Where the warnings go.

    """

    def __init__(self, logger: Any) -> None:
        self._logger = logger
        self.counts: dict[str, int] = {}
        self._logged_at: dict[str, float] = {}

    def drop(self, cause: str, detail: str = '') -> None:
        """
        Count one dropped frame; warn on the first of a cause, then every 10 s.

        Parameters
        ----------
        cause : str
            Short key (``'decode'``, ``'shape'``, ``'stamp'``...).
        detail : str
            The reason of this occurrence, for the log line.

        """
        self.counts[cause] = self.counts.get(cause, 0) + 1
        now = time.monotonic()
        last = self._logged_at.get(cause)
        if last is None or now - last >= _DROP_LOG_PERIOD_S:
            self._logged_at[cause] = now
            self._logger.warning(f'frame dropped ({cause}, {self.counts[cause]} so far): '
                                 f'{detail}')

    @property
    def total(self) -> int:
        """
        Return the number of frames dropped for any cause.

        Returns
        -------
        int
            Sum over causes.

        """
        return sum(self.counts.values())


class Diagnostics:
    """
    Frame rate, latency and drops of a node, published on ``/diagnostics``.

    The rate is frames per second of the node clock over the last
    ``window`` frames; the latency of a frame is the node clock at the end
    of its processing minus its ``header.stamp`` (meaningful when stamps are
    capture times of this machine, or with ``use_sim_time`` on replay).

    Parameters
    ----------
    node : rclpy.node.Node
        The node; its clock, logger and a publisher on ``/diagnostics``.
    period_s : float
        Publishing period in seconds.
    extra : callable, optional
        Returns more ``{key: value}`` pairs for the status (live tracks...).
    window : int
        Frames the rate and latency statistics cover.

    """

    def __init__(self, node: Node, period_s: float,
                 extra: Callable[[], Mapping[str, Any]] | None = None,
                 window: int = 100) -> None:
        self._node = node
        self._extra = extra
        self.drops = DropCounter(node.get_logger())
        self.frames = 0
        #: Subscriptions matched by each watched output (:meth:`matched_events`).
        self.subscribers: dict[str, int] = {}
        self._times: deque[float] = deque(maxlen=window)
        self._latencies: deque[float] = deque(maxlen=window)
        self._drops_reported = 0
        self._publisher = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._timer = node.create_timer(period_s, self.publish)

    def frame_done(self, stamp: Any) -> None:
        """
        Record one processed frame.

        Parameters
        ----------
        stamp : builtin_interfaces.msg.Time
            Its ``header.stamp``.

        """
        now_ns = self._node.get_clock().now().nanoseconds
        self.frames += 1
        self._times.append(now_ns * 1e-9)
        stamp_ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        self._latencies.append((now_ns - stamp_ns) * 1e-9)

    def matched_events(self, topic: str) -> PublisherEventCallbacks:
        """
        Return publisher event callbacks that count an output's matched subscriptions.

        Parameters
        ----------
        topic : str
            The output; reported as ``subscribers_<topic>`` in the status, so
            a user (or a test) sees that a link of the graph is up before any
            frame relies on it.

        Returns
        -------
        rclpy.event_handler.PublisherEventCallbacks
            ``matched`` keeps :attr:`subscribers` current.

        """
        self.subscribers[topic] = 0

        def on_matched(event: Any) -> None:
            self.subscribers[topic] = int(event.current_count)

        return PublisherEventCallbacks(matched=on_matched)

    def rate_hz(self) -> float:
        """
        Return the processed frame rate over the window.

        Returns
        -------
        float
            Frames per second (0 with fewer than two frames).

        """
        if len(self._times) < 2 or self._times[-1] <= self._times[0]:
            return 0.0
        return (len(self._times) - 1) / (self._times[-1] - self._times[0])

    def status(self) -> DiagnosticStatus:
        """
        Build the current status.

        Returns
        -------
        diagnostic_msgs.msg.DiagnosticStatus
            OK, or WARN when frames were dropped since the last status.

        """
        latencies = sorted(self._latencies)
        values = {'frames': self.frames, 'rate_hz': f'{self.rate_hz():.2f}',
                  'dropped': self.drops.total}
        if latencies:
            values['latency_p50_ms'] = f'{1e3 * latencies[len(latencies) // 2]:.1f}'
            values['latency_max_ms'] = f'{1e3 * latencies[-1]:.1f}'
        for cause, count in sorted(self.drops.counts.items()):
            values[f'dropped_{cause}'] = count
        for topic, count in sorted(self.subscribers.items()):
            values[f'subscribers_{topic}'] = count
        if self._extra is not None:
            values.update(self._extra())
        new_drops = self.drops.total - self._drops_reported
        self._drops_reported = self.drops.total
        level, message = DiagnosticStatus.OK, 'ok'
        if new_drops:
            level, message = DiagnosticStatus.WARN, f'{new_drops} frame(s) dropped'
        return DiagnosticStatus(
            level=level, name=self._node.get_fully_qualified_name(), message=message,
            hardware_id=self._node.get_name(),
            values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])

    def publish(self) -> None:
        """Publish the status on ``/diagnostics``."""
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [self.status()]
        self._publisher.publish(msg)


def format_parameters(specs: Sequence[ParamSpec]) -> str:
    """
    Return the parameter table a node's ``--help`` prints.

    Parameters
    ----------
    specs : sequence of ParamSpec
        The node's parameters.

    Returns
    -------
    str
        One entry per parameter: name, type, default, range or choices,
        read-only, and the description.

    """
    lines = ['parameters (set with --ros-args -p name:=value or --params-file FILE):']
    for spec in specs:
        default = list(spec.default) if spec.kind == 'float_array' else spec.default
        limits = ''
        if spec.choices:
            limits = ', one of ' + '|'.join(spec.choices)
        elif spec.min is not None or spec.max is not None:
            low = '-inf' if spec.min is None else f'{spec.min:g}'
            high = 'inf' if spec.max is None else f'{spec.max:g}'
            limits = f', range [{low}, {high}]'
        flag = ', read-only' if spec.read_only else ''
        lines.append(f'  {spec.name} ({spec.kind}, default {default!r}{limits}{flag})')
        lines.append(f'      {spec.description}')
    return '\n'.join(lines)


def ros_args_error(err: Exception) -> str:
    """
    Return the first line of an rcl argument error without rcl's source locations.

    Parameters
    ----------
    err : Exception
        The ``RCLInvalidROSArgsError`` of ``remove_ros_args`` or ``rclpy.init``.

    Returns
    -------
    str
        For example ``Couldn't parse params file: '--params-file x.yaml'.
        Error: Error opening YAML file``.

    """
    text = ' '.join(str(err).split())
    text = text.removeprefix('Failed to parse ROS arguments: ')
    # rcl appends ", at /path/file.c:NNN" for every frame of its error stack.
    return text.split(', at ')[0].strip()


def non_ros_args(prog: str, argv: list[str]) -> list[str] | None:
    """
    Return the arguments of a command line outside ``--ros-args``, or None if those are bad.

    A missing or unparsable ``--params-file`` (rcl also refuses YAML
    aliases) is reported as one line, ``PROG: invalid ROS arguments: ...``,
    on stderr; the caller then exits with status 1.

    Parameters
    ----------
    prog : str
        Program name for the message.
    argv : list of str
        Command line including the program name.

    Returns
    -------
    list of str or None
        The non-ROS arguments after the program name; None after an error.

    """
    try:
        return remove_ros_args(argv)[1:]
    except _rclpy.RCLInvalidROSArgsError as err:
        print(f'{prog}: invalid ROS arguments: {ros_args_error(err)}', file=sys.stderr)
        return None


def shutdown_executor(executor: Executor | None) -> None:
    """
    Shut an executor down while its context still exists.

    An executor and its nodes reference each other, so without this the
    executor is freed by the cycle collector at interpreter exit, after the
    context: its ``__del__`` then fails on the destroyed SIGINT guard
    condition and prints a traceback (``InvalidHandle``) on a clean exit.

    Parameters
    ----------
    executor : rclpy.executors.Executor or None
        The executor; None does nothing.

    """
    if executor is None:
        return
    try:
        executor.shutdown(timeout_sec=1.0)
    except InvalidHandle:
        # The signal's shutdown destroyed a guard condition first: nothing left to free.
        pass


def interrupted(err: BaseException) -> bool:
    """
    Tell whether an exception was caused by Ctrl-C (a KeyboardInterrupt in its chain).

    A SIGINT that arrives while a numba-compiled function runs raises the
    KeyboardInterrupt inside numba, which re-raises it as a ``SystemError``
    ("returned a result with an exception set") with the interrupt as its
    cause: that is a Ctrl-C too, not a failure.

    Parameters
    ----------
    err : BaseException
        The exception caught.

    Returns
    -------
    bool
        True when ``err`` or one of its causes or contexts is a
        KeyboardInterrupt.

    """
    seen: set[int] = set()
    current: BaseException | None = err
    while current is not None and id(current) not in seen:
        if isinstance(current, KeyboardInterrupt):
            return True
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return False


def run_nodes(make_nodes: Callable[[], list[Node]], args: list[str] | None, prog: str,
              description: str, specs: Sequence[ParamSpec],
              until: Callable[[], Future] | None = None) -> int:
    """
    Run nodes on one executor until Ctrl-C: the ``main()`` of every vspeed_ros node.

    ``--help`` prints the usage and the parameter table and returns 0
    without starting ROS. Otherwise: ``rclpy.init(args=...)``, build the
    nodes, spin, and on ``KeyboardInterrupt`` or ``ExternalShutdownException``
    destroy the nodes (they flush reports there) and ``rclpy.try_shutdown()``.
    A ``ValueError`` while building (a bad parameter or file) is printed as
    one line on stderr and gives exit status 1.

    Parameters
    ----------
    make_nodes : callable
        Builds the nodes after ``rclpy.init``.
    args : list of str or None
        Command line including the program name (``sys.argv`` when None).
    prog : str
        Program name for the usage line.
    description : str
        One paragraph for ``--help``.
    specs : sequence of ParamSpec
        The parameters listed by ``--help``.
    until : callable, optional
        Returns a future (after ``make_nodes``); spinning also ends when it
        completes (an input that is done).

    Returns
    -------
    int
        Exit status.

    """
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(
        prog=prog, description=description, epilog=format_parameters(specs),
        usage=f'{prog} [-h] [--ros-args [-r from:=to] [-p name:=value] '
              f'[--params-file FILE] ...]',
        formatter_class=argparse.RawDescriptionHelpFormatter)
    own_args = non_ros_args(prog, argv)
    if own_args is None:
        return 1
    parser.parse_args(own_args)
    setup_frame_process()
    rclpy.init(args=argv)
    nodes: list[Node] = []
    executor = None
    try:
        nodes = make_nodes()
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        if until is None:
            executor.spin()
        else:
            executor.spin_until_future_complete(until())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        # SIGINT/SIGTERM invalidate the context at once, even under a running callback
        # (its publish fails): that is a shutdown too. With the context valid, a real error.
        if rclpy.ok():
            raise
    except SystemError as err:
        # Ctrl-C while a numba kernel runs: numba wraps the KeyboardInterrupt.
        if not interrupted(err):
            raise
    except ValueError as err:
        print(f'{prog}: {err}', file=sys.stderr)
        return 1
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        shutdown_executor(executor)
        rclpy.try_shutdown()
    return 0
