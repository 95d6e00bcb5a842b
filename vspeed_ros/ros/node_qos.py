"""
QoS profiles of the topics between the nodes, and the subscription events that explain a mismatch.

``qos_profile_sensor_data`` (best effort) by default for camera-rate
topics, reliable keep-last for offline replay and for the small tables and
markers; a QoS mismatch is logged with its fix, lost messages are counted.
"""

from typing import Any, Callable, Mapping

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile, \
    ReliabilityPolicy

from vspeed_ros.ros.node_diagnostics import DropCounter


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


def subscription_events(node: Node, topic: str, drops: DropCounter,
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


def subscribe_input(node: Node, msg_type: Any, topic: str, callback: Callable[[Any], None],
                    qos: QoSProfile, drops: DropCounter) -> Any:
    """
    Subscribe a node to an input whose QoS mismatches are explained and losses counted.

    Parameters
    ----------
    node : rclpy.node.Node
        The subscribing node.
    msg_type : type
        The message type.
    topic : str
        The topic.
    callback : callable
        Called with each message.
    qos : rclpy.qos.QoSProfile
        The subscription's profile.
    drops : DropCounter
        Where lost messages are counted (see :func:`subscription_events`).

    Returns
    -------
    rclpy.subscription.Subscription
        The subscription.

    """
    return node.create_subscription(msg_type, topic, callback, qos,
                                    event_callbacks=subscription_events(node, topic, drops))
