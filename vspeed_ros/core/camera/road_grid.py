"""
Draw the road grid of a calibration over a frame, to check it by eye.

Lines of constant road ``x`` and ``y`` every metre are projected into the
image through the calibration's ``road_to_image`` (so lens distortion bends
them as it bends the real lane markings); every fifth line is thicker and
labelled. Lines fade out towards the horizon where they would crowd. Ground
points are drawn as observed (circle) and as re-projected from their road
coordinates (cross): on a good calibration they coincide.
"""

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

_GRID = (0, 200, 255)
_MAJOR = (0, 255, 255)
_OBSERVED = (0, 0, 255)
_REPROJECTED = (0, 255, 0)
_REFERENCE = (255, 0, 255)
# Road extent drawn: at most this far (metres) from the camera's footprint.
_MAX_RANGE_M = 120.0
# Grid lines closer than this in the image are not drawn (the far field).
_MIN_GAP_PX = 6.0


def visible_road_extent(mapping: Any, width: int, height: int,
                        max_range: float = _MAX_RANGE_M) -> tuple | None:
    """
    Return the road rectangle seen by the image, limited to ``max_range``.

    Parameters
    ----------
    mapping : object
        Has ``image_to_road(u, v)``.
    width, height : int
        Image size.
    max_range : float
        Largest extent in metres on each axis from the median seen point.

    Returns
    -------
    tuple of float or None
        ``(x_min, x_max, y_min, y_max)`` in metres, or None if no pixel sees
        the road.

    """
    u, v = np.meshgrid(np.linspace(0, width - 1, 41), np.linspace(0, height - 1, 41))
    x, y = mapping.image_to_road(u, v)
    ok = np.isfinite(x) & np.isfinite(y)
    if not np.any(ok):
        return None
    x, y = x[ok], y[ok]
    cx, cy = np.median(x), np.median(y)
    return (max(float(x.min()), cx - max_range), min(float(x.max()), cx + max_range),
            max(float(y.min()), cy - max_range), min(float(y.max()), cy + max_range))


def visible_runs(u: np.ndarray, v: np.ndarray, width: int, height: int) -> list[np.ndarray]:
    """
    Split a projected line into its drawable runs.

    Points that are NaN or far outside the image (where they would overflow
    OpenCV's fixed-point maths) cut the line.

    Parameters
    ----------
    u, v : numpy.ndarray
        Projected points (NaN where not visible).
    width, height : int
        Image size.

    Returns
    -------
    list of numpy.ndarray
        ``(K, 2)`` float pixel runs, ``K >= 2``.

    """
    margin = 2.0 * max(height, width)
    ok = np.isfinite(u) & np.isfinite(v) & (np.abs(u - width / 2) < margin) & \
        (np.abs(v - height / 2) < margin)
    runs = np.split(np.arange(len(u)), np.flatnonzero(np.diff(ok.astype(np.int8))) + 1)
    return [np.column_stack([u[run], v[run]]) for run in runs
            if len(run) >= 2 and ok[run[0]]]


def _polyline(image: np.ndarray, u: np.ndarray, v: np.ndarray, color: tuple,
              thickness: int) -> None:
    """
    Draw the finite runs of a projected line.

    Parameters
    ----------
    image : numpy.ndarray
        BGR image, drawn in place.
    u, v : numpy.ndarray
        Projected points (NaN where not visible).
    color : tuple
        BGR colour.
    thickness : int
        Line width.

    """
    h, w = image.shape[:2]
    for run in visible_runs(u, v, w, h):
        cv2.polylines(image, [np.round(run).astype(np.int32)], False, color, thickness,
                      cv2.LINE_AA)


def _project_checked(mapping: Any, x: np.ndarray, y: np.ndarray) -> tuple:
    """
    Project road points, dropping those whose projection does not map back.

    Far outside the field of view a distortion polynomial folds back into the
    image; such points fail the round trip road -> image -> road.

    Parameters
    ----------
    mapping : object
        Calibration mapping.
    x, y : numpy.ndarray
        Road points in metres.

    Returns
    -------
    tuple of numpy.ndarray
        ``(u, v)`` with NaN for the dropped points.

    """
    u, v = mapping.road_to_image(x, y)
    with np.errstate(invalid='ignore'):
        xb, yb = mapping.image_to_road(u, v)
        bad = ~(np.hypot(xb - x, yb - y) < 1e-3 * (1.0 + np.hypot(x, y)))
    return np.where(bad, np.nan, u), np.where(bad, np.nan, v)


@dataclass(frozen=True)
class GridLine:
    """
    One projected line of the road grid.

    Attributes
    ----------
    u, v : numpy.ndarray
        Pixels along the line; NaN where it is not drawn (out of view, past
        the horizon, or where lines would crowd).
    major : bool
        True for every ``label_every``-th line (thick and labelled).
    label : str
        Its road coordinate, such as ``'x=5 m'``.

    """

    u: np.ndarray
    v: np.ndarray
    major: bool
    label: str


def road_grid_lines(mapping: Any, width: int, height: int, *, spacing: float = 1.0,
                    label_every: int = 5, extent: tuple | None = None,
                    samples: int = 400) -> list[GridLine]:
    """
    Project the lines of constant road ``x`` and ``y`` into the image.

    Parameters
    ----------
    mapping : object
        Calibration mapping with ``image_to_road`` and ``road_to_image``.
    width, height : int
        Image size.
    spacing : float
        Grid spacing in metres.
    label_every : int
        Every ``label_every``-th line is major.
    extent : tuple of float, optional
        ``(x_min, x_max, y_min, y_max)`` in metres; default the visible road.
    samples : int
        Road points projected along each line (the cost; lens distortion
        bends lines between them).

    Returns
    -------
    list of GridLine
        Lines of constant ``x`` then of constant ``y``; empty when no pixel
        sees the road.

    Raises
    ------
    ValueError
        If ``spacing`` is not positive.

    """
    if not spacing > 0.0:
        raise ValueError(f'spacing: must be positive, got {spacing}')
    if extent is None:
        extent = visible_road_extent(mapping, width, height)
    if extent is None:
        return []
    lines = []
    x0, x1, y0, y1 = extent
    xs = np.arange(np.ceil(x0 / spacing), np.floor(x1 / spacing) + 1) * spacing
    ys = np.arange(np.ceil(y0 / spacing), np.floor(y1 / spacing) + 1) * spacing
    dense_x = np.linspace(x0, x1, samples)
    dense_y = np.linspace(y0, y1, samples)
    for const, along, is_x in [(xs, dense_y, True), (ys, dense_x, False)]:
        for c in const:
            k = int(round(c / spacing))
            major = k % label_every == 0
            rx, ry = (np.full_like(along, c), along) if is_x else \
                (along, np.full_like(along, c))
            u, v = _project_checked(mapping, rx, ry)
            # Fade out where neighbouring lines (either way) would be under
            # _MIN_GAP_PX apart (twice that for the labelled lines).
            step = spacing * (label_every if major else 1)
            ux, vx = mapping.road_to_image(rx + step, ry)
            uy, vy = mapping.road_to_image(rx, ry + step)
            gap = np.fmin(np.hypot(ux - u, vx - v), np.hypot(uy - u, vy - v))
            with np.errstate(invalid='ignore'):
                crowded = ~(gap >= _MIN_GAP_PX * (2 if major else 1))
            u = np.where(crowded, np.nan, u)
            lines.append(GridLine(u, v, major, f'{"x" if is_x else "y"}={c:g} m'))
    return lines


def draw_road_grid(image: np.ndarray, mapping: Any, *, spacing: float = 1.0,
                   label_every: int = 5, extent: tuple | None = None,
                   ground_pixels: np.ndarray | None = None,
                   ground_world: np.ndarray | None = None,
                   reference: Any = None) -> np.ndarray:
    """
    Draw the road grid, ground points and reference distance over a frame.

    Parameters
    ----------
    image : numpy.ndarray
        ``(H, W)`` or ``(H, W, 3)`` uint8 frame (not modified).
    mapping : object
        Calibration mapping with ``image_to_road`` and ``road_to_image``.
    spacing : float
        Grid spacing in metres.
    label_every : int
        Every ``label_every``-th line is thick and labelled with its road
        coordinate.
    extent : tuple of float, optional
        ``(x_min, x_max, y_min, y_max)`` in metres; default the visible road.
    ground_pixels, ground_world : numpy.ndarray, optional
        ``(N, 2)`` ground points (observed pixels and road coordinates).
    reference : object, optional
        ``reference_distance`` (``pixels`` and ``meters``) to draw.

    Returns
    -------
    numpy.ndarray
        BGR copy of the frame with the overlay.

    Raises
    ------
    ValueError
        If ``spacing`` is not positive.

    """
    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    h, w = out.shape[:2]
    for line in road_grid_lines(mapping, w, h, spacing=spacing, label_every=label_every,
                                extent=extent):
        _polyline(out, line.u, line.v, _MAJOR if line.major else _GRID,
                  2 if line.major else 1)
        if line.major:
            _label_line(out, line.u, line.v, line.label)
    if ground_pixels is not None:
        for i, (p, q) in enumerate(zip(ground_pixels, ground_world)):
            cv2.circle(out, (int(round(p[0])), int(round(p[1]))), 6, _OBSERVED, 2,
                       cv2.LINE_AA)
            u, v = mapping.road_to_image(q[0], q[1])
            if np.isfinite(u) and np.isfinite(v):
                cv2.drawMarker(out, (int(round(float(u))), int(round(float(v)))),
                               _REPROJECTED, cv2.MARKER_CROSS, 12, 2)
            cv2.putText(out, str(i), (int(p[0]) + 8, int(p[1]) - 8),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.45, _OBSERVED, 1, cv2.LINE_AA)
    if reference is not None:
        a, b = (tuple(int(round(c)) for c in p) for p in reference.pixels)
        cv2.line(out, a, b, _REFERENCE, 2, cv2.LINE_AA)
        cv2.putText(out, f'{reference.meters:g} m', ((a[0] + b[0]) // 2, (a[1] + b[1]) // 2),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, _REFERENCE, 1, cv2.LINE_AA)
    return out


def _label_line(image: np.ndarray, u: np.ndarray, v: np.ndarray, text: str) -> None:
    """
    Write a label at the visible point of a line nearest the image bottom.

    Parameters
    ----------
    image : numpy.ndarray
        BGR image, drawn in place.
    u, v : numpy.ndarray
        Projected line.
    text : str
        Label.

    """
    h, w = image.shape[:2]
    inside = np.isfinite(u) & np.isfinite(v) & (u >= 0) & (u < w - 40) & (v >= 10) & (v < h)
    if not np.any(inside):
        return
    i = np.flatnonzero(inside)[np.argmax(v[inside])]
    cv2.putText(image, text, (int(u[i]) + 3, int(v[i]) - 3), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                _MAJOR, 1, cv2.LINE_AA)
