"""
Diagnostics of a node: frame rate, latency and dropped frames on ``/diagnostics``.

A ``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics`` with the frame
rate, the latency from the image stamp, and dropped or invalid frames
counted per cause (each cause logged once, then at most every 10 s).
"""

from collections import deque
import time
from typing import Any, Callable, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node


# A cause of dropped frames is logged the first time, then at most this often.
_DROP_LOG_PERIOD_S = 10.0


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
