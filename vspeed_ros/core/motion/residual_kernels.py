"""
Numba kernel of the motion evidence: the flow less the camera's, and its square, in one pass.

The camera's flow ``V_cam(p) = A p + b - p`` is affine in the pixel
``p = (u, v)``; subtracting it from the flow and squaring the residual took
three full-frame passes and four temporaries in numpy (about 7 ms a
1280x720 frame). The kernel reads each flow vector once and writes the
residual and its square. Its arithmetic is that of
:func:`vspeed_ros.core.motion.motion_evidence.camera_flow` followed by the
numpy subtraction and square, operation for operation (no fastmath: no
fused multiply-add, no reassociation), so the results are bit-identical.
"""

import numba
import numpy as np

_JIT = {'cache': True, 'nogil': True, 'error_model': 'numpy'}


@numba.njit(**_JIT)
def _residual_rows(flow, a00m1, a01, a02, a10, a11m1, a12, residual, squared):
    height, width = squared.shape
    for i in range(height):
        # The row terms in float64, as camera_flow's separable sums.
        v = np.float64(np.float32(i))
        row_u = a01 * v + a02
        row_v = a11m1 * v + a12
        for j in range(width):
            u = np.float64(np.float32(j))
            cam_u = np.float32(a00m1 * u + row_u)
            cam_v = np.float32(a10 * u + row_v)
            ru = flow[i, j, 0] - cam_u
            rv = flow[i, j, 1] - cam_v
            residual[i, j, 0] = ru
            residual[i, j, 1] = rv
            # Each product rounded to float32, then the sum (numpy's order).
            pu = ru * ru
            pv = rv * rv
            squared[i, j] = pu + pv


def camera_residual(flow: np.ndarray, transform: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the flow less a camera motion's flow field, and its squared length.

    Parameters
    ----------
    flow : numpy.ndarray
        ``(H, W, 2)`` float32 flow, px/frame (finite).
    transform : numpy.ndarray
        ``(2, 3)`` affine map ``[A | b]`` of image points, frame k-1 to k.

    Returns
    -------
    residual : numpy.ndarray
        ``(H, W, 2)`` float32 ``R = V - (A p + b - p)``.
    squared : numpy.ndarray
        ``(H, W)`` float32 ``|R|^2``, bit-identical to
        ``R[..., 0] * R[..., 0] + R[..., 1] * R[..., 1]`` in numpy.

    Raises
    ------
    ValueError
        For a flow that is not ``(H, W, 2)`` float32.

    """
    if flow.ndim != 3 or flow.shape[2] != 2 or flow.dtype != np.float32:
        raise ValueError(f'flow: expected an (H, W, 2) float32 array, got {flow.dtype} '
                         f'{flow.shape}')
    a = np.asarray(transform, np.float64)
    height, width = flow.shape[:2]
    residual = np.empty((height, width, 2), np.float32)
    squared = np.empty((height, width), np.float32)
    _residual_rows(np.ascontiguousarray(flow), a[0, 0] - 1.0, a[0, 1], a[0, 2], a[1, 0],
                   a[1, 1] - 1.0, a[1, 2], residual, squared)
    return residual, squared
