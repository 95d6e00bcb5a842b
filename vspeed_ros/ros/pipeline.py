"""
pipeline: intake, flow, blob and speed nodes in one process, on one executor.

The four nodes are the same classes as the separate executables, with the
same names, topics and parameters, but the frames travel between them by
direct calls instead of DDS: intake_node's ``image_raw`` publisher is
wrapped by :class:`InProcessImages`, which hands each message to the
executor thread (a guard condition) where it is decoded once and passed as
numpy arrays through flow -> blobs -> tracking. Every topic is still
published for outside subscribers (RViz, a recorder), and only when one
listens. With ``qos.reliability: reliable`` the intake waits when the
in-process queue is full, so no frame is lost; with best effort the oldest
queued frame is dropped and counted.
"""

from collections import deque
import sys
import threading
from typing import Any

from rclpy.node import Node
from rclpy.task import Future

from vspeed_ros.core.pipeline.params import PARAMS
from vspeed_ros.ros.blob_node import BLOB_NODE_SPECS, BlobNode
from vspeed_ros.ros.codec import CAMERA_ENCODINGS, to_bgr, to_uint8
from vspeed_ros.ros.flow_node import FLOW_NODE_SPECS, FlowNode
from vspeed_ros.ros.intake_node import INTAKE_SPECS, IntakeNode
from vspeed_ros.ros.node_links import decode_image
from vspeed_ros.ros.node_main import run_nodes
from vspeed_ros.ros.node_specs import DIAGNOSTICS_SPECS, QOS_SPECS
from vspeed_ros.ros.speed_node import SPEED_NODE_SPECS, SpeedNode

ALL_SPECS = PARAMS + INTAKE_SPECS + FLOW_NODE_SPECS + BLOB_NODE_SPECS + SPEED_NODE_SPECS + \
    QOS_SPECS + \
    DIAGNOSTICS_SPECS
DESCRIPTION = ('intake_node, flow_node, blob_node and speed_node in one process on one '
               'executor, frames passed by direct calls (no DDS copies); same topics and '
               'parameters as the separate nodes (each node reads its own section).')


class InProcessImages:
    """
    Stand-in for intake_node's ``image_raw`` publisher that also feeds the pipeline.

    ``publish`` (called from the intake's reader thread) publishes to DDS
    subscribers, if any, then queues the message for the executor thread and
    triggers a guard condition there; :meth:`drain` processes the queue.
    Every other attribute is the real publisher's.

    Parameters
    ----------
    publisher : rclpy.publisher.Publisher
        The real ``image_raw`` publisher.
    host : rclpy.node.Node
        Node whose executor runs the processing (owns the guard condition).
    deliver : callable
        ``deliver(msg, index)``, called on the executor thread per frame.
    depth : int
        Largest number of queued frames.
    block : bool
        Wait while the queue is full (reliable) instead of dropping the oldest.
    on_drop : callable
        ``on_drop(reason)`` for each frame dropped from a full queue.

    """

    def __init__(self, publisher: Any, host: Node, deliver: Any, depth: int, block: bool,
                 on_drop: Any) -> None:
        self._publisher = publisher
        self._deliver = deliver
        self._depth = max(1, int(depth))
        self._block = block
        self._on_drop = on_drop
        self._queue: deque = deque()
        self._lock = threading.Condition()
        self._count = 0
        self._busy = False
        self._stopped = False
        self._executor_thread = threading.get_ident()
        self._guard = host.create_guard_condition(self.drain)

    def __getattr__(self, name: str) -> Any:
        """Return the real publisher's attribute."""
        return getattr(self._publisher, name)

    def get_subscription_count(self) -> int:
        """
        Return the DDS subscribers plus the in-process flow node.

        Returns
        -------
        int
            At least 1.

        """
        return self._publisher.get_subscription_count() + 1

    def publish(self, msg: Any) -> None:
        """
        Publish ``msg`` to DDS subscribers and hand it to the pipeline.

        Parameters
        ----------
        msg : sensor_msgs.msg.Image
            The frame.

        """
        if self._publisher.get_subscription_count() > 0:
            self._publisher.publish(msg)
        with self._lock:
            index, self._count = self._count, self._count + 1
            if threading.get_ident() == self._executor_thread:
                # Published from a callback (topic: source): process right away.
                self._queue.append((msg, index))
            else:
                while self._block and len(self._queue) >= self._depth and not self._stopped:
                    self._lock.wait(0.1)
                if len(self._queue) >= self._depth:
                    self._queue.popleft()
                    self._on_drop(f'in-process queue of {self._depth} frames full')
                self._queue.append((msg, index))
        self._guard.trigger()

    def drain(self) -> None:
        """Process every queued frame (executor thread)."""
        while True:
            with self._lock:
                if not self._queue:
                    self._busy = False
                    self._lock.notify_all()
                    return
                msg, index = self._queue.popleft()
                self._busy = True
                self._lock.notify_all()
            self._deliver(msg, index)

    def idle(self) -> bool:
        """
        Tell whether every queued frame has been processed.

        Returns
        -------
        bool
            True when the queue is empty and nothing is being processed.

        """
        with self._lock:
            return not self._queue and not self._busy

    def wait_for_all_acked(self, timeout: Any) -> bool:
        """
        Wait until the pipeline has processed every frame, then for DDS acks.

        Parameters
        ----------
        timeout : rclpy.duration.Duration
            Upper bound of each wait.

        Returns
        -------
        bool
            Whether everything was taken in time.

        """
        seconds = timeout.nanoseconds * 1e-9
        with self._lock:
            done = self._lock.wait_for(lambda: not self._queue and not self._busy or
                                       self._stopped, seconds)
        if self._publisher.get_subscription_count() > 0:
            done = self._publisher.wait_for_all_acked(timeout) and done
        return done

    def stop(self) -> None:
        """Release a producer waiting on a full queue (shutdown)."""
        with self._lock:
            self._stopped = True
            self._lock.notify_all()


class _PipelineIntake(IntakeNode):
    """intake_node whose ``image_raw`` publisher feeds the pipeline directly."""

    def __init__(self, wrap: Any, **kwargs: Any) -> None:
        self._wrap = wrap
        super().__init__(**kwargs)

    def create_publisher(self, msg_type: Any, topic: str, *args: Any, **kwargs: Any) -> Any:
        """Create a publisher; ``image_raw``'s comes wrapped by :class:`InProcessImages`."""
        publisher = super().create_publisher(msg_type, topic, *args, **kwargs)
        return self._wrap(publisher) if topic == 'image_raw' else publisher

    def destroy_node(self) -> None:
        """Release the reader thread if it waits on the queue, then stop."""
        self.image_pub.stop()
        super().destroy_node()


class Pipeline:
    """
    The four nodes wired together in one process.

    Parameters
    ----------
    **kwargs
        Passed to every node (``context``, ``parameter_overrides``...).

    Attributes
    ----------
    intake, flow, blobs, speed : rclpy.node.Node
        The nodes.
    images : InProcessImages
        The in-process link from the intake.

    """

    def __init__(self, **kwargs: Any) -> None:
        self.intake = None
        self.flow = FlowNode(subscribe=False, **kwargs)
        self.blobs = BlobNode(subscribe=False, **kwargs)
        self.speed = SpeedNode(subscribe=False, **kwargs)
        self.flow.flow_out.listeners.append(self.blobs.process_flow)
        self.blobs.blobs_out.listeners.append(self.speed.process_blobs)
        local = self.flow.local

        def wrap(publisher: Any) -> InProcessImages:
            self.images = InProcessImages(
                publisher, self.flow, self._deliver, local['qos.depth'],
                local['qos.reliability'] == 'reliable',
                lambda reason: self.flow.diagnostics.drops.drop('queue', reason))
            return self.images

        self.intake = _PipelineIntake(wrap, **kwargs)
        self.done = Future()
        self.flow.create_timer(0.05, self._check_done)

    @property
    def nodes(self) -> list[Node]:
        """
        Return the nodes, intake first.

        Returns
        -------
        list of rclpy.node.Node
            Intake, flow, blob and speed nodes.

        """
        return [self.intake, self.flow, self.blobs, self.speed]

    def _deliver(self, msg: Any, index: int) -> None:
        """
        Decode a frame once and run it through flow, blobs and tracking.

        Parameters
        ----------
        msg : sensor_msgs.msg.Image
            The intake's frame.
        index : int
            Its index in the input.

        """
        image = decode_image(msg, self.flow.diagnostics.drops,
                             max_pixels=self.flow.local['max_pixels'], encodings=CAMERA_ENCODINGS)
        if image is None:
            return
        overlay_image = None
        if self.speed.overlay_out.wanted():
            overlay_image = to_bgr(image, msg.encoding)
        self.speed.remember_image(overlay_image, msg.header, index)
        if self.blobs.wants_images:
            self.blobs.remember_image(to_uint8(image, msg.encoding), msg.header)
        self.flow.process_image(image, msg.header, index)

    def _check_done(self) -> None:
        """Complete :attr:`done` when the intake is done and every frame is processed."""
        if self.intake.done.done() and self.images.idle() and not self.done.done():
            self.done.set_result(True)


def main(args: list[str] | None = None) -> int:
    """
    Run the pipeline until Ctrl-C (or the end of the source with ``exit_when_done``).

    Parameters
    ----------
    args : list of str, optional
        Command line (default ``sys.argv``).

    Returns
    -------
    int
        Exit status: 0, or 1 for a bad parameter, source or file.

    """
    pipelines: list[Pipeline] = []

    def make_nodes() -> list[Node]:
        pipelines.append(Pipeline())
        return pipelines[0].nodes

    return run_nodes(make_nodes, args, 'pipeline', DESCRIPTION, ALL_SPECS,
                     until=lambda: pipelines[0].done)


if __name__ == '__main__':
    sys.exit(main())
