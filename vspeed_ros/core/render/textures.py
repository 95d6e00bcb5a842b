"""
Road-plane texture: asphalt, painted lane markings and a verge, from a seed.

The texture covers ``x_range`` along the road and ``[-Y, Y]`` across it
(``Y = road.half_width_total``); texel ``(row, col)`` has its centre at
``x = x_min + (col + 0.5) * texel``, ``y = -Y + (row + 0.5) * texel``, so a
road point maps to the fractional texel ``col = (x - x_min) / texel - 0.5``,
``row = (y + Y) / texel - 0.5`` (what :func:`texel_coordinates` returns).
"""

import cv2
import numpy as np

from vspeed_ros.core.render.scene import RoadSpec


def texel_coordinates(road: RoadSpec, x: np.ndarray, y: np.ndarray) -> tuple:
    """
    Fractional texel coordinates of road points (for ``cv2.remap``).

    Parameters
    ----------
    road : RoadSpec
        The road.
    x, y : numpy.ndarray
        Road coordinates in metres.

    Returns
    -------
    tuple of numpy.ndarray
        ``(col, row)`` float32 arrays.

    """
    col = (x - road.x_range[0]) / road.texel - 0.5
    row = (y + road.half_width_total) / road.texel - 0.5
    # Across the road the verge goes on (clamped); along it the texture is
    # mirrored by the caller's border mode, so the road continues.
    rows = int(np.ceil(2.0 * road.half_width_total / road.texel))
    row = np.clip(row, 0.0, rows - 1.0)
    return col.astype(np.float32), row.astype(np.float32)


def _smooth_noise(rng: np.random.Generator, shape: tuple, cell: int) -> np.ndarray:
    """
    Zero-mean, unit-scale noise smooth over ``cell`` texels (upsampled white noise).

    Parameters
    ----------
    rng : numpy.random.Generator
        Random source.
    shape : tuple of int
        ``(rows, cols)`` of the output.
    cell : int
        Correlation length in texels.

    Returns
    -------
    numpy.ndarray
        float32 array of ``shape``.

    """
    rows, cols = shape
    small = rng.standard_normal((max(rows // cell, 2) + 1, max(cols // cell, 2) + 1),
                                dtype=np.float32)
    return cv2.resize(small, (cols, rows), interpolation=cv2.INTER_CUBIC)


def road_texture(road: RoadSpec, seed: int) -> np.ndarray:
    """
    Render the road-plane texture.

    Bands across the road (from ``-Y`` to ``Y``): verge, shoulder, forward
    lanes, median (verge colour if wider than 1 m), backward lanes, shoulder,
    verge. Solid edge lines at the outer lane edges, dashed separators between
    lanes of one direction, a double centre line when there is no median.

    Parameters
    ----------
    road : RoadSpec
        The road.
    seed : int
        Seed of the surface noise.

    Returns
    -------
    numpy.ndarray
        ``(rows, cols, 3)`` uint8 BGR texture.

    """
    rng = np.random.default_rng([seed, 0x70AD])
    texel = road.texel
    half = road.half_width_total
    cols = int(np.ceil((road.x_range[1] - road.x_range[0]) / texel))
    rows = int(np.ceil(2.0 * half / texel))
    y = -half + (np.arange(rows) + 0.5) * texel
    x = road.x_range[0] + (np.arange(cols) + 0.5) * texel
    # Which texel rows are paved: from the forward verge edge to the backward one.
    outer_f = -(road.half_width_forward + road.shoulder)
    outer_b = road.half_width_backward + road.shoulder
    paved = (y >= outer_f) & (y <= outer_b)
    if road.median > 1.0:
        paved &= np.abs(y) >= 0.5 * road.median
    asphalt = np.asarray(road.asphalt, dtype=np.float32)
    verge = np.asarray(road.verge, dtype=np.float32)
    base = np.where(paved[:, None], asphalt[None, :], verge[None, :])  # (rows, 3)
    image = np.broadcast_to(base[:, None, :], (rows, cols, 3)).astype(np.float32)
    # Surface grain: coarse patches plus fine grit, stronger on the verge.
    grain = 6.0 * _smooth_noise(rng, (rows, cols), 40) + 4.0 * _smooth_noise(rng, (rows, cols), 3)
    strength = np.where(paved, 1.0, 2.0).astype(np.float32)[:, None]
    image += (grain * strength)[:, :, None]

    paint = np.zeros((rows, cols), dtype=bool)
    w = road.marking_width

    def line(y_center: float, dashed: bool) -> None:
        rows_on = np.abs(y - y_center) <= 0.5 * w
        if dashed:
            period = road.dash_length + road.dash_gap
            cols_on = np.mod(x - road.x_range[0], period) < road.dash_length
        else:
            cols_on = np.ones(cols, dtype=bool)
        paint[np.ix_(rows_on, cols_on)] = True

    inner = 0.5 * road.median
    line(-road.half_width_forward, False)
    line(road.half_width_backward, False)
    for k in range(1, road.lanes_forward):
        line(-(inner + k * road.lane_width), True)
    for k in range(1, road.lanes_backward):
        line(inner + k * road.lane_width, True)
    if road.median > 0.0:
        if road.lanes_forward:
            line(-inner, False)
        if road.lanes_backward:
            line(inner, False)
    elif road.lanes_forward and road.lanes_backward:
        line(-1.5 * w, False)
        line(1.5 * w, False)
    image[paint] = np.asarray(road.marking, dtype=np.float32) + 3.0 * grain[paint, None]
    return np.clip(image, 0, 255).astype(np.uint8)
