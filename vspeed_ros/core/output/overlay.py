"""
Tracking evidence drawn on a frame: the seed's Draw Markers step.

Boxes, ids, the tracked points, trajectories and speed labels on a BGR image;
the ``estimate --overlay`` video and the speed_node ``overlay`` topic both
draw with :func:`draw_overlay`.
"""

from typing import Mapping, Sequence

import cv2
import numpy as np

from vspeed_ros.core.formats.tables import VEHICLE_DTYPE


def track_colour(track_id: int) -> tuple[int, int, int]:
    """
    Return a stable, distinct BGR colour for a track id.

    Parameters
    ----------
    track_id : int
        The id.

    Returns
    -------
    tuple of int
        ``(b, g, r)``, each 0..255, from the golden-ratio hue sequence.

    """
    hue = int((track_id * 0.618033988749895 % 1.0) * 180)
    bgr = cv2.cvtColor(np.uint8([[[hue, 220, 255]]]), cv2.COLOR_HSV2BGR)[0, 0]
    return int(bgr[0]), int(bgr[1]), int(bgr[2])


def draw_overlay(image: np.ndarray, vehicles: np.ndarray,
                 boxes: Mapping[int, Sequence[float]] | None = None,
                 trails: Mapping[int, Sequence[tuple[float, float]]] | None = None,
                 blobs: np.ndarray | None = None, units: str = 'm') -> np.ndarray:
    """
    Draw the live tracks of a frame.

    Parameters
    ----------
    image : numpy.ndarray
        ``(H, W)`` mono or ``(H, W, 3)`` BGR uint8 frame (not modified).
    vehicles : numpy.ndarray
        Live tracks (:data:`VEHICLE_DTYPE`): a dot at ``(u, v)`` and the
        label ``id`` and speed (km/h, or px/s when ``units == 'px'``).
    boxes : mapping, optional
        ``{id: (x0, y0, w, h)}`` box of each track in this frame.
    trails : mapping, optional
        ``{id: [(u, v), ...]}`` past image points of each track.
    blobs : numpy.ndarray, optional
        The frame's blobs (:data:`BLOB_DTYPE`), drawn as thin grey boxes.
    units : str
        ``'m'`` or ``'px'``.

    Returns
    -------
    numpy.ndarray
        A new ``(H, W, 3)`` BGR uint8 image.

    Raises
    ------
    ValueError
        On an image that is not uint8 mono or BGR, or a wrong vehicle dtype.

    """
    if image.dtype != np.uint8 or image.ndim not in (2, 3) or (
            image.ndim == 3 and image.shape[2] != 3):
        raise ValueError(f'draw_overlay: image must be uint8 (H, W) or (H, W, 3), got '
                         f'{image.dtype} {image.shape}')
    if vehicles.dtype != VEHICLE_DTYPE:
        raise ValueError(f'draw_overlay: vehicles must have VEHICLE_DTYPE, got {vehicles.dtype}')
    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    scale = max(0.35, out.shape[0] / 600.0)
    if blobs is not None:
        for b in blobs:
            p0 = (int(round(b['x0'])), int(round(b['y0'])))
            p1 = (int(round(b['x0'] + b['w'] - 1)), int(round(b['y0'] + b['h'] - 1)))
            cv2.rectangle(out, p0, p1, (128, 128, 128), 1)
    for row in vehicles:
        tid = int(row['id'])
        colour = track_colour(tid)
        if trails is not None and len(trails.get(tid, ())) >= 2:
            pts = np.round(np.asarray(trails[tid], np.float64)).astype(np.int32)
            cv2.polylines(out, [pts.reshape(-1, 1, 2)], False, colour, 1, cv2.LINE_AA)
        if boxes is not None and tid in boxes:
            x0, y0, w, h = boxes[tid]
            cv2.rectangle(out, (int(round(x0)), int(round(y0))),
                          (int(round(x0 + w - 1)), int(round(y0 + h - 1))), colour, 2)
        centre = (int(round(row['u'])), int(round(row['v'])))
        cv2.circle(out, centre, 3, colour, -1, cv2.LINE_AA)
        speed = float(row['speed'])
        label = f'{tid}: {speed:.0f} px/s' if units == 'px' else f'{tid}: {speed * 3.6:.0f} km/h'
        anchor = (centre[0] + 4, centre[1] - 6)
        if boxes is not None and tid in boxes:
            anchor = (int(round(boxes[tid][0])), max(10, int(round(boxes[tid][1])) - 4))
        cv2.putText(out, label, anchor, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3,
                    cv2.LINE_AA)
        cv2.putText(out, label, anchor, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1,
                    cv2.LINE_AA)
    return out
