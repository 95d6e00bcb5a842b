"""
Synthetic blob sequences with exact truth, for the tracking and speed tests.

Vehicles are 3D boxes moving on the road plane under a known pinhole camera;
each frame, a vehicle's blob is the image bounding box of its 8 projected
corners (clipped to the image, ``clipped = 1`` then) and its centroid the
projection of the box centre. No flow is computed: these tests exercise the
tracker and the speed estimates alone, with positions known exactly.
"""

from dataclasses import dataclass
import math

import numpy as np

from vspeed_ros.core.camera.camera import CameraModel
from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.core.tracking.tracking import merge_blobs

WIDTH, HEIGHT = 640, 480
K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])


def road_camera() -> CameraModel:
    """
    Return the test camera: 8 m up, behind the road, looking along +y.

    Returns
    -------
    CameraModel
        640x480, f = 500 px; the road from y = 0 to about y = 60 m is in view.

    """
    return CameraModel.looking_at([0.0, -10.0, 8.0], [0.0, 15.0, 0.0], K, WIDTH, HEIGHT)


@dataclass
class Car:
    """
    A box vehicle: start point, heading, speed and acceleration.

    Attributes
    ----------
    x0, y0 : float
        Road position of the box's ground centre at ``t = 0``, metres.
    heading_deg : float
        Direction of motion, degrees counter-clockwise from +x.
    speed : float
        Speed at ``t = 0``, m/s.
    accel : float
        Constant acceleration along the heading, m/s^2.
    length, width, height : float
        Box size in metres.
    t_start : float
        Time it appears (before that it produces no blob).

    """

    x0: float
    y0: float
    heading_deg: float
    speed: float
    accel: float = 0.0
    length: float = 4.4
    width: float = 1.8
    height: float = 1.5
    t_start: float = 0.0

    def position(self, t: float) -> tuple[float, float]:
        """
        Return the ground centre at time ``t``.

        Parameters
        ----------
        t : float
            Seconds.

        Returns
        -------
        tuple of float
            ``(x, y)`` metres.

        """
        tau = max(t - self.t_start, 0.0)
        s = self.speed * tau + 0.5 * self.accel * tau ** 2
        h = math.radians(self.heading_deg)
        return self.x0 + s * math.cos(h), self.y0 + s * math.sin(h)

    def corners(self, t: float) -> np.ndarray:
        """
        Return the 8 box corners at time ``t``.

        Parameters
        ----------
        t : float
            Seconds.

        Returns
        -------
        numpy.ndarray
            ``(8, 3)`` road points.

        """
        x, y = self.position(t)
        h = math.radians(self.heading_deg)
        along = np.array([math.cos(h), math.sin(h)])
        across = np.array([-math.sin(h), math.cos(h)])
        pts = []
        for a in (-0.5, 0.5):
            for b in (-0.5, 0.5):
                for z in (0.0, self.height):
                    p = np.array([x, y]) + a * self.length * along + b * self.width * across
                    pts.append((p[0], p[1], z))
        return np.array(pts)


def blob_of(camera: CameraModel, car: Car, t: float) -> np.ndarray | None:
    """
    Return a car's blob at time ``t``, or None when it is out of view.

    Parameters
    ----------
    camera : CameraModel
        The camera.
    car : Car
        The vehicle.
    t : float
        Seconds.

    Returns
    -------
    numpy.ndarray or None
        One row of :data:`BLOB_DTYPE`.

    """
    if t < car.t_start:
        return None
    c = car.corners(t)
    u, v = camera.road_to_image(c[:, 0], c[:, 1], c[:, 2])
    u0, u1 = float(np.min(u)), float(np.max(u))
    v0, v1 = float(np.min(v)), float(np.max(v))
    # Pixel box x0..x0+w-1: the pixels whose centres (integer coordinates,
    # BLOB_DTYPE's convention) the silhouette covers.
    x0, x1 = math.ceil(u0), math.floor(u1)
    y0, y1 = math.ceil(v0), math.floor(v1)
    cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, WIDTH - 1), min(y1, HEIGHT - 1)
    if cx1 - cx0 < 2 or cy1 - cy0 < 2:
        return None
    row = np.zeros(1, BLOB_DTYPE)
    cx, cy = car.position(t)
    uc, vc = camera.road_to_image(cx, cy, car.height / 2.0)
    row['u'], row['v'] = np.clip(uc, cx0, cx1), np.clip(vc, cy0, cy1)
    row['x0'], row['y0'] = cx0, cy0
    row['w'], row['h'] = cx1 - cx0 + 1, cy1 - cy0 + 1
    row['area'] = 0.8 * row['w'] * row['h']
    row['clipped'] = int((cx0, cy0, cx1, cy1) != (x0, y0, x1, y1)
                         or cx0 == 0 or cy0 == 0 or cx1 == WIDTH - 1 or cy1 == HEIGHT - 1)
    return row


def blob_frames(cars: list[Car], fps: float, n_frames: int,
                camera: CameraModel | None = None) -> list[tuple[float, np.ndarray]]:
    """
    Return ``(stamp, blobs)`` for each frame of a scene.

    Parameters
    ----------
    cars : list of Car
        The vehicles.
    fps : float
        Frame rate.
    n_frames : int
        Number of frames.
    camera : CameraModel, optional
        Default :func:`road_camera`.

    Returns
    -------
    list of tuple
        Stamp ``i / fps`` and the blob table of frame ``i``.

    """
    camera = camera or road_camera()
    frames = []
    for i in range(n_frames):
        t = i / fps
        rows = [b for b in (blob_of(camera, car, t) for car in cars) if b is not None]
        blobs = np.concatenate(rows) if rows else np.zeros(0, BLOB_DTYPE)
        frames.append((t, blobs))
    return frames


def merge_touching(blobs: np.ndarray) -> np.ndarray:
    """
    Merge blobs whose boxes overlap, as one connected motion region would.

    Parameters
    ----------
    blobs : numpy.ndarray
        A frame's blobs.

    Returns
    -------
    numpy.ndarray
        The blobs with every overlapping group replaced by one blob.

    """
    groups = [[i] for i in range(len(blobs))]
    merged = True
    while merged:
        merged = False
        for a in range(len(groups)):
            for b in range(a + 1, len(groups)):
                ba, bb = merge_blobs(blobs[groups[a]]), merge_blobs(blobs[groups[b]])
                if (ba['x0'][0] < bb['x0'][0] + bb['w'][0]
                        and bb['x0'][0] < ba['x0'][0] + ba['w'][0]
                        and ba['y0'][0] < bb['y0'][0] + bb['h'][0]
                        and bb['y0'][0] < ba['y0'][0] + ba['h'][0]):
                    groups[a] += groups.pop(b)
                    merged = True
                    break
            if merged:
                break
    if not groups:
        return blobs
    return np.concatenate([merge_blobs(blobs[g]) for g in groups])


def split_in_two(blob: np.ndarray, gap: int = 2) -> np.ndarray:
    """
    Split a blob into a top and a bottom part (a vehicle's uniform middle missed).

    Parameters
    ----------
    blob : numpy.ndarray
        One blob row (length-1 table).
    gap : int
        Rows of the box left out between the parts.

    Returns
    -------
    numpy.ndarray
        Two blobs covering the box less the gap.

    """
    top, bottom = blob.copy(), blob.copy()
    h = int(blob['h'][0])
    top_h = (h - gap) // 2
    top['h'] = top_h
    top['v'] = blob['y0'] + top_h / 2.0
    bottom['y0'] = blob['y0'] + top_h + gap
    bottom['h'] = h - top_h - gap
    bottom['v'] = bottom['y0'] + bottom['h'] / 2.0
    top['area'] = 0.8 * top['w'] * top['h']
    bottom['area'] = 0.8 * bottom['w'] * bottom['h']
    return np.concatenate([top, bottom])


def box_blob(x0: float, y0: float, w: float, h: float, clipped: bool = False) -> np.ndarray:
    """
    Return one blob row for an image box, its centroid at the box centre.

    Parameters
    ----------
    x0, y0, w, h : float
        The box, pixels.
    clipped : bool
        The blob's ``clipped`` flag.

    Returns
    -------
    numpy.ndarray
        A :data:`BLOB_DTYPE` table of one row.

    """
    row = np.zeros(1, BLOB_DTYPE)
    row['x0'], row['y0'], row['w'], row['h'] = x0, y0, w, h
    row['u'], row['v'] = x0 + (w - 1) / 2.0, y0 + (h - 1) / 2.0
    row['area'] = w * h
    row['clipped'] = int(clipped)
    return row


def centred_blob(u: float, v: float = 60.0) -> np.ndarray:
    """
    Return one 20x10 blob row centred on ``(u, v)``.

    Parameters
    ----------
    u, v : float
        The centroid, pixels.

    Returns
    -------
    numpy.ndarray
        A :data:`BLOB_DTYPE` table of one row.

    """
    return box_blob(u - 9.5, v - 4.5, 20, 10)


def with_gap(frames: list[tuple[float, np.ndarray]], start: int,
             stop: int) -> list[tuple[float, np.ndarray]]:
    """
    Drop every blob of the frames ``start`` to ``stop - 1`` (the stamps stay).

    Parameters
    ----------
    frames : list of (float, numpy.ndarray)
        ``(stamp, blobs)`` per frame, as :func:`blob_frames` returns.
    start, stop : int
        Frame indices of the gap, ``stop`` excluded.

    Returns
    -------
    list of (float, numpy.ndarray)
        The frames, empty blob tables in the gap.

    """
    return [(t, np.zeros(0, BLOB_DTYPE)) if start <= i < stop else (t, b)
            for i, (t, b) in enumerate(frames)]
