"""
flow_node: image_raw -> flow (32FC2, px/frame), flow_magnitude (32FC1, |V|^2), flow_viz (bgr8).

The flow of a frame is the optical flow from the previous frame to it
(:class:`vspeed_ros.core.pipeline.frame_pipeline.FlowStep`), in pixels per frame;
the first frame (and the first after a size change or a parameter update)
has none and publishes nothing. ``flow_magnitude`` is ``|V|^2 = u^2 + v^2``,
the quantity the segmentation thresholds; ``flow_viz`` is the usual HSV
rendering (hue = direction, value = speed) and is only computed while
someone subscribes. Every output carries the header of its image. The
``flow.*`` parameters (method and options) can be changed at run time.
"""

import sys
from typing import Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Image

from vspeed_ros.core.flow import flow_to_bgr, magnitude_squared
from vspeed_ros.core.pipeline.frame_pipeline import FlowStep
from vspeed_ros.core.pipeline.params import ParamSpec
from vspeed_ros.ros.codec import CAMERA_ENCODINGS, numpy_to_image
from vspeed_ros.ros.node_diagnostics import Diagnostics
from vspeed_ros.ros.node_links import decode_image, Fanout, subscribe_after_output
from vspeed_ros.ros.node_main import node_main
from vspeed_ros.ros.node_params import CoreParameters, declare_specs
from vspeed_ros.ros.node_qos import qos_from_values, subscribe_input
from vspeed_ros.ros.node_specs import CHAIN_SPECS, core_specs, DIAGNOSTICS_SPECS, INPUT_SPECS, \
    QOS_SPECS

#: flow_node's own parameters.
FLOW_NODE_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('flow_viz.max_px', 4.0,
              'Flow magnitude (px/frame) drawn at full brightness in flow_viz.',
              min=1e-3, max=1e4, read_only=True),
)
LOCAL_SPECS = FLOW_NODE_SPECS + INPUT_SPECS + QOS_SPECS + DIAGNOSTICS_SPECS + CHAIN_SPECS
CORE_SPECS = core_specs(('flow',))
ALL_SPECS = CORE_SPECS + LOCAL_SPECS
DESCRIPTION = ('Optical flow of each image_raw frame against the previous one: publishes flow '
               '(32FC2, px/frame), flow_magnitude (32FC1, |V|^2) and flow_viz (bgr8, only '
               'while subscribed).')


class FlowNode(Node):
    """
    Optical flow between consecutive frames of ``image_raw``.

    Parameters
    ----------
    node_name : str
        Name of the node.
    subscribe : bool
        Subscribe to ``image_raw``; the ``pipeline`` passes False and calls
        :meth:`process_image` directly.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``,
        ``parameter_overrides``, ...).

    Raises
    ------
    ValueError
        When a parameter is invalid (the message names it).

    """

    def __init__(self, node_name: str = 'flow_node', *, subscribe: bool = True,
                 **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        local = declare_specs(self, LOCAL_SPECS)
        self.local = local
        self._viz_max = float(local['flow_viz.max_px'])
        self.step: FlowStep | None = None
        self.parameters = CoreParameters(self, CORE_SPECS, self._configure)
        qos = qos_from_values(local)
        self.diagnostics = Diagnostics(self, local['diagnostics.period_s'])
        self.flow_out = Fanout(self.create_publisher(
            Image, 'flow', qos, event_callbacks=self.diagnostics.matched_events('flow')))
        self.magnitude_out = Fanout(self.create_publisher(Image, 'flow_magnitude', qos))
        self.viz_out = Fanout(self.create_publisher(Image, 'flow_viz', qos))
        if subscribe:
            subscribe_after_output(
                self, self.flow_out.publisher, local['wait_for_subscribers.output'],
                lambda: subscribe_input(self, Image, 'image_raw', self.on_image, qos,
                                        self.diagnostics.drops))

    def _configure(self, values: dict[str, Any]) -> None:
        """
        Build the flow step for a validated parameter set (start or update).

        Parameters
        ----------
        values : dict
            Every core parameter.

        """
        self.step = FlowStep(values)

    def on_image(self, msg: Image) -> None:
        """
        Decode an ``image_raw`` message and process it.

        Parameters
        ----------
        msg : sensor_msgs.msg.Image
            The frame.

        """
        # Only camera encodings: a float image must not become the previous frame.
        image = decode_image(msg, self.diagnostics.drops, max_pixels=self.local['max_pixels'],
                             encodings=CAMERA_ENCODINGS)
        if image is not None:
            self.process_image(image, msg.header)

    def process_image(self, image: np.ndarray, header: Any, index: int | None = None) -> None:
        """
        Compute and publish the flow of one frame.

        Parameters
        ----------
        image : numpy.ndarray
            ``(H, W)`` or ``(H, W, 3)`` frame.
        header : std_msgs.msg.Header
            Its header, copied to every output.
        index : int, optional
            Its frame index, passed on to in-process listeners.

        """
        try:
            flow = self.step.process(image)
        except ValueError as err:
            self.diagnostics.drops.drop('image', str(err))
            return
        if flow is None:
            return
        self.flow_out.publish(lambda: numpy_to_image(flow, '32FC2', header), flow, header, index)
        if self.magnitude_out.wanted():
            magnitude = magnitude_squared(flow)
            self.magnitude_out.publish(lambda: numpy_to_image(magnitude, '32FC1', header),
                                       magnitude, header)
        if self.viz_out.wanted():
            viz = flow_to_bgr(flow, self._viz_max)
            self.viz_out.publish(lambda: numpy_to_image(viz, 'bgr8', header), viz, header)
        self.diagnostics.frame_done(header.stamp)


#: The program: run flow_node until Ctrl-C (exit status 0, or 1 for a bad parameter or file).
main = node_main(FlowNode, 'flow_node', DESCRIPTION, ALL_SPECS)


if __name__ == '__main__':
    sys.exit(main())
