"""
RViz markers of the live vehicles: boxes on the road plane, trajectories, speed labels.

Built from the vehicle table (:data:`vspeed_ros.core.formats.tables.VEHICLE_DTYPE`)
of each frame. Three namespaces, the marker id being the track id:
``boxes`` (a CUBE standing on the road plane z = 0, turned to the heading),
``trajectories`` (a LINE_STRIP of the track's past road positions) and
``labels`` (TEXT_VIEW_FACING ``#id  speed km/h``). A track that is no longer
live gets DELETE actions for its three markers, so RViz never shows ghosts.
"""

import math
from typing import Any

from geometry_msgs.msg import Point
import numpy as np
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

# Default box of a car, metres (length along the heading, width, height).
CAR_SIZE_M = (4.5, 1.8, 1.5)
# A speed of 0 is drawn blue, SPEED_FOR_RED_MPS and above red.
SPEED_FOR_RED_MPS = 30.0


def speed_colour(speed: float, alpha: float = 0.8) -> ColorRGBA:
    """
    Return a blue-to-red colour for a speed.

    Parameters
    ----------
    speed : float
        Speed in m/s.
    alpha : float
        Opacity.

    Returns
    -------
    std_msgs.msg.ColorRGBA
        ``r = s, b = 1 - s`` with ``s = clip(speed / 30 m/s, 0, 1)``.

    """
    s = float(np.clip(speed / SPEED_FOR_RED_MPS, 0.0, 1.0)) if math.isfinite(speed) else 0.0
    return ColorRGBA(r=s, g=0.2, b=1.0 - s, a=alpha)


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """
    Return the quaternion of a rotation by ``yaw`` about +z.

    Parameters
    ----------
    yaw : float
        Angle in radians, counter-clockwise from +x (REP-103).

    Returns
    -------
    tuple of float
        ``(x, y, z, w) = (0, 0, sin(yaw / 2), cos(yaw / 2))``.

    """
    yaw = float(yaw) if math.isfinite(yaw) else 0.0
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


class VehicleMarkers:
    """
    Turn each frame's vehicle table into a ``MarkerArray``, keeping trajectories.

    Parameters
    ----------
    max_points : int
        Longest trajectory strip kept per track (oldest points dropped).
    size_m : tuple of float
        Box length, width and height in road units.
    kmh : bool
        Label speeds in km/h (road metres) or in the table's unit per second.

    """

    def __init__(self, max_points: int = 200, size_m: tuple[float, float, float] = CAR_SIZE_M,
                 kmh: bool = True) -> None:
        if max_points < 2:
            raise ValueError(f'max_points must be at least 2, got {max_points}')
        self.max_points = int(max_points)
        self.size = size_m
        self.kmh = kmh
        self.trajectories: dict[int, list[tuple[float, float]]] = {}

    def build(self, vehicles: np.ndarray, header: Any) -> MarkerArray:
        """
        Return the markers of one frame.

        Parameters
        ----------
        vehicles : numpy.ndarray
            Vehicle table of the frame (``VEHICLE_DTYPE``), one row per live
            track.
        header : std_msgs.msg.Header
            Stamp and frame of the image; every marker carries it.

        Returns
        -------
        visualization_msgs.msg.MarkerArray
            A box, a trajectory and a label per vehicle, then DELETE actions
            for the tracks that are gone.

        """
        array = MarkerArray()
        live = set()
        for row in vehicles:
            track_id = int(row['id'])
            live.add(track_id)
            x, y = float(row['x']), float(row['y'])
            points = self.trajectories.setdefault(track_id, [])
            points.append((x, y))
            del points[:-self.max_points]
            array.markers.extend(self._vehicle_markers(row, points, header))
        for track_id in sorted(set(self.trajectories) - live):
            del self.trajectories[track_id]
            for ns in ('boxes', 'trajectories', 'labels'):
                array.markers.append(Marker(header=header, ns=ns, id=track_id,
                                            action=Marker.DELETE))
        return array

    def _vehicle_markers(self, row: np.void, points: list[tuple[float, float]],
                         header: Any) -> list[Marker]:
        """
        Return the box, trajectory and label of one vehicle.

        Parameters
        ----------
        row : numpy.void
            Its row of the vehicle table.
        points : list of tuple
            Its road positions so far.
        header : std_msgs.msg.Header
            Header of the frame.

        Returns
        -------
        list of visualization_msgs.msg.Marker
            Three markers, id = track id.

        """
        track_id = int(row['id'])
        speed = float(row['speed'])
        colour = speed_colour(speed)
        length, width, height = self.size
        box = Marker(header=header, ns='boxes', id=track_id, type=Marker.CUBE,
                     action=Marker.ADD, color=colour)
        # The box stands on the road plane: its centre is half its height above z = 0.
        box.pose.position.x, box.pose.position.y = float(row['x']), float(row['y'])
        box.pose.position.z = height / 2.0
        q = yaw_quaternion(float(row['heading']))
        box.pose.orientation.x, box.pose.orientation.y = q[0], q[1]
        box.pose.orientation.z, box.pose.orientation.w = q[2], q[3]
        box.scale.x, box.scale.y, box.scale.z = length, width, height
        strip = Marker(header=header, ns='trajectories', id=track_id, type=Marker.LINE_STRIP,
                       action=Marker.ADD, color=colour)
        strip.pose.orientation.w = 1.0
        strip.scale.x = 0.2
        strip.points = [Point(x=px, y=py, z=0.05) for px, py in points]
        label = Marker(header=header, ns='labels', id=track_id, type=Marker.TEXT_VIEW_FACING,
                       action=Marker.ADD, color=ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0))
        label.pose.position.x, label.pose.position.y = float(row['x']), float(row['y'])
        label.pose.position.z = height + 1.0
        label.pose.orientation.w = 1.0
        label.scale.z = 1.0
        shown = speed * 3.6 if self.kmh else speed
        label.text = f'#{track_id} {shown:.1f} {"km/h" if self.kmh else "/s"}'
        return [box, strip, label]
