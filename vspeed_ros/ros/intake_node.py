"""
intake_node: a camera, stream, video file, image folder or topic -> image_raw, camera_info.

Time stamps (``header.stamp``):

* video files and image folders: the node clock when the first frame is
  published plus the frame's presentation time since the first frame (so a
  replayed file looks live, and the spacing is the file's own);
* V4L2 devices and RTSP/HTTP streams: the capture time (system clock);
* ``topic:NAME``: the original stamp of each received message.

Frames are paced at ``rate`` times the file's rate (``rate: 0`` publishes
each frame once every reliable subscriber has acknowledged the previous one:
as fast as the subscribers take them). At the end of a file the node stops
publishing (never repeating the last frame), loops when ``loop`` is set, and
exits when ``exit_when_done`` is set. A file or folder that fails instead (its
decoder crashed, a read error) ends the node with the error on stderr, naming
the source and the frame, and exit status 1, with ``exit_when_done`` or not:
no frame will come after it. A live source reconnects instead.
"""

import math
import sys
import threading
import time
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.task import Future
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import Header

from vspeed_ros.core.intake.decoder import BACKENDS, RTSP_TRANSPORTS
from vspeed_ros.core.intake.frame import Frame
from vspeed_ros.core.intake.sources import FrameSource, open_source, prepare_image, SourceError
from vspeed_ros.core.pipeline.params import ParamSpec
from vspeed_ros.core.pipeline.process_setup import setup_frame_process
from vspeed_ros.ros.codec import camera_info_from_calibration, \
    compressed_to_numpy, DEFAULT_MAX_PIXELS, image_to_numpy, ImageDecodeError, \
    numpy_to_image, to_bgr
from vspeed_ros.ros.node_main import non_ros_args
from vspeed_ros.ros.node_params import declare_specs, format_parameters
from vspeed_ros.ros.node_qos import qos_from_values, table_qos
from vspeed_ros.ros.node_specs import DIAGNOSTICS_SPECS, QOS_SPECS

#: Choices of ``wait_for_subscribers.mode``.
WAIT_MODES = ('auto', 'always', 'never')

#: The parameters of intake_node (plus qos.* and diagnostics.period_s).
INTAKE_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('source', '',
              'What to read: a video file; an image directory or glob; a V4L2 device '
              '(0 or /dev/video0); an rtsp:// or http:// URL; or topic:NAME to '
              'republish a sensor_msgs/Image topic (CompressedImage when NAME ends in '
              '"compressed").', read_only=True),
    ParamSpec('rate', 1.0,
              "Playback rate of files and folders: 1.0 = the file's own rate, 2.0 = "
              'twice as fast, 0 = as fast as the subscribers take frames (reliable QoS).',
              min=0.0, max=1000.0),
    ParamSpec('loop', False, 'Start a file or folder again after its last frame.',
              read_only=True),
    ParamSpec('start_frame', 0, 'Index of the first frame of a file or folder.',
              min=0, max=2 ** 31 - 1, read_only=True),
    ParamSpec('end_frame', -1,
              'Stop before this frame index (exclusive); -1 = to the end.',
              min=-1, max=2 ** 31 - 1, read_only=True),
    ParamSpec('fps', 0.0,
              'Frame rate of an image folder (0 = 30), or to override a video header '
              "(0 = the header's).", min=0.0, max=1000.0, read_only=True),
    ParamSpec('width', 0, 'Resize to this width in pixels (0 = keep, or follow height).',
              min=0, max=16384),
    ParamSpec('height', 0, 'Resize to this height in pixels (0 = keep, or follow width).',
              min=0, max=16384),
    ParamSpec('grayscale', False, 'Publish mono8 instead of bgr8.'),
    ParamSpec('frame_id', 'camera', 'header.frame_id of image_raw and camera_info.'),
    ParamSpec('calibration_path', '',
              'Calibration YAML (DESIGN.md format) for camera_info; empty: camera_info is '
              'published uncalibrated (K, R, P zero, the sensor_msgs convention), still one '
              'per frame with its header.', read_only=True),
    ParamSpec('exit_when_done', False, 'Exit (status 0) after the last frame of a file '
              '(a file that fails, its decoder crashed, ends the node with status 1 '
              'either way).', read_only=True),
    ParamSpec('open_timeout_s', 5.0, 'Stream open timeout in seconds.', min=0.1,
              max=600.0, read_only=True),
    ParamSpec('read_timeout_s', 5.0,
              'Stream read timeout in seconds; a stream that stays silent longer is '
              'reconnected (with exponential backoff).', min=0.1, max=600.0, read_only=True),
    ParamSpec('decoder', 'pyav',
              'Decoder of video files and streams, run in a child process so a crash on a '
              'bad input ends the file or reconnects the stream instead of the node: pyav '
              '(PyAV) or opencv (cv2.VideoCapture, the fallback). Devices and image folders '
              'are read by OpenCV.', choices=BACKENDS, read_only=True),
    ParamSpec('rtsp_transport', 'tcp',
              'Transport of rtsp:// streams read with pyav: tcp, udp or auto.',
              choices=RTSP_TRANSPORTS, read_only=True),
    ParamSpec('max_pixels', DEFAULT_MAX_PIXELS,
              'Frames with more pixels (width*height) are dropped and counted.',
              min=1, max=2 ** 40, read_only=True),
    ParamSpec('wait_for_subscribers.mode', 'auto',
              'Hold the first frame until image_raw has wait_for_subscribers.count matched '
              'subscribers, so nodes started at the same time lose no frame: always, never, '
              'or auto (files, folders and topic: sources such as a bag replay wait; V4L2 '
              'devices and streams do not).',
              choices=WAIT_MODES, read_only=True),
    ParamSpec('wait_for_subscribers.count', 1,
              'Matched image_raw subscribers to wait for (vspeed.launch.py: 3, flow_node, '
              'blob_node and speed_node).', min=1, max=1000, read_only=True),
    ParamSpec('wait_for_subscribers.timeout_s', 60.0,
              'Start anyway, with a warning, after waiting this many seconds; 0: wait as '
              'long as it takes.', min=0.0, max=86400.0, read_only=True),
)

ALL_SPECS = INTAKE_SPECS + QOS_SPECS + DIAGNOSTICS_SPECS
DESCRIPTION = ('Read a video file, image folder, V4L2 camera, RTSP/HTTP stream or image topic '
               'and publish image_raw (sensor_msgs/Image) and camera_info, with /diagnostics.')


def validate_update(update: dict[str, Any], current: dict[str, Any]) -> dict[str, Any]:
    """
    Validate a run-time parameter update of intake_node (pure).

    Parameters
    ----------
    update : dict
        ``{name: value}`` being set.
    current : dict
        The node's current values.

    Returns
    -------
    dict
        The complete new set of values.

    Raises
    ------
    ValueError
        Naming the parameter: a non-finite or negative rate, a negative
        size, or an empty frame_id.

    """
    values = {**current, **update}
    rate = values['rate']
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate >= 0):
        raise ValueError(f'parameter rate: must be a finite number >= 0, got {rate!r}')
    for name in ('width', 'height'):
        if values[name] < 0:
            raise ValueError(f'parameter {name}: must be >= 0, got {values[name]}')
    if not str(values['frame_id']).strip():
        raise ValueError('parameter frame_id: must not be empty')
    return values


def waits_for_subscribers(mode: str, spec: str, live: bool) -> bool:
    """
    Tell whether intake_node holds its first frame until image_raw is subscribed.

    Parameters
    ----------
    mode : str
        ``wait_for_subscribers.mode``: ``'always'``, ``'never'`` or ``'auto'``.
    spec : str
        The ``source`` parameter.
    live : bool
        Whether the opened source is a live one (V4L2 device, stream).

    Returns
    -------
    bool
        ``always``: True, ``never``: False; ``auto``: True for files, folders
        and ``topic:`` sources (a bag replay: every frame counts, and nothing
        is lost by subscribing late to a live topic), False for live cameras
        and streams, whose frames are gone if not taken.

    """
    if mode == 'always':
        return True
    if mode == 'never':
        return False
    return spec.startswith('topic:') or not live


def image_encoding(image: Any) -> str:
    """
    Choose the ROS encoding of a source image.

    Parameters
    ----------
    image : numpy.ndarray
        A frame: uint8 mono or BGR, or uint16 mono.

    Returns
    -------
    str
        mono8, bgr8 or mono16.

    Raises
    ------
    ValueError
        Any other dtype or shape.

    """
    if image.dtype.name == 'uint8' and image.ndim == 2:
        return 'mono8'
    if image.dtype.name == 'uint8' and image.ndim == 3 and image.shape[2] == 3:
        return 'bgr8'
    if image.dtype.name == 'uint16' and image.ndim == 2:
        return 'mono16'
    raise ValueError(f'frame of dtype {image.dtype} and shape {image.shape} has no encoding')


class IntakeNode(Node):
    """
    Publish frames of a source on ``image_raw`` and ``camera_info``.

    Parameters
    ----------
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``,
        ``parameter_overrides``...).

    Raises
    ------
    ValueError
        A bad parameter, source or calibration file (the message names it).

    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('intake_node', **kwargs)
        self.values = declare_specs(self, ALL_SPECS)
        self.values = validate_update({}, self.values)
        self.add_on_set_parameters_callback(self._on_set)
        self.done = Future()
        self.finished = threading.Event()
        #: Why a file or folder source ended early ('' when it did not).
        self.failure = ''
        self.published = 0
        self.dropped = 0
        self.status_message = 'starting'
        self._warned_size = False
        self._dropped_reported = 0
        self._last_publish = time.monotonic()
        self._camera_info = None
        if self.values['calibration_path']:
            path = self.values['calibration_path']
            try:
                self._camera_info = camera_info_from_calibration(path, Header())
            except ValueError as err:
                raise ValueError(f'calibration_path {path}: {err}') from err
        spec = str(self.values['source']).strip()
        if not spec:
            raise ValueError('parameter source: empty; give a file, folder, device, URL or '
                             'topic:NAME')
        as_fast_as_taken = self.values['rate'] == 0
        qos = table_qos(self.values) if as_fast_as_taken else qos_from_values(self.values)
        self.image_pub = self.create_publisher(Image, 'image_raw', qos)
        self.info_pub = self.create_publisher(CameraInfo, 'camera_info', qos)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(self.values['diagnostics.period_s'], self.publish_diagnostics)
        self.create_timer(0.05, self._check_done)
        self.source: FrameSource | None = None
        self._thread: threading.Thread | None = None
        self._wait_started = time.monotonic()
        self._wait_timer = None
        if spec.startswith('topic:'):
            if not spec[len('topic:'):]:
                raise ValueError('parameter source: topic: needs a topic name (topic:NAME)')
            if not waits_for_subscribers(self.values['wait_for_subscribers.mode'], spec, False):
                self._subscribe(spec[len('topic:'):], qos)
                return
            # Subscribe to the input only once image_raw is subscribed: a replay waiting
            # for this node's subscription (bag_play --wait-for) then loses no frame.
            self._log_waiting()
            # On the steady clock: with use_sim_time the node clock stands still until a
            # replay publishes /clock, which it does only once this node subscribes.
            self._wait_timer = self.create_timer(
                0.05, lambda: self._subscribe_when_ready(spec[len('topic:'):], qos),
                clock=Clock(clock_type=ClockType.STEADY_TIME))
            return
        self.source = open_source(
            spec, loop=self.values['loop'], start_frame=self.values['start_frame'],
            end_frame=self.values['end_frame'], fps=self.values['fps'],
            open_timeout_s=self.values['open_timeout_s'],
            read_timeout_s=self.values['read_timeout_s'],
            max_pixels=self.values['max_pixels'], decoder=self.values['decoder'],
            rtsp_transport=self.values['rtsp_transport'])
        self._thread = threading.Thread(target=self._run, name='intake', daemon=True)
        self._thread.start()

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        """
        Apply a run-time update whole, or reject it with the reason.

        Parameters
        ----------
        parameters : list of rclpy.parameter.Parameter
            The update.

        Returns
        -------
        rcl_interfaces.msg.SetParametersResult
            Successful, or not with the reason.

        """
        update = {p.name: p.value for p in parameters if p.name in self.values}
        try:
            values = validate_update(update, self.values)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.values = values
        return SetParametersResult(successful=True)

    def _log_waiting(self) -> None:
        """Log and show in the diagnostics that the first frame waits for subscribers."""
        count = self.values['wait_for_subscribers.count']
        self.status_message = f'waiting for {count} subscriber(s) of image_raw'
        self.get_logger().info(f'wait_for_subscribers: waiting for {count} matched '
                               f'subscriber(s) of {self.image_pub.topic_name}')

    def _subscribers_ready(self) -> bool:
        """
        Tell whether the wait for image_raw subscribers is over (matched or timed out).

        Returns
        -------
        bool
            True once image_raw has ``wait_for_subscribers.count`` matched
            subscriptions (writer side, as Fast DDS counts them), or
            ``wait_for_subscribers.timeout_s`` passed (a warning then says
            how many had matched).

        """
        wanted = self.values['wait_for_subscribers.count']
        count = self.image_pub.get_subscription_count()
        if count >= wanted:
            self.get_logger().info(f'wait_for_subscribers: {count} subscriber(s) of '
                                   f'{self.image_pub.topic_name} matched; starting')
            return True
        timeout = self.values['wait_for_subscribers.timeout_s']
        if timeout > 0 and time.monotonic() - self._wait_started >= timeout:
            self.get_logger().warning(
                f'wait_for_subscribers: {count} of {wanted} subscriber(s) of '
                f'{self.image_pub.topic_name} after {timeout:g} s; starting anyway (frames '
                f'published before the others subscribe are lost)')
            return True
        return False

    def _subscribe_when_ready(self, topic: str, qos: Any) -> None:
        """
        Subscribe to a ``topic:`` source once image_raw is subscribed (timer).

        Parameters
        ----------
        topic : str
            The input topic.
        qos : rclpy.qos.QoSProfile
            Subscription QoS.

        """
        if self._wait_timer is None or not self._subscribers_ready():
            return
        self.destroy_timer(self._wait_timer)
        self._wait_timer = None
        self._subscribe(topic, qos)

    def _subscribe(self, topic: str, qos: Any) -> None:
        """
        Republish an existing image topic (original stamps kept).

        Parameters
        ----------
        topic : str
            The topic; CompressedImage when it ends in ``compressed``.
        qos : rclpy.qos.QoSProfile
            Subscription QoS.

        """
        if not topic:
            raise ValueError('parameter source: topic: needs a topic name (topic:NAME)')
        compressed = topic.endswith('compressed')
        self.status_message = f'republishing {topic}'
        # Volatile on the input side: it matches a publisher of either durability.
        qos = QoSProfile(history=qos.history, depth=qos.depth, reliability=qos.reliability,
                         durability=DurabilityPolicy.VOLATILE)
        self.create_subscription(CompressedImage if compressed else Image, topic,
                                 lambda msg: self._on_image(msg, compressed), qos)

    def _on_image(self, msg: Any, compressed: bool) -> None:
        """
        Decode a received image and publish it prepared.

        Parameters
        ----------
        msg : sensor_msgs.msg.Image or CompressedImage
            The message.
        compressed : bool
            Its kind.

        """
        try:
            if compressed:
                image = compressed_to_numpy(msg, max_pixels=self.values['max_pixels'])
            else:
                image = image_to_numpy(msg, max_pixels=self.values['max_pixels'])
                if msg.encoding == 'rgb8':
                    image = to_bgr(image, 'rgb8')
        except ImageDecodeError as err:
            self._drop(str(err))
            return
        self._publish(image, msg.header.stamp)

    def _drop(self, reason: str) -> None:
        """
        Count a dropped frame and warn (throttled).

        Parameters
        ----------
        reason : str
            Why it was dropped.

        """
        self.dropped += 1
        self.get_logger().warning(f'frame dropped ({self.dropped} so far): {reason}',
                                  throttle_duration_sec=10.0)

    def _publish(self, image: Any, stamp: Any) -> None:
        """
        Resize/convert one frame and publish it with camera_info.

        Parameters
        ----------
        image : numpy.ndarray
            The frame.
        stamp : builtin_interfaces.msg.Time
            Its ``header.stamp``.

        """
        try:
            image = prepare_image(image, width=self.values['width'],
                                  height=self.values['height'],
                                  grayscale=self.values['grayscale'])
            msg = numpy_to_image(image, image_encoding(image),
                                 Header(stamp=stamp, frame_id=self.values['frame_id']))
        except ValueError as err:
            self._drop(str(err))
            return
        self.image_pub.publish(msg)
        if self._camera_info is not None:
            size = (self._camera_info.width, self._camera_info.height)
            if size != (msg.width, msg.height) and not self._warned_size:
                self._warned_size = True
                self.get_logger().warning(
                    f'calibration is for {size[0]}x{size[1]} but frames are '
                    f'{msg.width}x{msg.height}: camera_info does not match the images')
            self._camera_info.header = msg.header
            self.info_pub.publish(self._camera_info)
        else:
            # Uncalibrated (K[0] == 0), but one per frame all the same: speed_node can
            # number the frames on it without receiving each image.
            self.info_pub.publish(CameraInfo(header=msg.header, width=msg.width,
                                             height=msg.height))
        self.published += 1
        self._last_publish = time.monotonic()

    def _run(self) -> None:
        """Read, pace and publish the source's frames (worker thread)."""
        source = self.source
        self.status_message = f'reading {source.name}'
        wall0 = stamp0 = clock0_ns = None
        if waits_for_subscribers(self.values['wait_for_subscribers.mode'],
                                 str(self.values['source']), source.live):
            self._log_waiting()
            while not source.stopped and not self._subscribers_ready():
                source.wait(0.02)
            self.status_message = f'reading {source.name}'
        if self.values['rate'] == 0:
            self._wait_for_subscriber()
        self._wait_for_valid_time()
        try:
            for frame in source:
                if wall0 is None:
                    wall0, stamp0 = time.monotonic(), frame.stamp
                    clock0_ns = self.get_clock().now().nanoseconds
                self._pace(source, frame, wall0, stamp0)
                if source.live:
                    stamp = _stamp_from_ns(int(round(frame.stamp * 1e9)))
                else:
                    stamp = _stamp_from_ns(clock0_ns + int(round((frame.stamp - stamp0) * 1e9)))
                self._publish(frame.image, stamp)
                if self.values['rate'] == 0:
                    self.image_pub.wait_for_all_acked(
                        Duration(seconds=self.values['read_timeout_s']))
            self.status_message = f'finished {source.name}: {self.published} frames'
            self.get_logger().info(self.status_message)
        except SourceError as err:
            self.status_message = str(err)
            self.failure = str(err)
            self.get_logger().error(str(err))
        except _rclpy.RCLError:
            # Ctrl-C / SIGTERM shut the context down under this thread mid-publish: stop
            # quietly; with the context still valid it is a real failure.
            if self.context.ok():
                raise
        finally:
            self.finished.set()

    def _wait_for_valid_time(self) -> None:
        """Block while the node clock reads 0 (use_sim_time before the first /clock)."""
        if self.get_clock().now().nanoseconds > 0:
            return
        self.status_message = 'waiting for /clock (use_sim_time)'
        self.get_logger().info('use_sim_time: waiting for a valid time on /clock')
        while self.get_clock().now().nanoseconds == 0 and not self.source.stopped:
            self.source.wait(0.02)

    def _wait_for_subscriber(self) -> None:
        """Block until image_raw has a subscriber (rate 0) or the source stops."""
        self.get_logger().info('rate 0: waiting for a subscriber of image_raw')
        while self.image_pub.get_subscription_count() == 0 and not self.source.stopped:
            time.sleep(0.02)

    def _pace(self, source: FrameSource, frame: Frame, wall0: float, stamp0: float) -> None:
        """
        Sleep until a file frame is due: ``wall0 + (stamp - stamp0) / rate``.

        Parameters
        ----------
        source : FrameSource
            Live sources are not paced.
        frame : Frame
            The frame to publish.
        wall0, stamp0 : float
            Monotonic time and stamp of the first frame.

        """
        rate = self.values['rate']
        if source.live or rate == 0:
            return
        delay = wall0 + (frame.stamp - stamp0) / rate - time.monotonic()
        if delay > 0:
            source.wait(delay)

    def _check_done(self) -> None:
        """Complete :attr:`done` once the source ended and the node should exit (or failed)."""
        if not self.finished.is_set() or self.done.done():
            return
        if self.failure:
            # The last word on /diagnostics is the error, then the node ends.
            self.publish_diagnostics()
            self.done.set_result(False)
        elif self.values['exit_when_done']:
            self.done.set_result(True)

    def publish_diagnostics(self) -> None:
        """Publish OK / WARN (drops, stalls) / ERROR (stream down) on /diagnostics."""
        source = self.source
        dropped = self.dropped + (source.dropped if source else 0)
        values = {'source': self.values['source'], 'frames_published': self.published,
                  'dropped': dropped,
                  'reconnects': source.reconnects if source else 0,
                  'resolution_changes': source.resolution_changes if source else 0}
        level, message = DiagnosticStatus.OK, self.status_message
        if source is not None and source.live and not source.connected:
            level, message = DiagnosticStatus.ERROR, f'stream down: {source.last_error}'
        elif self.failure:
            level, message = DiagnosticStatus.ERROR, self.failure
        elif dropped > self._dropped_reported:
            level, message = DiagnosticStatus.WARN, f'{dropped} frame(s) dropped'
        elif not self.finished.is_set() and self.published and \
                time.monotonic() - self._last_publish > 2.0:
            level, message = DiagnosticStatus.WARN, 'no frame for over 2 s'
        self._dropped_reported = dropped
        status = DiagnosticStatus(
            level=level, name=self.get_fully_qualified_name(), message=message,
            hardware_id=str(self.values['source']),
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    def destroy_node(self) -> None:
        """Stop the source and its thread, then destroy the node."""
        if self.source is not None:
            self.source.stop()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        super().destroy_node()


def _stamp_from_ns(nanoseconds: int) -> Any:
    """
    Build a ``builtin_interfaces/Time`` from nanoseconds.

    Parameters
    ----------
    nanoseconds : int
        Non-negative time.

    Returns
    -------
    builtin_interfaces.msg.Time
        The stamp.

    """
    nanoseconds = max(0, nanoseconds)
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def main(args: list[str] | None = None) -> int:
    """
    Run intake_node the Jazzy demo way; ``--help`` lists the parameters.

    Parameters
    ----------
    args : list of str, optional
        Command line including the program name (default ``sys.argv``).

    Returns
    -------
    int
        0 on a normal end or Ctrl-C, 1 on a bad parameter, source or file, or
        when a file or folder source failed while being read (its decoder
        crashed: the message names the source and the frame).

    """
    argv = list(sys.argv if args is None else args)
    user_args = non_ros_args('intake_node', argv)
    if user_args is None:
        return 1
    if user_args:
        if user_args[0] in ('-h', '--help'):
            print(f'usage: intake_node [-h] [--ros-args -p name:=value ...]\n\n{DESCRIPTION}\n\n'
                  f'{format_parameters(ALL_SPECS)}')
            return 0
        print(f'intake_node: unexpected arguments {user_args} (parameters go after '
              f'--ros-args -p name:=value; see --help)', file=sys.stderr)
        return 2
    setup_frame_process()
    rclpy.init(args=argv)
    node = None
    failure = ''
    try:
        node = IntakeNode()
        rclpy.spin_until_future_complete(node, node.done)
        failure = node.failure
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as err:
        print(f'intake_node: {err}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if failure:
        print(f'intake_node: {failure}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
