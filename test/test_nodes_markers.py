"""RViz markers from the vehicle table: boxes, trajectories, labels, deletions."""

import math

import numpy as np
import pytest
from std_msgs.msg import Header
from visualization_msgs.msg import Marker

from vspeed_ros.core.formats.tables import VEHICLE_DTYPE
from vspeed_ros.ros.markers import speed_colour, VehicleMarkers, yaw_quaternion


def table(rows):
    """Return a vehicle table of ``(id, x, y, speed, heading)`` rows."""
    out = np.zeros(len(rows), VEHICLE_DTYPE)
    for i, (track_id, x, y, speed, heading) in enumerate(rows):
        out[i]['id'], out[i]['x'], out[i]['y'] = track_id, x, y
        out[i]['speed'], out[i]['heading'] = speed, heading
    return out


def by_key(array):
    """Index markers by (namespace, id)."""
    return {(m.ns, m.id): m for m in array.markers}


def test_box_label_and_trajectory_per_vehicle():
    header = Header(frame_id='road')
    markers = VehicleMarkers(kmh=True)
    markers.build(table([(3, 1.0, 2.0, 10.0, math.pi / 2)]), header)
    array = markers.build(table([(3, 1.5, 4.0, 10.0, math.pi / 2)]), header)
    got = by_key(array)
    assert set(got) == {('boxes', 3), ('trajectories', 3), ('labels', 3)}
    box = got[('boxes', 3)]
    assert box.type == Marker.CUBE and box.header.frame_id == 'road'
    assert (box.pose.position.x, box.pose.position.y) == (1.5, 4.0)
    # Standing on the road plane z = 0, turned by the heading about +z.
    assert box.pose.position.z == pytest.approx(box.scale.z / 2)
    assert box.pose.orientation.z == pytest.approx(math.sin(math.pi / 4))
    assert box.pose.orientation.w == pytest.approx(math.cos(math.pi / 4))
    strip = got[('trajectories', 3)]
    assert [(p.x, p.y) for p in strip.points] == [(1.0, 2.0), (1.5, 4.0)]
    assert got[('labels', 3)].text == '#3 36.0 km/h'


def test_gone_tracks_are_deleted():
    markers = VehicleMarkers()
    markers.build(table([(1, 0, 0, 5, 0), (2, 5, 0, 5, 0)]), Header())
    array = markers.build(table([(2, 6, 0, 5, 0)]), Header())
    deleted = {(m.ns, m.id) for m in array.markers if m.action == Marker.DELETE}
    assert deleted == {('boxes', 1), ('trajectories', 1), ('labels', 1)}
    assert set(markers.trajectories) == {2}


def test_trajectory_is_bounded():
    markers = VehicleMarkers(max_points=3)
    for k in range(6):
        array = markers.build(table([(7, float(k), 0.0, 1.0, 0.0)]), Header())
    strip = by_key(array)[('trajectories', 7)]
    assert [p.x for p in strip.points] == [3.0, 4.0, 5.0]
    with pytest.raises(ValueError, match='max_points'):
        VehicleMarkers(max_points=1)


def test_colour_and_quaternion():
    assert (speed_colour(0.0).r, speed_colour(0.0).b) == (0.0, 1.0)
    assert (speed_colour(45.0).r, speed_colour(45.0).b) == (1.0, 0.0)
    assert speed_colour(float('nan')).r == 0.0
    assert yaw_quaternion(0.0) == (0.0, 0.0, 0.0, 1.0)
    assert yaw_quaternion(math.pi)[2] == pytest.approx(1.0)
