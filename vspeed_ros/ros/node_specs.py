"""
The plumbing parameters of the vspeed_ros nodes, and the core ones a node uses.

Specs (:class:`~vspeed_ros.core.pipeline.params.ParamSpec`) of what every node sets
at start, all read-only: the QoS of camera-rate topics, the diagnostics
period, the input checks of image subscriptions and the start order in a
graph; :func:`core_specs` picks the core schema's groups a node runs.
QoS: ``qos_profile_sensor_data`` (best effort, depth 5) by default for
camera-rate topics; ``qos.reliability: reliable`` with ``qos.depth`` for
offline replay, where no frame may be lost.
"""

from typing import Iterable

from vspeed_ros.core.pipeline.params import PARAMS, ParamSpec
from vspeed_ros.ros.codec import DEFAULT_MAX_PIXELS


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


def core_specs(groups: Iterable[str]) -> tuple[ParamSpec, ...]:
    """
    Return the core parameter specs of some groups.

    Parameters
    ----------
    groups : iterable of str
        Group names of :data:`vspeed_ros.core.pipeline.params.GROUPS` (``'flow'``).

    Returns
    -------
    tuple of ParamSpec
        The specs of :data:`~vspeed_ros.core.pipeline.params.PARAMS` in those groups,
        in schema order.

    """
    wanted = set(groups)
    return tuple(spec for spec in PARAMS if spec.group in wanted)
