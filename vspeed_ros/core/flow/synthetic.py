"""
Synthetic frame pairs with an exactly known flow, for tests and benchmarks.

Textures are seeded band-limited noise. A sub-pixel shift is applied in the
Fourier domain on a canvas twice the size and the centre is cropped, so the
shift is exact (no interpolation error) and the content entering at the
borders is real texture, not wrap-around.
"""

import numpy as np
from scipy import ndimage


def texture(shape: tuple[int, int], *, seed: int = 0, sigma: float = 1.5) -> np.ndarray:
    """
    Return a seeded smooth random texture.

    Parameters
    ----------
    shape : tuple of int
        ``(H, W)``.
    seed : int
        Random seed.
    sigma : float
        Gaussian blur of the white noise, px (sets the texture scale).

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` float32 on 0.1..0.9.

    """
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal(shape).astype(np.float32)
    smooth = ndimage.gaussian_filter(noise, sigma, mode='wrap')
    smooth -= smooth.min()
    smooth /= max(float(smooth.max()), 1e-12)
    return (0.1 + 0.8 * smooth).astype(np.float32)


def shifted_pair(shape: tuple[int, int], shift: tuple[float, float], *, seed: int = 0,
                 sigma: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """
    Return a texture and the same texture moved by an exact sub-pixel shift.

    Parameters
    ----------
    shape : tuple of int
        ``(H, W)`` of the frames.
    shift : tuple of float
        ``(u, v)`` motion in px (columns, rows): the true flow everywhere.
    seed, sigma : int, float
        Texture parameters, see :func:`texture`.

    Returns
    -------
    tuple of numpy.ndarray
        ``(H, W)`` float32 frames ``prev`` and ``next`` with
        ``next(x + u, y + v) = prev(x, y)``.

    """
    height, width = shape
    canvas = texture((2 * height, 2 * width), seed=seed, sigma=sigma).astype(np.float64)
    spectrum = ndimage.fourier_shift(np.fft.fft2(canvas), (shift[1], shift[0]))
    moved = np.fft.ifft2(spectrum).real
    rows = slice(height // 2, height // 2 + height)
    cols = slice(width // 2, width // 2 + width)
    return canvas[rows, cols].astype(np.float32), moved[rows, cols].astype(np.float32)


def vehicle_pair(shape: tuple[int, int] = (120, 160), *, box: tuple[int, int, int, int] = (
        40, 45, 48, 30), speed: int = 4, noise: float = 0.01,
        seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return a textured vehicle moving over a static textured road.

    Parameters
    ----------
    shape : tuple of int
        ``(H, W)`` of the frames.
    box : tuple of int
        ``(x0, y0, w, h)`` of the vehicle in the first frame, px.
    speed : int
        Motion along +x in px/frame (integer: the move is exact).
    noise : float
        Standard deviation of the Gaussian sensor noise added to both
        frames (intensity on 0..1).
    seed : int
        Random seed of the textures and the noise.

    Returns
    -------
    tuple of numpy.ndarray
        ``prev``, ``next`` ``(H, W)`` float32 frames and the true flow
        ``(H, W, 2)`` float32 of ``prev``: ``(speed, 0)`` on the vehicle,
        zero elsewhere.

    """
    x0, y0, w, h = box
    road = 0.5 * texture(shape, seed=seed, sigma=2.0) + 0.25
    car = texture((h, w), seed=seed + 1, sigma=1.0)
    frames = []
    for offset in (0, speed):
        frame = road.copy()
        frame[y0:y0 + h, x0 + offset:x0 + offset + w] = car
        frames.append(frame)
    rng = np.random.default_rng(seed + 2)
    prev, next_ = (np.clip(f + rng.normal(0.0, noise, shape), 0.0, 1.0).astype(np.float32)
                   for f in frames)
    truth = np.zeros(shape + (2,), np.float32)
    truth[y0:y0 + h, x0:x0 + w, 0] = speed
    return prev, next_, truth


def side_by_side_pair(shape: tuple[int, int] = (120, 160), *, x0: int = 30, y0: int = 30,
                      size: tuple[int, int] = (64, 28), speeds: tuple[int, int] = (4, 6),
                      noise: float = 0.01,
                      seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return two textured vehicles side by side, at two speeds, over a static road.

    The vehicles drive along +x in adjacent lanes: the first covers rows
    ``y0 .. y0 + h``, the second the rows just below, so their flows meet
    along one row (the overtaking pair of a highway).

    Parameters
    ----------
    shape : tuple of int
        ``(H, W)`` of the frames.
    x0, y0 : int
        Top-left corner of the first vehicle in the first frame, px (both
        start at column ``x0``).
    size : tuple of int
        ``(w, h)`` of each vehicle, px.
    speeds : tuple of int
        Motion along +x of the upper and the lower vehicle, px/frame
        (integers: the moves are exact).
    noise : float
        Standard deviation of the Gaussian sensor noise (intensity 0..1).
    seed : int
        Random seed of the textures and the noise.

    Returns
    -------
    tuple of numpy.ndarray
        ``prev``, ``next`` ``(H, W)`` float32 frames and the true flow
        ``(H, W, 2)`` float32 of ``prev``: ``(speeds[0], 0)`` and
        ``(speeds[1], 0)`` on the vehicles, zero elsewhere.

    """
    w, h = size
    road = 0.5 * texture(shape, seed=seed, sigma=2.0) + 0.25
    # Different mean brightness, as two cars of different colour.
    cars = (0.6 * texture((h, w), seed=seed + 1, sigma=1.0) + 0.35,
            0.6 * texture((h, w), seed=seed + 2, sigma=1.0) + 0.05)
    frames = []
    for step in (0, 1):
        frame = road.copy()
        for lane, (car, speed) in enumerate(zip(cars, speeds)):
            top = y0 + lane * h
            left = x0 + step * speed
            frame[top:top + h, left:left + w] = car
        frames.append(frame)
    rng = np.random.default_rng(seed + 3)
    prev, next_ = (np.clip(f + rng.normal(0.0, noise, shape), 0.0, 1.0).astype(np.float32)
                   for f in frames)
    truth = np.zeros(shape + (2,), np.float32)
    for lane, speed in enumerate(speeds):
        truth[y0 + lane * h:y0 + (lane + 1) * h, x0:x0 + w, 0] = speed
    return prev, next_, truth


def endpoint_error(flow: np.ndarray, truth: np.ndarray,
                   where: np.ndarray | None = None) -> float:
    """
    Return the mean endpoint error ``|flow - truth|`` in px.

    Parameters
    ----------
    flow, truth : numpy.ndarray
        ``(H, W, 2)`` flow fields (NaN pixels of ``flow`` are ignored).
    where : numpy.ndarray or None
        ``(H, W)`` bool mask of the pixels to average over (all if None).

    Returns
    -------
    float
        Mean Euclidean distance between the vectors.

    """
    error = np.hypot(flow[..., 0] - truth[..., 0], flow[..., 1] - truth[..., 1])
    valid = np.isfinite(error)
    if where is not None:
        valid &= where
    return float(error[valid].mean())
