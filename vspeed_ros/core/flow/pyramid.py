"""
Coarse-to-fine helpers: Gaussian pyramids, flow resampling, bicubic warping.

The pyramid methods estimate the flow on a Gaussian pyramid from the coarsest
level up. At each level the second frame is warped towards the first by the
current flow, ``I2w(x, y) = I2(x + u, y + v)`` (bicubic), so the remaining
motion is small enough for the linearised brightness-constancy equation
``Ix du + Iy dv + It = 0`` to hold.
"""

import cv2
import numpy as np

#: Smallest side (px) a pyramid level may have.
MIN_LEVEL_SIZE = 8


def build_pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    """
    Build a Gaussian pyramid, finest level first.

    Parameters
    ----------
    image : numpy.ndarray
        ``(H, W)`` float32 image.
    levels : int
        Number of levels wanted, the full-size image included. Fewer are
        built when a level would have a side under ``MIN_LEVEL_SIZE`` px.

    Returns
    -------
    list of numpy.ndarray
        ``[image, pyrDown(image), ...]``; each level is half the size of
        the one before (5x5 Gaussian, then every other pixel).

    """
    pyramid = [image]
    while len(pyramid) < levels:
        height, width = pyramid[-1].shape
        if min((height + 1) // 2, (width + 1) // 2) < MIN_LEVEL_SIZE:
            break
        pyramid.append(cv2.pyrDown(pyramid[-1]))
    return pyramid


def resize_flow(u: np.ndarray, v: np.ndarray,
                shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """
    Resample a flow field to another pyramid level.

    Parameters
    ----------
    u, v : numpy.ndarray
        ``(h, w)`` float32 flow components in px of their own level.
    shape : tuple of int
        ``(H, W)`` of the target level.

    Returns
    -------
    tuple of numpy.ndarray
        ``(H, W)`` float32 components, bilinearly resampled and scaled by
        ``W / w`` and ``H / h`` so that they are in px of the target level.

    """
    height, width = shape
    scale_x = np.float32(width / u.shape[1])
    scale_y = np.float32(height / u.shape[0])
    size = (width, height)
    interpolation = cv2.INTER_LINEAR if width >= u.shape[1] else cv2.INTER_AREA
    new_u = cv2.resize(u, size, interpolation=interpolation)
    new_v = cv2.resize(v, size, interpolation=interpolation)
    new_u *= scale_x
    new_v *= scale_y
    return new_u, new_v


def resize_flow_field(flow: np.ndarray,
                      shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """
    Resample an interleaved ``(h, w, 2)`` flow to a level, as two planes.

    Parameters
    ----------
    flow : numpy.ndarray
        ``(h, w, 2)`` float32 flow in px of its own size (no NaN).
    shape : tuple of int
        ``(H, W)`` of the target level.

    Returns
    -------
    tuple of numpy.ndarray
        ``(H, W)`` float32 contiguous ``u, v`` in px of the target level.

    """
    height, width = shape
    interpolation = cv2.INTER_LINEAR if width >= flow.shape[1] else cv2.INTER_AREA
    # Both channels in one resize, then split (cheap at the coarse size).
    resized = cv2.resize(flow, (width, height), interpolation=interpolation)
    u = resized[:, :, 0] * np.float32(width / flow.shape[1])
    v = resized[:, :, 1] * np.float32(height / flow.shape[0])
    return u, v


_GRIDS: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}


def pixel_grid(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the column and row coordinate of every pixel (cached per shape).

    Parameters
    ----------
    shape : tuple of int
        ``(H, W)``.

    Returns
    -------
    tuple of numpy.ndarray
        ``(H, W)`` float32 ``x`` (column) and ``y`` (row) grids.

    """
    grid = _GRIDS.get(shape)
    if grid is None:
        ys, xs = np.indices(shape, dtype=np.float32)
        grid = (xs, ys)
        if len(_GRIDS) > 32:
            _GRIDS.clear()
        _GRIDS[shape] = grid
    return grid


def warp_image(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """
    Warp an image backwards by a flow: ``out(x, y) = image(x + u, y + v)``.

    Parameters
    ----------
    image : numpy.ndarray
        ``(H, W)`` float32 image (the later frame).
    u, v : numpy.ndarray
        ``(H, W)`` float32 flow components in px.

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` float32, bicubic interpolation, borders replicated.

    """
    xs, ys = pixel_grid(image.shape)
    return cv2.remap(image, xs + u, ys + v, interpolation=cv2.INTER_CUBIC,
                     borderMode=cv2.BORDER_REPLICATE)
