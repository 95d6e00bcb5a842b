"""
Numba kernels of the image-driven (edge-aware) Horn-Schunck smoothness term.

Horn-Schunck's smoothness term ``alpha^2 |grad u|^2`` blends the flows of two
vehicles side by side into one ramp. The image-driven isotropic regulariser
(Alvarez, Weickert and Sanchez 1999; Weickert and Schnoerr 2001) weights it by
a diffusivity that falls at intensity edges, where motion boundaries usually
are:

    g(x) = exp(-|grad I(x)|^2 / sigma^2)

The Euler-Lagrange equation ``Ix (Ix u + Iy v + It) = alpha^2 div(g grad u)``
is discretised with the dissertation's neighbour weights ``k_n`` (1/6 edge,
1/12 corner, eq. 3.7) and the diffusivity between a pixel ``p`` and its
neighbour ``n`` taken as the mean ``w_pn = (g_p + g_n) / 2``:

    div(g grad u) ~ W_p (ubar_w - u),  W_p = sum_n k_n w_pn = (g_p + gbar_p) / 2
    ubar_w = sum_n k_n w_pn u_n / W_p

so the Jacobi step is eq. 3.8 with the weighted average ``ubar_w`` and the
local weight ``alpha^2 W_p``:

    u = ubar_w - Ix (Ix ubar_w + Iy vbar_w + It) / (alpha^2 W_p + Ix^2 + Iy^2)

With ``g = 1`` everywhere it is eq. 3.8 exactly.
"""

import cv2
import numba
import numpy as np

from vspeed_ros.core.flow.hs_kernels import (_coefficient_row, _JIT, _JIT_PARALLEL, SIXTH,
                                             TWELFTH)

#: Smallest diffusivity, so that ``W_p`` never vanishes (no 0 / 0).
MIN_DIFFUSIVITY = np.float32(1e-4)
HALF = np.float32(0.5)


#: Neighbour weights k_n of eq. 3.7 as a 3x3 kernel (1/6 edge, 1/12 corner).
AVERAGE_KERNEL = np.array([[1.0 / 12.0, 1.0 / 6.0, 1.0 / 12.0],
                           [1.0 / 6.0, 0.0, 1.0 / 6.0],
                           [1.0 / 12.0, 1.0 / 6.0, 1.0 / 12.0]], np.float32)


def edge_weights(image: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the diffusivity ``g`` and the local weight ``W_p`` of a level.

    Parameters
    ----------
    image : numpy.ndarray
        ``(H, W)`` float32 frame k (intensity 0..1) of the level.
    sigma : float
        Edge scale of ``g = exp(-|grad I|^2 / sigma^2)`` (intensity/px).

    Returns
    -------
    tuple of numpy.ndarray
        ``(H, W)`` float32 ``g`` (central differences, borders replicated,
        at least ``MIN_DIFFUSIVITY``) and ``W_p = (g_p + gbar_p) / 2``,
        ``gbar`` the eq. 3.7 average of ``g``.

    """
    # Central differences Ix = (I(j+1) - I(j-1)) / 2, Iy likewise (OpenCV, SIMD).
    ix = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=1, scale=0.5, borderType=cv2.BORDER_REPLICATE)
    iy = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=1, scale=0.5, borderType=cv2.BORDER_REPLICATE)
    g = cv2.exp((ix * ix + iy * iy) * np.float32(-1.0 / (sigma * sigma)))
    np.maximum(g, MIN_DIFFUSIVITY, out=g)
    gbar = cv2.filter2D(g, cv2.CV_32F, AVERAGE_KERNEL, borderType=cv2.BORDER_REPLICATE)
    return g, (g + gbar) * HALF


@numba.njit(**_JIT)
def hs_coefficients_weighted(e1: np.ndarray, e2: np.ndarray, u0: np.ndarray, v0: np.ndarray,
                             alpha2: float, wsum: np.ndarray, ax: np.ndarray, ay: np.ndarray,
                             at: np.ndarray) -> None:
    """
    Compute the scaled derivatives of a warped level with the local weight.

    Parameters
    ----------
    e1, e2 : numpy.ndarray
        ``(H, W)`` float32 frame k and frame k+1 warped by ``u0, v0``.
    u0, v0 : numpy.ndarray
        ``(H, W)`` float32 flow the frame k+1 was warped by.
    alpha2 : float
        Smoothness weight alpha squared.
    wsum : numpy.ndarray
        ``(H, W)`` float32 ``W_p`` from :func:`edge_weights`.
    ax, ay, at : numpy.ndarray
        ``(H, W)`` float32 outputs ``Ix s``, ``Iy s``, ``It s`` with
        ``s = 1 / sqrt(alpha^2 W_p + Ix^2 + Iy^2)`` (data term dropped where
        the warp left the image, as :func:`hs_kernels.hs_coefficients`).

    """
    a2 = np.float32(alpha2)
    for i in range(e1.shape[0]):
        _coefficient_row(i, e1, e2, u0, v0, a2, wsum, True, ax, ay, at)


@numba.njit(**_JIT_PARALLEL)
def hs_coefficients_weighted_parallel(e1: np.ndarray, e2: np.ndarray, u0: np.ndarray,
                                      v0: np.ndarray, alpha2: float, wsum: np.ndarray,
                                      ax: np.ndarray, ay: np.ndarray, at: np.ndarray) -> None:
    """
    Compute the coefficients of :func:`hs_coefficients_weighted`, rows over threads.

    Parameters
    ----------
    e1, e2 : numpy.ndarray
        ``(H, W)`` float32 frame k and frame k+1 warped by ``u0, v0``.
    u0, v0 : numpy.ndarray
        ``(H, W)`` float32 flow the frame k+1 was warped by.
    alpha2 : float
        Smoothness weight alpha squared.
    wsum : numpy.ndarray
        ``(H, W)`` float32 ``W_p`` from :func:`edge_weights`.
    ax, ay, at : numpy.ndarray
        ``(H, W)`` float32 outputs, equal to :func:`hs_coefficients_weighted`'s.

    """
    a2 = np.float32(alpha2)
    for i in numba.prange(e1.shape[0]):
        _coefficient_row(i, e1, e2, u0, v0, a2, wsum, True, ax, ay, at)


@numba.njit(inline='always', **_JIT)
def _update_weighted(j, jm, jp, ua, ub, uc, va, vb, vc, ga, gb, gc, axr, ayr, atr, hr, du, dv):
    # Pair weights w_pn = g_p + g_n (the 1/2 of the mean cancels in ubar_w);
    # rows a = i-1, b = i, c = i+1; k_n of eq. 3.7 (1/6 edge, 1/12 corner).
    gp = gb[j]
    w_up, w_down, w_left, w_right = gp + ga[j], gp + gc[j], gp + gb[jm], gp + gb[jp]
    w_ul, w_ur, w_dl, w_dr = gp + ga[jm], gp + ga[jp], gp + gc[jm], gp + gc[jp]
    # ubar_w = sum_n k_n w_pn u_n / (2 W_p); hr = 1 / (2 W_p) precomputed.
    ubw = ((w_up * ua[j] + w_down * uc[j] + w_left * ub[jm] + w_right * ub[jp]) * SIXTH
           + (w_ul * ua[jm] + w_ur * ua[jp] + w_dl * uc[jm] + w_dr * uc[jp]) * TWELFTH) * hr[j]
    vbw = ((w_up * va[j] + w_down * vc[j] + w_left * vb[jm] + w_right * vb[jp]) * SIXTH
           + (w_ul * va[jm] + w_ur * va[jp] + w_dl * vc[jm] + w_dr * vc[jp]) * TWELFTH) * hr[j]
    # Jacobi step (eq. 3.8 with ubar_w, vbar_w; the coefficients carry alpha^2 W_p).
    p = axr[j] * ubw + ayr[j] * vbw + atr[j]
    du[j] = ubw - axr[j] * p
    dv[j] = vbw - ayr[j] * p


@numba.njit(**_JIT)
def _sweep_weighted_row(i, ax, ay, at, g, half_inv, su, sv, du, dv):
    # Row i of one edge-aware Jacobi sweep: reads rows i-1, i, i+1.
    height, width = ax.shape
    im = max(i - 1, 0)
    ip = min(i + 1, height - 1)
    ua, ub, uc = su[im], su[i], su[ip]
    va, vb, vc = sv[im], sv[i], sv[ip]
    ga, gb, gc = g[im], g[i], g[ip]
    axr, ayr, atr, hr = ax[i], ay[i], at[i], half_inv[i]
    dur, dvr = du[i], dv[i]
    # Borders replicated: the missing neighbour is the pixel itself.
    _update_weighted(0, 0, 1, ua, ub, uc, va, vb, vc, ga, gb, gc, axr, ayr, atr, hr,
                     dur, dvr)
    for j in range(1, width - 1):
        _update_weighted(j, j - 1, j + 1, ua, ub, uc, va, vb, vc, ga, gb, gc, axr, ayr, atr,
                         hr, dur, dvr)
    _update_weighted(width - 1, width - 2, width - 1, ua, ub, uc, va, vb, vc, ga, gb, gc,
                     axr, ayr, atr, hr, dur, dvr)


@numba.njit(**_JIT)
def _sweep_weighted(ax, ay, at, g, half_inv, su, sv, du, dv):
    for i in range(ax.shape[0]):
        _sweep_weighted_row(i, ax, ay, at, g, half_inv, su, sv, du, dv)


@numba.njit(**_JIT_PARALLEL)
def _sweep_weighted_parallel(ax, ay, at, g, half_inv, su, sv, du, dv):
    # The rows of one Jacobi sweep are independent.
    for i in numba.prange(ax.shape[0]):
        _sweep_weighted_row(i, ax, ay, at, g, half_inv, su, sv, du, dv)


@numba.njit(**_JIT)
def _jacobi_weighted(ax, ay, at, g, wsum, u, v, u_tmp, v_tmp, iterations, parallel):
    # Sweeps alternating between two buffers; `parallel` splits each sweep's
    # rows over the threads (one parallel region per sweep: the sweeps
    # themselves are sequential). Both give the same numbers.
    half_inv = HALF / wsum
    src_u, src_v, dst_u, dst_v = u, v, u_tmp, v_tmp
    for _ in range(iterations):
        if parallel:
            _sweep_weighted_parallel(ax, ay, at, g, half_inv, src_u, src_v, dst_u, dst_v)
        else:
            _sweep_weighted(ax, ay, at, g, half_inv, src_u, src_v, dst_u, dst_v)
        src_u, dst_u = dst_u, src_u
        src_v, dst_v = dst_v, src_v
    return src_u, src_v


@numba.njit(**_JIT)
def hs_jacobi_weighted(ax: np.ndarray, ay: np.ndarray, at: np.ndarray, g: np.ndarray,
                       wsum: np.ndarray, u: np.ndarray, v: np.ndarray, u_tmp: np.ndarray,
                       v_tmp: np.ndarray, iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """
    Run Jacobi iterations of the edge-aware eq. 3.8 with two alternating buffers.

    Parameters
    ----------
    ax, ay, at : numpy.ndarray
        ``(H, W)`` float32 coefficients from :func:`hs_coefficients_weighted`.
    g, wsum : numpy.ndarray
        ``(H, W)`` float32 diffusivity ``g`` and ``W_p`` from :func:`edge_weights`.
    u, v : numpy.ndarray
        ``(H, W)`` float32 initial flow (overwritten).
    u_tmp, v_tmp : numpy.ndarray
        ``(H, W)`` float32 scratch buffers (overwritten).
    iterations : int
        Number of sweeps.

    Returns
    -------
    tuple of numpy.ndarray
        The buffers (``u, v`` or ``u_tmp, v_tmp``) that hold the result.

    """
    return _jacobi_weighted(ax, ay, at, g, wsum, u, v, u_tmp, v_tmp, iterations, False)


@numba.njit(**_JIT)
def hs_jacobi_weighted_parallel(ax: np.ndarray, ay: np.ndarray, at: np.ndarray, g: np.ndarray,
                                wsum: np.ndarray, u: np.ndarray, v: np.ndarray,
                                u_tmp: np.ndarray, v_tmp: np.ndarray,
                                iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """
    Run the iterations of :func:`hs_jacobi_weighted`, each sweep's rows over threads.

    Parameters
    ----------
    ax, ay, at : numpy.ndarray
        ``(H, W)`` float32 coefficients from :func:`hs_coefficients_weighted`.
    g, wsum : numpy.ndarray
        ``(H, W)`` float32 diffusivity ``g`` and ``W_p`` from :func:`edge_weights`.
    u, v : numpy.ndarray
        ``(H, W)`` float32 initial flow (overwritten).
    u_tmp, v_tmp : numpy.ndarray
        ``(H, W)`` float32 scratch buffers (overwritten).
    iterations : int
        Number of sweeps.

    Returns
    -------
    tuple of numpy.ndarray
        The buffers that hold the result, equal to :func:`hs_jacobi_weighted`'s.

    """
    return _jacobi_weighted(ax, ay, at, g, wsum, u, v, u_tmp, v_tmp, iterations, True)
