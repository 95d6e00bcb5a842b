"""
Row layouts shared by the core, the reports and the ROS codec.

A blob table (one row per moving region of a frame) and a vehicle table (one
row per live track) are numpy structured arrays with these dtypes. The ROS
codec turns them into ``sensor_msgs/PointCloud2`` with one point per row and
one ``PointField`` per field, in this order, so the layouts live here once.
"""

import numpy as np

#: One row per blob. Pixel coordinates, origin at the top-left pixel centre.
#: ``u, v`` centroid; ``x0, y0, w, h`` bounding box (x0, y0 top-left corner,
#: inclusive, in pixels); ``area`` in pixels; ``flow_u, flow_v`` mean flow
#: inside the blob in px/frame; ``clipped`` is 1 when the blob touches the
#: image border or the region-of-interest boundary (tracked, not measured).
BLOB_DTYPE = np.dtype([
    ('u', np.float32), ('v', np.float32),
    ('x0', np.float32), ('y0', np.float32),
    ('w', np.float32), ('h', np.float32),
    ('area', np.float32),
    ('flow_u', np.float32), ('flow_v', np.float32),
    ('clipped', np.uint8),
])

#: One row per live track. ``x, y, z`` road position of the measured point in
#: metres (REP-103 road frame, z up, road plane z = 0) or pixels when no
#: calibration is given; ``vx, vy`` velocity (a least-squares line fit of the
#: last second of measured positions, the Kalman filter's until it holds five
#: measured frames) and ``speed`` its norm in m/s (px/s without calibration);
#: ``heading`` direction of motion in
#: radians counter-clockwise from +x; ``id`` stable track id; ``u, v`` tracked
#: image point; ``age`` seconds since the track was born; ``distance`` path
#: length travelled so far; ``measured`` 1 when this frame counts for speed;
#: ``speed_sigma`` (m/s, px/s without calibration) and ``heading_sigma``
#: (radians) the standard deviations of ``speed`` and ``heading``; ``stable`` 1
#: once ``speed_sigma`` is under ``tracking.stable_sigma`` of the speed (read
#: the speed when it is 1). ``vx, vy`` come from a line fit of the last second
#: of measured positions (:mod:`vspeed_ros.core.tracking.live_speed`).
VEHICLE_DTYPE = np.dtype([
    ('x', np.float32), ('y', np.float32), ('z', np.float32),
    ('vx', np.float32), ('vy', np.float32),
    ('speed', np.float32), ('heading', np.float32),
    ('id', np.uint32),
    ('u', np.float32), ('v', np.float32),
    ('age', np.float32), ('distance', np.float32),
    ('measured', np.uint8),
    ('speed_sigma', np.float32), ('heading_sigma', np.float32),
    ('stable', np.uint8),
])


def empty_blobs() -> np.ndarray:
    """
    Return an empty blob table.

    Returns
    -------
    numpy.ndarray
        Structured array of dtype :data:`BLOB_DTYPE` and length 0.

    """
    return np.zeros(0, dtype=BLOB_DTYPE)


def empty_vehicles() -> np.ndarray:
    """
    Return an empty vehicle table.

    Returns
    -------
    numpy.ndarray
        Structured array of dtype :data:`VEHICLE_DTYPE` and length 0.

    """
    return np.zeros(0, dtype=VEHICLE_DTYPE)
