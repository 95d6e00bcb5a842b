"""
What every vspeed_ros node shares, by one name: parameters, QoS, links, diagnostics, ``main()``.

The parts live in modules named by what they do; this module gathers their
public names for the nodes and tests that import them from here.

* :mod:`~vspeed_ros.ros.node_specs`: the plumbing parameter specs (QoS,
  diagnostics, input checks, start order) and :func:`core_specs`.
* :mod:`~vspeed_ros.ros.node_params`: ROS parameters from specs (descriptors,
  declaration, atomic validated updates, the ``--help`` table).
* :mod:`~vspeed_ros.ros.node_qos`: QoS profiles of the topics and the
  subscription events that explain a mismatch.
* :mod:`~vspeed_ros.ros.node_links`: in-process fan-out, start order, input
  images, stamps as keys.
* :mod:`~vspeed_ros.ros.node_diagnostics`: frame rate, latency and drops on
  ``/diagnostics``.
* :mod:`~vspeed_ros.ros.node_main`: :func:`run_nodes`, the ``main()`` of
  every node, and the argument and shutdown helpers of the ROS programs.
"""

# The clock DropCounter reads (tests replace time.monotonic through this name).
import time  # noqa: F401

from vspeed_ros.ros.node_diagnostics import Diagnostics, DropCounter
from vspeed_ros.ros.node_links import decode_image, Fanout, stamp_key, subscribe_after_output
from vspeed_ros.ros.node_main import interrupted, non_ros_args, ros_args_error, run_nodes, \
    shutdown_executor
from vspeed_ros.ros.node_params import CoreParameters, current_value, declare_specs, \
    format_parameters, parameter_descriptor
from vspeed_ros.ros.node_qos import qos_from_values, reliable_qos, subscription_events, \
    table_qos
from vspeed_ros.ros.node_specs import CHAIN_SPECS, core_specs, DIAGNOSTICS_SPECS, INPUT_SPECS, \
    QOS_SPECS

__all__ = [
    'CHAIN_SPECS', 'CoreParameters', 'core_specs', 'current_value', 'declare_specs',
    'decode_image', 'Diagnostics', 'DIAGNOSTICS_SPECS', 'DropCounter', 'Fanout',
    'format_parameters', 'INPUT_SPECS', 'interrupted', 'non_ros_args', 'parameter_descriptor',
    'QOS_SPECS', 'qos_from_values', 'reliable_qos', 'ros_args_error', 'run_nodes',
    'shutdown_executor', 'stamp_key', 'subscribe_after_output', 'subscription_events',
    'table_qos',
]
