"""
blob_node: flow (+ image_raw) -> motion_mask (mono8) and blobs (PointCloud2 table).

Each ``flow`` image (32FC2, px/frame) is segmented by the core
(:class:`vspeed_ros.core.pipeline.frame_pipeline.BlobStep`: the seed's threshold of
``|V|^2`` by default, or the motion evidence of flow and image; median
filter, morphology) into a motion mask, 255 where moving, and its
blobs into a table of :data:`vspeed_ros.core.formats.tables.BLOB_DTYPE`, one
PointCloud2 point per blob (fields u, v, x0, y0, w, h, area, flow_u,
flow_v, clipped). Both keep the flow's header. The ``segmentation.*`` and
``blobs.*`` parameters (threshold, filters, areas, region of interest) can
be changed at run time. In evidence mode (``image_raw`` is subscribed in
either mode, its frames decoded only in this one) the frame of the flow's
stamp (kept for ``image_buffer`` frames) gives the evidence its camera
motion and background model; a flow whose frame has not arrived is
segmented from the flow alone and counted (``flows_without_image``).
"""

from collections import OrderedDict
import sys
from typing import Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Image, PointCloud2

from vspeed_ros.core.pipeline.frame_pipeline import BlobStep
from vspeed_ros.core.pipeline.params import ParamSpec
from vspeed_ros.ros.codec import CAMERA_ENCODINGS, numpy_to_image, table_to_cloud, to_uint8
from vspeed_ros.ros.node_diagnostics import Diagnostics
from vspeed_ros.ros.node_links import decode_image, Fanout, stamp_key, subscribe_after_output
from vspeed_ros.ros.node_main import node_main
from vspeed_ros.ros.node_params import CoreParameters, declare_specs
from vspeed_ros.ros.node_qos import qos_from_values, subscribe_input, table_qos
from vspeed_ros.ros.node_specs import CHAIN_SPECS, core_specs, DIAGNOSTICS_SPECS, INPUT_SPECS, \
    QOS_SPECS

BLOB_NODE_SPECS = (
    ParamSpec('image_buffer', 30,
              'image_raw frames kept at least to pair each flow with its frame by stamp '
              '(motion evidence); raised to 2 * qos.depth + 2, the most frames a flow can '
              'lag its image behind the two queues before it.', min=1, max=1000,
              read_only=True),
)
LOCAL_SPECS = BLOB_NODE_SPECS + INPUT_SPECS + QOS_SPECS + DIAGNOSTICS_SPECS + CHAIN_SPECS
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
        self._images: OrderedDict[int, np.ndarray] = OrderedDict()
        #: Flows segmented without their image_raw frame (not yet or never received).
        self.flows_without_image = 0
        self._subscribe = subscribe
        self._qos = qos = qos_from_values(local)
        self._image_sub = None
        self.diagnostics = Diagnostics(self, local['diagnostics.period_s'], self._extra)
        self.parameters = CoreParameters(self, CORE_SPECS, self._configure)
        self.mask_out = Fanout(self.create_publisher(Image, 'motion_mask', qos))
        # Tables are small: reliable, so best-effort and reliable subscribers both match.
        self.blobs_out = Fanout(self.create_publisher(
            PointCloud2, 'blobs', table_qos(local),
            event_callbacks=self.diagnostics.matched_events('blobs')))
        if subscribe:
            subscribe_after_output(
                self, self.blobs_out.publisher, local['wait_for_subscribers.output'],
                lambda: subscribe_input(self, Image, 'flow', self.on_flow, qos,
                                        self.diagnostics.drops))

    @property
    def image_capacity(self) -> int:
        """
        Return how many image_raw frames are kept for their flows.

        A flow reaches this node after its frame: behind flow_node's image_raw
        queue and this node's flow queue, ``qos.depth`` each, and one message
        in each callback. So a flow lags its image by at most
        ``2 * qos.depth + 2`` frames (a file replayed with reliable QoS on a
        loaded machine reaches that), and a smaller buffer would drop the image
        a flow still needs. Memory follows the lag: each image leaves with its
        flow.

        Returns
        -------
        int
            ``max(image_buffer, 2 * qos.depth + 2)``.

        """
        return max(int(self.local['image_buffer']), 2 * int(self.local['qos.depth']) + 2)

    @property
    def wants_images(self) -> bool:
        """
        Tell whether the segmentation uses the frames (evidence mode).

        Returns
        -------
        bool
            True when ``segmentation.mode`` is ``evidence``.

        """
        return self.step is not None and self.step.evidence is not None

    def _extra(self) -> dict[str, Any]:
        """Return blob_node's own diagnostics values (the camera motion among them)."""
        evidence = None if self.step is None else self.step.evidence
        values: dict[str, Any] = {'flows_without_image': self.flows_without_image}
        if evidence is not None:
            values.update({'camera_shake_u_px': round(evidence.shake[0], 4),
                           'camera_shake_v_px': round(evidence.shake[1], 4),
                           'camera_motion_resets': evidence.resets})
        return values

    def on_image(self, msg: Image) -> None:
        """
        Decode an ``image_raw`` frame and keep it for the flow of its stamp.

        Parameters
        ----------
        msg : sensor_msgs.msg.Image
            The frame.

        """
        if not self.wants_images:
            return
        image = decode_image(msg, self.diagnostics.drops, cause='image',
                             max_pixels=self.local['max_pixels'], encodings=CAMERA_ENCODINGS)
        if image is not None:
            self.remember_image(to_uint8(image, msg.encoding), msg.header)

    def remember_image(self, image: np.ndarray, header: Any) -> None:
        """
        Keep a frame for the flow of the same stamp.

        Parameters
        ----------
        image : numpy.ndarray
            Mono or BGR uint8 frame.
        header : std_msgs.msg.Header
            Its header.

        """
        self._images[stamp_key(header.stamp)] = image
        while len(self._images) > self.image_capacity:
            self._images.popitem(last=False)

    def _configure(self, values: dict[str, Any]) -> None:
        """
        Build the blob step for a validated parameter set (start or update).

        Parameters
        ----------
        values : dict
            Every core parameter.

        """
        self.step = BlobStep(values)
        # image_raw is always subscribed, so the graph's image_raw subscribers are
        # the same three whatever the mode (intake_node waits for them,
        # vspeed.launch.py); in seed mode its frames are not decoded or kept.
        if not self.wants_images:
            self._images.clear()
        if self._subscribe and self._image_sub is None:
            self._image_sub = subscribe_input(self, Image, 'image_raw', self.on_image, self._qos,
                                              self.diagnostics.drops)

    def on_flow(self, msg: Image) -> None:
        """
        Decode a ``flow`` message and process it.

        Parameters
        ----------
        msg : sensor_msgs.msg.Image
            32FC2 flow in px/frame.

        """
        # A view of the message's data, not a copy: the message is not used after this.
        flow = decode_image(msg, self.diagnostics.drops, max_pixels=self.local['max_pixels'],
                            encodings=('32FC2',), copy=False)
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
        image = self._images.pop(stamp_key(header.stamp), None)
        if image is None:
            self.flows_without_image += 1
        try:
            mask, blobs = self.step.process(flow, image=image)
        except ValueError as err:
            self.diagnostics.drops.drop('flow', str(err))
            return
        self.mask_out.publish(lambda: numpy_to_image(mask, 'mono8', header), mask, header)
        self.blobs_out.publish(lambda: table_to_cloud(blobs, header), blobs, header, index)
        self.diagnostics.frame_done(header.stamp)


#: The program: run blob_node until Ctrl-C (exit status 0, or 1 for a bad parameter or file).
main = node_main(BlobNode, 'blob_node', DESCRIPTION, ALL_SPECS)


if __name__ == '__main__':
    sys.exit(main())
