"""
Derived views of a flow field: |V|^2, the complex V, validity.

The seed's optical-flow block outputs either the squared magnitude of the
velocity or the complex velocity ``V = u + i v``; these functions give both
from the ``(H, W, 2)`` float32 flow every estimator returns.
"""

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
