"""
Dense optical flow behind one interface: Horn-Schunck, Lucas-Kanade, OpenCV.

Usage::

    est = make_flow_estimator('hs_pyramid', alpha=0.02)
    flow = est.compute(prev, next)      # (H, W, 2) float32, px/frame
    mag2 = magnitude_squared(flow)      # |V|^2, the seed's output

May import: formats, intake.
"""

from vspeed_ros.core.flow.base import FlowEstimator
from vspeed_ros.core.flow.estimator import FLOW_METHODS, make_flow_estimator
from vspeed_ros.core.flow.fields import (fill_invalid, flow_to_bgr, flow_to_complex,
                                         magnitude_squared, valid_mask)
from vspeed_ros.core.flow.validation import to_intensity

__all__ = ['FLOW_METHODS', 'FlowEstimator', 'fill_invalid', 'flow_to_bgr', 'flow_to_complex',
           'magnitude_squared', 'make_flow_estimator', 'to_intensity', 'valid_mask']
