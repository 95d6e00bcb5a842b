"""
Vehicle kinematics and 3D shape: where a vehicle is at time t, and its boxes.

A vehicle is a few axis-aligned boxes in its own frame (x forward, y left,
z up, origin at the centre of its footprint on the road) with flat-coloured
decals (windows, wheels, lights) on their faces. Its pose in the road frame
is the lane's centre line, ``x(t)`` from :class:`~.scene.VehicleSpec`, and a
heading of 0 (forward) or pi (backward).
"""

from dataclasses import dataclass
import math

import numpy as np

from vspeed_ros.core.render.scene import RoadSpec, VehicleSpec

#: Face name -> (axis, side): the face of a box at its min (-1) or max (+1)
#: along axis 0 (x), 1 (y) or 2 (z). The bottom face is never seen from above.
FACES = {'front': (0, 1), 'rear': (0, -1), 'left': (1, 1), 'right': (1, -1), 'top': (2, 1)}

GLASS = (70, 50, 40)
TYRE = (25, 25, 25)
HEADLIGHT = (200, 240, 250)
TAILLIGHT = (30, 30, 190)


@dataclass(frozen=True)
class Box:
    """
    An axis-aligned box of a vehicle model, in the vehicle frame.

    Attributes
    ----------
    lo, hi : tuple of float
        Opposite corners ``(x, y, z)``, metres, ``lo < hi`` elementwise.
    color : tuple of int
        BGR colour of its faces.
    decals : tuple
        ``(face, (s0, s1, t0, t1), color)``: a rectangle on a face, in
        fractions of the face's two in-plane axes (the lower-numbered axis
        first), drawn over the face.

    """

    lo: tuple
    hi: tuple
    color: tuple
    decals: tuple = ()


@dataclass(frozen=True)
class VehicleState:
    """
    A vehicle's pose and speed at one instant.

    Attributes
    ----------
    x, y : float
        Road position of the footprint centre, metres.
    heading : float
        Direction of motion, radians counter-clockwise from road +x.
    speed : float
        Speed in m/s.

    """

    x: float
    y: float
    heading: float
    speed: float


def travelled(vehicle: VehicleSpec, t: float) -> tuple:
    """
    Distance travelled since ``t0`` and the speed at time ``t``.

    ``v(tau) = max(v0 + a tau, 0)`` and ``d(tau) = v0 tau + a tau^2 / 2``
    with ``tau = t - t0`` clamped to the interval where ``v > 0`` (a vehicle
    that decelerates to rest stays there; one that accelerates was at rest
    before it started).

    Parameters
    ----------
    vehicle : VehicleSpec
        The vehicle.
    t : float
        Time in seconds.

    Returns
    -------
    tuple of float
        ``(d, v)``: signed distance along the direction of travel (m) and
        speed (m/s).

    """
    v0, a = vehicle.speed_mps, vehicle.accel_mps2
    tau = t - vehicle.t0
    if a < 0.0:
        tau = min(tau, v0 / -a)
    elif a > 0.0:
        tau = max(tau, -v0 / a)
    return v0 * tau + 0.5 * a * tau * tau, max(v0 + a * tau, 0.0)


def vehicle_state(vehicle: VehicleSpec, road: RoadSpec, t: float) -> VehicleState:
    """
    Pose and speed of a vehicle at time ``t``.

    Parameters
    ----------
    vehicle : VehicleSpec
        The vehicle.
    road : RoadSpec
        The road (for the lane centre).
    t : float
        Time in seconds.

    Returns
    -------
    VehicleState
        Footprint centre, heading and speed.

    """
    d, v = travelled(vehicle, t)
    y = road.lane_center(vehicle.direction, vehicle.lane) + vehicle.y_offset
    heading = 0.0 if vehicle.direction == 'forward' else math.pi
    return VehicleState(x=vehicle.x0 + vehicle.sign * d, y=y, heading=heading, speed=v)


def vehicle_boxes(vehicle: VehicleSpec) -> tuple:
    """
    Build the boxes (with decals) of a vehicle of its kind and size.

    Parameters
    ----------
    vehicle : VehicleSpec
        The vehicle (``kind``, ``size``, ``color``).

    Returns
    -------
    tuple of Box
        Boxes in the vehicle frame.

    """
    length, width, height = vehicle.size
    hl, hw = 0.5 * length, 0.5 * width
    body = tuple(vehicle.color)
    wheels = (('left', (0.12, 0.28, 0.0, 0.45), TYRE), ('left', (0.72, 0.88, 0.0, 0.45), TYRE),
              ('right', (0.12, 0.28, 0.0, 0.45), TYRE),
              ('right', (0.72, 0.88, 0.0, 0.45), TYRE))
    lights = (('front', (0.08, 0.25, 0.55, 0.8), HEADLIGHT),
              ('front', (0.75, 0.92, 0.55, 0.8), HEADLIGHT),
              ('rear', (0.08, 0.22, 0.55, 0.8), TAILLIGHT),
              ('rear', (0.78, 0.92, 0.55, 0.8), TAILLIGHT))
    if vehicle.kind == 'truck':
        cab_x = hl - 0.2 * length
        cab = Box((cab_x, -hw, 0.0), (hl, hw, 0.8 * height), body,
                  (('front', (0.1, 0.9, 0.55, 0.9), GLASS),
                   ('left', (0.35, 0.95, 0.55, 0.9), GLASS),
                   ('right', (0.05, 0.65, 0.55, 0.9), GLASS),
                   ('front', (0.08, 0.22, 0.12, 0.25), HEADLIGHT),
                   ('front', (0.78, 0.92, 0.12, 0.25), HEADLIGHT),
                   ('left', (0.2, 0.55, 0.0, 0.28), TYRE),
                   ('right', (0.45, 0.8, 0.0, 0.28), TYRE)))
        cargo = Box((-hl, -hw, 0.0), (cab_x - 0.02 * length, hw, height), (215, 215, 210),
                    (('left', (0.05, 0.2, 0.0, 0.22), TYRE),
                     ('left', (0.22, 0.37, 0.0, 0.22), TYRE),
                     ('right', (0.63, 0.78, 0.0, 0.22), TYRE),
                     ('right', (0.8, 0.95, 0.0, 0.22), TYRE),
                     ('left', (0.0, 1.0, 0.45, 0.55), body),
                     ('right', (0.0, 1.0, 0.45, 0.55), body),
                     ('rear', (0.1, 0.3, 0.1, 0.2), TAILLIGHT),
                     ('rear', (0.7, 0.9, 0.1, 0.2), TAILLIGHT)))
        return (cab, cargo)
    if vehicle.kind == 'motorbike':
        # A narrow bike (wheels, tank, seat: 45 % of the width, 65 % of the
        # height) and a rider over its middle (the full width and height).
        bike_w, rider_lo, rider_hi = 0.225 * width, -0.3 * length, 0.1 * length
        bike = Box((-hl, -bike_w, 0.0), (hl, bike_w, 0.65 * height), TYRE,
                   (('left', (0.3, 0.75, 0.45, 0.95), body),
                    ('right', (0.25, 0.7, 0.45, 0.95), body),
                    ('top', (0.3, 0.75, 0.0, 1.0), body),
                    ('front', (0.2, 0.8, 0.65, 0.9), HEADLIGHT),
                    ('rear', (0.2, 0.8, 0.65, 0.9), TAILLIGHT)))
        rider = Box((rider_lo, -hw, 0.55 * height), (rider_hi, hw, height), (60, 60, 70),
                    (('top', (0.2, 0.8, 0.3, 0.7), body),
                     ('front', (0.3, 0.7, 0.7, 1.0), GLASS)))
        return (bike, rider)
    if vehicle.kind == 'van':
        split, cabin_lo, cabin_hi, cabin_w = 0.5, -hl, hl - 0.18 * length, 0.47 * width
    else:
        split, cabin_lo, cabin_hi, cabin_w = 0.55, -0.3 * length, 0.2 * length, 0.44 * width
    # A darker trim line along the sides, at 60-68 % of the body height.
    trim_color = tuple(int(0.6 * c) for c in body)
    trim = (('left', (0.02, 0.98, 0.6, 0.68), trim_color),
            ('right', (0.02, 0.98, 0.6, 0.68), trim_color))
    lower = Box((-hl, -hw, 0.0), (hl, hw, split * height), body, trim + wheels + lights)
    # Windows on the cabin: front and rear screens, side windows with a pillar.
    upper = Box((cabin_lo, -cabin_w, split * height), (cabin_hi, cabin_w, height), body,
                (('front', (0.08, 0.92, 0.08, 0.85), GLASS),
                 ('rear', (0.1, 0.9, 0.15, 0.85), GLASS),
                 ('left', (0.06, 0.47, 0.1, 0.85), GLASS),
                 ('left', (0.53, 0.94, 0.1, 0.85), GLASS),
                 ('right', (0.06, 0.47, 0.1, 0.85), GLASS),
                 ('right', (0.53, 0.94, 0.1, 0.85), GLASS)))
    return (lower, upper)


def box_corners(box: Box) -> np.ndarray:
    """
    Return the eight corners of a box, in the vehicle frame.

    Parameters
    ----------
    box : Box
        The box.

    Returns
    -------
    numpy.ndarray
        ``(8, 3)`` corners; corner ``i`` takes ``hi`` on axis ``k`` where bit
        ``k`` of ``i`` is set.

    """
    lo, hi = np.asarray(box.lo, dtype=np.float64), np.asarray(box.hi, dtype=np.float64)
    bits = (np.arange(8)[:, None] >> np.arange(3)[None, :]) & 1
    return np.where(bits == 1, hi, lo)


def face_quad(box: Box, face: str, rect: tuple = (0.0, 1.0, 0.0, 1.0)) -> np.ndarray:
    """
    Corners of a rectangle on a face of a box, in the vehicle frame.

    Parameters
    ----------
    box : Box
        The box.
    face : str
        A key of :data:`FACES`.
    rect : tuple of float
        ``(s0, s1, t0, t1)`` fractions along the face's two in-plane axes
        (the lower-numbered axis is ``s``); the default is the whole face.

    Returns
    -------
    numpy.ndarray
        ``(4, 3)`` corners in order around the rectangle.

    """
    axis, side = FACES[face]
    lo, hi = np.asarray(box.lo, dtype=np.float64), np.asarray(box.hi, dtype=np.float64)
    a, b = [k for k in range(3) if k != axis]
    s0, s1, t0, t1 = rect
    quad = np.empty((4, 3))
    quad[:, axis] = hi[axis] if side > 0 else lo[axis]
    for row, (s, t) in enumerate(((s0, t0), (s1, t0), (s1, t1), (s0, t1))):
        quad[row, a] = lo[a] + s * (hi[a] - lo[a])
        quad[row, b] = lo[b] + t * (hi[b] - lo[b])
    return quad


def face_normal(face: str) -> np.ndarray:
    """
    Outward unit normal of a face, in the vehicle frame.

    Parameters
    ----------
    face : str
        A key of :data:`FACES`.

    Returns
    -------
    numpy.ndarray
        ``(3,)`` normal.

    """
    axis, side = FACES[face]
    normal = np.zeros(3)
    normal[axis] = side
    return normal


def to_road(points: np.ndarray, state: VehicleState) -> np.ndarray:
    """
    Vehicle-frame points to the road frame: ``X = Rz(heading) p + (x, y, 0)``.

    Parameters
    ----------
    points : numpy.ndarray
        ``(N, 3)`` points in the vehicle frame.
    state : VehicleState
        The vehicle's pose.

    Returns
    -------
    numpy.ndarray
        ``(N, 3)`` road points.

    """
    c, s = math.cos(state.heading), math.sin(state.heading)
    out = np.empty_like(points)
    out[:, 0] = c * points[:, 0] - s * points[:, 1] + state.x
    out[:, 1] = s * points[:, 0] + c * points[:, 1] + state.y
    out[:, 2] = points[:, 2]
    return out


def rotate_to_road(vectors: np.ndarray, state: VehicleState) -> np.ndarray:
    """
    Rotate vehicle-frame directions into the road frame.

    Parameters
    ----------
    vectors : numpy.ndarray
        ``(..., 3)`` directions.
    state : VehicleState
        The vehicle's pose (only its heading is used).

    Returns
    -------
    numpy.ndarray
        Rotated directions, same shape.

    """
    c, s = math.cos(state.heading), math.sin(state.heading)
    out = np.array(vectors, dtype=np.float64)
    x, y = out[..., 0].copy(), out[..., 1].copy()
    out[..., 0] = c * x - s * y
    out[..., 1] = s * x + c * y
    return out
