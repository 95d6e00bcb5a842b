"""
Derived views of a flow field: |V|^2, the complex V, validity.

The seed's optical-flow block outputs either the squared magnitude of the
velocity or the complex velocity ``V = u + i v``; these functions give both
from the ``(H, W, 2)`` float32 flow every estimator returns.
"""

import cv2
import numpy as np

from vspeed_ros.core.flow.validation import validate_flow


def magnitude_squared(flow: np.ndarray) -> np.ndarray:
    """
    Return the squared flow magnitude ``|V|^2 = u^2 + v^2``.

    Parameters
    ----------
    flow : numpy.ndarray
        ``(H, W, 2)`` flow in px/frame.

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` float32 in px^2/frame^2; NaN where the flow is invalid.

    """
    flow = validate_flow(flow)
    u = flow[:, :, 0]
    v = flow[:, :, 1]
    return u * u + v * v


def flow_to_complex(flow: np.ndarray) -> np.ndarray:
    """
    Return the flow as the complex velocity ``V = u + i v``.

    Parameters
    ----------
    flow : numpy.ndarray
        ``(H, W, 2)`` flow in px/frame.

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` complex64.

    """
    flow = validate_flow(flow)
    return np.ascontiguousarray(flow).view(np.complex64)[:, :, 0]


def valid_mask(flow: np.ndarray) -> np.ndarray:
    """
    Return where the flow was measured (not NaN).

    Parameters
    ----------
    flow : numpy.ndarray
        ``(H, W, 2)`` flow.

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` bool, True where both components are finite.

    """
    flow = validate_flow(flow)
    return np.isfinite(flow).all(axis=2)


def fill_invalid(flow: np.ndarray, value: float = 0.0) -> np.ndarray:
    """
    Return a copy of the flow with invalid (NaN) pixels set to ``value``.

    Parameters
    ----------
    flow : numpy.ndarray
        ``(H, W, 2)`` flow, NaN where a method marked a pixel invalid.
    value : float
        Replacement for both components.

    Returns
    -------
    numpy.ndarray
        ``(H, W, 2)`` float32 flow without NaN.

    """
    flow = validate_flow(flow)
    return np.where(np.isnan(flow), np.float32(value), flow).astype(np.float32)


def flow_to_bgr(flow: np.ndarray, max_px: float) -> np.ndarray:
    """
    Render a flow field in colour: hue is the direction, brightness the speed.

    Parameters
    ----------
    flow : numpy.ndarray
        ``(H, W, 2)`` float32 flow in px/frame.
    max_px : float
        Magnitude shown at full brightness (larger ones saturate).

    Returns
    -------
    numpy.ndarray
        ``(H, W, 3)`` uint8 BGR image.

    """
    magnitude, angle = cv2.cartToPolar(flow[..., 0], flow[..., 1], angleInDegrees=True)
    hsv = np.empty(flow.shape[:2] + (3,), np.uint8)
    # OpenCV hue runs 0..180 for 0..360 degrees.
    hsv[..., 0] = (angle / 2.0).astype(np.uint8)
    hsv[..., 1] = 255
    hsv[..., 2] = np.clip(magnitude * (255.0 / max_px), 0, 255).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)
