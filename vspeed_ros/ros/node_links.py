"""
What passes between the nodes: in-process fan-out, start order, input images, stamps.

:class:`Fanout` hands decoded data to in-process listeners and serialises
only for subscribers; :func:`subscribe_after_output` holds a node's input
until its output is matched; :func:`decode_image` turns an input image into
an array or a counted drop; :func:`stamp_key` makes a stamp a dictionary key.
"""

from typing import Any, Callable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from vspeed_ros.ros.codec import image_to_numpy, ImageDecodeError
from vspeed_ros.ros.node_diagnostics import DropCounter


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


def decode_image(msg: Any, drops: DropCounter, *, max_pixels: int,
                 encodings: tuple[str, ...] | None = None, cause: str = 'decode',
                 copy: bool = True) -> Any:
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
    copy : bool, optional
        False: the array may share the message's memory (see
        :func:`~vspeed_ros.ros.codec.image_to_numpy`).

    Returns
    -------
    numpy.ndarray or None
        The image, or None when it was dropped.

    """
    try:
        return image_to_numpy(msg, max_pixels=max_pixels, encodings=encodings, copy=copy)
    except ImageDecodeError as err:
        drops.drop(cause, str(err))
        return None
