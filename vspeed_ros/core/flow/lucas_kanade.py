"""
Dense Lucas-Kanade optical flow (the dissertation's chapter 3.6).

At every pixel the flow is the weighted least-squares solution of the
brightness-constancy constraints ``Ix u + Iy v + It = 0`` of the pixels in an
m x m window with Gaussian weights ``w``:

    [sum w Ix^2   sum w Ix Iy] [u]     [sum w Ix It]
    [sum w Ix Iy  sum w Iy^2 ] [v] = - [sum w Iy It]

Where the structure tensor on the left is ill-conditioned (its smaller
eigenvalue under ``min_eigenvalue``: a flat patch or a single edge, the
aperture problem) the pixel is marked invalid (NaN) instead of given noise.
The pyramidal form solves coarse to fine, warping the second frame by the
current flow and solving for the increment at each level.
"""

import cv2
import numpy as np

from vspeed_ros.core.flow.base import FlowEstimator, Option
from vspeed_ros.core.flow.pyramid import (build_pyramid, pixel_grid, resize_flow,
                                          resize_flow_field, warp_image)


def lk_increment(e1: np.ndarray, e2w: np.ndarray, window: int, sigma: float,
                 min_eigenvalue: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Solve the windowed least-squares system at every pixel.

    Parameters
    ----------
    e1, e2w : numpy.ndarray
        ``(H, W)`` float32 first frame and second frame warped by the
        current flow.
    window : int
        Odd window side m, px.
    sigma : float
        Standard deviation of the Gaussian weights, px.
    min_eigenvalue : float
        Smallest eigenvalue of the structure tensor that counts as
        well-conditioned (intensity on 0..1, squared per px^2).

    Returns
    -------
    tuple of numpy.ndarray
        ``du, dv`` (float32, 0 where invalid) and the bool validity mask.

    """
    # Spatial derivatives of the mean of the two frames, central differences
    # (Sobel with ksize=1 is [-1, 0, 1]); temporal derivative It = I2w - I1.
    mean = 0.5 * (e1 + e2w)
    ix = cv2.Sobel(mean, cv2.CV_32F, 1, 0, ksize=1, scale=0.5, borderType=cv2.BORDER_REPLICATE)
    iy = cv2.Sobel(mean, cv2.CV_32F, 0, 1, ksize=1, scale=0.5, borderType=cv2.BORDER_REPLICATE)
    it = e2w - e1

    def weighted(product: np.ndarray) -> np.ndarray:
        # sum over the m x m window with Gaussian weights w (normalised).
        return cv2.GaussianBlur(product, (window, window), sigma,
                                borderType=cv2.BORDER_REPLICATE)

    j11 = weighted(ix * ix)
    j12 = weighted(ix * iy)
    j22 = weighted(iy * iy)
    b1 = weighted(ix * it)
    b2 = weighted(iy * it)
    # Eigenvalues of the symmetric 2x2 tensor: (j11 + j22)/2 -+ sqrt(((j11 - j22)/2)^2 + j12^2).
    half_trace = 0.5 * (j11 + j22)
    radius = np.sqrt((0.5 * (j11 - j22)) ** 2 + j12 * j12)
    valid = (half_trace - radius) >= min_eigenvalue
    det = j11 * j22 - j12 * j12
    inv_det = np.where(valid, 1.0 / np.where(valid, det, 1.0), 0.0).astype(np.float32)
    # Cramer's rule on J [du, dv]^T = -[b1, b2]^T.
    du = (j12 * b2 - j22 * b1) * inv_det
    dv = (j12 * b1 - j11 * b2) * inv_det
    return du, dv, valid


class LucasKanade(FlowEstimator):
    """
    Dense Lucas-Kanade, single scale (motion under about 1 px).

    Parameters
    ----------
    window : int
        Odd window side m, px.
    sigma : float
        Gaussian weight standard deviation, px.
    min_eigenvalue : float
        Conditioning threshold below which a pixel is invalid (NaN).
    warps : int
        Gauss-Newton refinements (warp by the flow, solve again).
    warm_start : bool
        Start from the previous call's flow.

    """

    name = 'lk'
    OPTIONS = {
        'window': Option(15, int, low=3, high=101, odd=True, doc='window side m, px'),
        'sigma': Option(3.0, float, low=0.3, high=50.0, doc='Gaussian weight sigma, px'),
        'min_eigenvalue': Option(1e-4, float, low=0.0, high=1.0,
                                 doc='structure-tensor conditioning threshold'),
        'warps': Option(3, int, low=1, high=20, doc='refinements per level'),
        'warm_start': Option(False, bool, doc="start from the previous frame's flow"),
    }
    _levels = 1

    def _compute(self, first, second, initial):
        opts = self._options
        levels = opts.get('levels', self._levels)
        pyr1 = build_pyramid(first, levels)
        pyr2 = build_pyramid(second, levels)
        coarse_shape = pyr1[-1].shape
        if initial is None:
            u = np.zeros(coarse_shape, np.float32)
            v = np.zeros(coarse_shape, np.float32)
        else:
            filled = np.nan_to_num(initial, nan=0.0)
            u, v = resize_flow_field(filled, coarse_shape)
        valid = None
        for level in range(len(pyr1) - 1, -1, -1):
            e1, e2 = pyr1[level], pyr2[level]
            if u.shape != e1.shape:
                u, v = resize_flow(u, v, e1.shape)
            for _ in range(opts['warps']):
                du, dv, valid = lk_increment(e1, warp_image(e2, u, v), opts['window'],
                                             opts['sigma'], opts['min_eigenvalue'])
                u = u + du
                v = v + dv
        # A pixel whose warped position left the image was compared with
        # replicated border, not data: invalid too.
        height, width = first.shape
        xs, ys = pixel_grid(first.shape)
        valid &= (xs + u >= 0) & (xs + u <= width - 1) & (ys + v >= 0) & (ys + v <= height - 1)
        flow = np.empty(first.shape + (2,), np.float32)
        flow[:, :, 0] = np.where(valid, u, np.nan)
        flow[:, :, 1] = np.where(valid, v, np.nan)
        return flow


class LucasKanadePyramid(LucasKanade):
    """
    Dense pyramidal Lucas-Kanade (large motion), options of ``lk`` plus levels.

    Parameters
    ----------
    levels : int
        Pyramid levels, the full-size image included.
    **options
        As :class:`LucasKanade`.

    """

    name = 'lk_pyramid'
    OPTIONS = dict(LucasKanade.OPTIONS,
                   levels=Option(4, int, low=1, high=10, doc='pyramid levels'),
                   warm_start=Option(True, bool, doc="start from the previous frame's flow"))
