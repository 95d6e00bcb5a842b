"""
blob_node: flow -> motion_mask (mono8) and blobs (sensor_msgs/PointCloud2 table).

Each ``flow`` image (32FC2, px/frame) is segmented by the core
(:class:`vspeed_ros.core.frame_pipeline.BlobStep`: threshold of ``|V|^2``,
median filter, morphology) into a motion mask, 255 where moving, and its
blobs into a table of :data:`vspeed_ros.core.tables.BLOB_DTYPE`, one
PointCloud2 point per blob (fields u, v, x0, y0, w, h, area, flow_u,
flow_v, clipped). Both keep the flow's header. The ``segmentation.*`` and
``blobs.*`` parameters (threshold, filters, areas, region of interest) can
be changed at run time.
"""

import sys
from typing import Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Image, PointCloud2

from vspeed_ros.core.frame_pipeline import BlobStep
from vspeed_ros.ros.codec import numpy_to_image, table_to_cloud
from vspeed_ros.ros.node_common import core_specs, CoreParameters, declare_specs, \
    decode_image, Diagnostics, DIAGNOSTICS_SPECS, Fanout, INPUT_SPECS, qos_from_values, \
    QOS_SPECS, run_nodes, subscription_events, table_qos

LOCAL_SPECS = INPUT_SPECS + QOS_SPECS + DIAGNOSTICS_SPECS
CORE_SPECS = core_specs(('segmentation', 'blobs'))
ALL_SPECS = CORE_SPECS + LOCAL_SPECS
DESCRIPTION = ('Motion segmentation and blob analysis of each flow image: publishes '
               'motion_mask (mono8) and blobs (PointCloud2, one point per blob).')


class BlobNode(Node):
    """
    Motion mask and blob table of each ``flow`` image.

    Parameters
    ----------
    node_name : str
        Name of the node.
    subscribe : bool
        Subscribe to ``flow``; the ``pipeline`` passes False and calls
        :meth:`process_flow` directly.
    **kwargs
        Passed to :class:`rclpy.node.Node`.

    Raises
    ------
    ValueError
        When a parameter is invalid (the message names it).

    """

    def __init__(self, node_name: str = 'blob_node', *, subscribe: bool = True,
                 **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        local = declare_specs(self, LOCAL_SPECS)
        self.local = local
        self.step: BlobStep | None = None
        self.parameters = CoreParameters(self, CORE_SPECS, self._configure)
        qos = qos_from_values(local)
        self.diagnostics = Diagnostics(self, local['diagnostics.period_s'])
        self.mask_out = Fanout(self.create_publisher(Image, 'motion_mask', qos))
        # Tables are small: reliable, so best-effort and reliable subscribers both match.
        self.blobs_out = Fanout(self.create_publisher(
            PointCloud2, 'blobs', table_qos(local)))
        if subscribe:
            self.create_subscription(Image, 'flow', self.on_flow, qos,
                                     event_callbacks=subscription_events(
                                         self, 'flow', self.diagnostics.drops))

    def _configure(self, values: dict[str, Any]) -> None:
        """
        Build the blob step for a validated parameter set (start or update).

        Parameters
        ----------
        values : dict
            Every core parameter.

        """
        self.step = BlobStep(values)

    def on_flow(self, msg: Image) -> None:
        """
        Decode a ``flow`` message and process it.

        Parameters
        ----------
        msg : sensor_msgs.msg.Image
            32FC2 flow in px/frame.

        """
        flow = decode_image(msg, self.diagnostics.drops, max_pixels=self.local['max_pixels'],
                            encodings=('32FC2',))
        if flow is not None:
            self.process_flow(flow, msg.header)

    def process_flow(self, flow: np.ndarray, header: Any, index: int | None = None) -> None:
        """
        Segment one flow field and publish its mask and blobs.

        Parameters
        ----------
        flow : numpy.ndarray
            ``(H, W, 2)`` float32 flow in px/frame.
        header : std_msgs.msg.Header
            Header of the frame, copied to both outputs.
        index : int, optional
            Frame index, passed on to in-process listeners.

        """
        try:
            mask, blobs = self.step.process(flow)
        except ValueError as err:
            self.diagnostics.drops.drop('flow', str(err))
            return
        self.mask_out.publish(lambda: numpy_to_image(mask, 'mono8', header), mask, header)
        self.blobs_out.publish(lambda: table_to_cloud(blobs, header), blobs, header, index)
        self.diagnostics.frame_done(header.stamp)


def main(args: list[str] | None = None) -> int:
    """
    Run blob_node until Ctrl-C.

    Parameters
    ----------
    args : list of str, optional
        Command line (default ``sys.argv``).

    Returns
    -------
    int
        Exit status: 0, or 1 for a bad parameter.

    """
    return run_nodes(lambda: [BlobNode()], args, 'blob_node', DESCRIPTION, ALL_SPECS)


if __name__ == '__main__':
    sys.exit(main())
