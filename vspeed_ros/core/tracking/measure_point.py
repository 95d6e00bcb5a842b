"""
The image point of a blob that is mapped to the road.

The seed maps the blob centroid onto the road plane. A centroid lies above
the road (at about half the vehicle's height ``h``), so mapping it onto
z = 0 puts it beyond the vehicle by a factor ``H / (H - h)`` (camera height
``H``): every speed reads high by that factor. Three points are offered:

* ``centroid``: the seed's, mapped onto z = 0;
* ``bottom_centre``: the middle of the box's lower edge, where the nearest
  lower edge of the vehicle meets the road, mapped onto z = 0;
* ``centroid_at_height``: the centroid mapped onto the plane z = h, with h
  the vehicles' assumed centre height (``tracking.point_height_m``).

Measured (``docs/estimate.md``): on exact boxes (no flow) the bottom centre
is best (0.2-0.3 % error, centroid +10 %). Through the real flow pipeline
the motion mask spills beyond the vehicle by an amount that grows with its
image motion, so the box's bottom edge drifts with distance; the centroid is
the mask's middle and that spill cancels. On the simulator's scenes the
centroid at height gives 2 % mean error (``demo``), against 10-11 % for the
bottom centre and the centroid on the road, so it is the default.
"""

from typing import Any, Mapping

import numpy as np

#: The methods of :func:`measure_points`.
MEASURE_POINTS = ('bottom_centre', 'centroid', 'centroid_at_height')

#: The default: the centroid on the plane of the vehicles' centre height.
DEFAULT_MEASURE_POINT = 'centroid_at_height'


def measure_points(blobs: np.ndarray, method: str = DEFAULT_MEASURE_POINT
                   ) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the image point of each blob that stands for the vehicle.

    Parameters
    ----------
    blobs : numpy.ndarray
        Blob table of dtype :data:`vspeed_ros.core.formats.tables.BLOB_DTYPE`.
    method : str
        ``'bottom_centre'``: the middle of the box's lower edge,
        ``(x0 + (w - 1) / 2, y0 + h - 1/2)`` (the lower boundary of the
        lowest pixel row); ``'centroid'`` and ``'centroid_at_height'``: the
        blob centroid ``(u, v)``.

    Returns
    -------
    u, v : numpy.ndarray
        ``(N,)`` float64 pixel coordinates.

    Raises
    ------
    ValueError
        On an unknown method.

    """
    if method not in MEASURE_POINTS:
        raise ValueError(f'measure point {method!r} is not one of {", ".join(MEASURE_POINTS)}')
    if method == 'bottom_centre':
        u = blobs['x0'].astype(np.float64) + (blobs['w'].astype(np.float64) - 1.0) / 2.0
        v = blobs['y0'].astype(np.float64) + blobs['h'].astype(np.float64) - 0.5
        return u, v
    return blobs['u'].astype(np.float64), blobs['v'].astype(np.float64)


def plane_height(method: str, height: Any) -> Any:
    """
    Return the height of the road-parallel plane a measured point is mapped onto.

    Parameters
    ----------
    method : str
        A :func:`measure_points` method.
    height : float or numpy.ndarray
        Height of the point above the road (one, or one per point), metres.

    Returns
    -------
    float or numpy.ndarray
        ``height`` for ``'centroid_at_height'``, else 0 (the road plane).

    """
    if method != 'centroid_at_height':
        return 0.0
    return float(height) if np.ndim(height) == 0 else np.asarray(height, np.float64)


#: The point used when the calibration only maps the road plane.
ROAD_PLANE_FALLBACK = 'centroid'


def road_plane_fallback(values: Mapping[str, Any], heights_known: bool
                        ) -> tuple[dict, str | None]:
    """
    Replace a measure point above the road when the calibration only maps the road.

    A plane homography (ground points whose view leaves the focal length
    unobservable) maps z = 0 only; ``centroid_at_height`` with a height
    above 0 cannot be mapped. The seed's ``centroid`` on the road plane is
    used instead (measured on the ``demo`` scene: 8.5 % mean error, against
    12.1 % for ``bottom_centre``; see ``docs/estimate.md``): it reads speeds
    high by about ``H / (H - h)`` for a camera ``H`` above the road and a
    centroid ``h`` above it.

    Parameters
    ----------
    values : mapping
        Validated parameters (``tracking.measure_point``,
        ``tracking.point_height_m``).
    heights_known : bool
        True when the calibration maps points above the road (a camera
        model).

    Returns
    -------
    tuple
        ``(values, warning)``: a copy of the parameters, with the measure
        point replaced when needed, and the warning to show (None when
        nothing changed).

    """
    values = dict(values)
    method = values['tracking.measure_point']
    # tracking.point_height_m 0 is a height relative to each vehicle's
    # footprint (tracking.point_height_footprints): above the road too.
    if heights_known or method != 'centroid_at_height':
        return values, None
    height = values['tracking.point_height_m']
    where = (f'at {height:g} m' if height > 0.0
             else 'at a height relative to the vehicle footprint')
    values['tracking.measure_point'] = ROAD_PLANE_FALLBACK
    return values, (f'the calibration is a plane homography (road plane only, no focal '
                    f'length): tracking.measure_point {method} {where} cannot be '
                    f'mapped, using {ROAD_PLANE_FALLBACK} on the road plane; speeds read '
                    f'high by about H / (H - h) (camera height H, centroid height h). '
                    f'Calibrate the camera for better speeds (docs/calibration.md)')


def map_points(mapping: Any, u: np.ndarray, v: np.ndarray, method: str = DEFAULT_MEASURE_POINT,
               height: Any = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """
    Map measured image points to road coordinates.

    Parameters
    ----------
    mapping : object or None
        Anything with ``image_to_road(u, v, height=0.0) -> (x, y)`` (NaN
        where the ray misses the plane), or None for image space (the road
        position is the pixel position).
    u, v : numpy.ndarray
        Pixel coordinates from :func:`measure_points`.
    method : str
        The measure point; ``'centroid_at_height'`` maps onto z = ``height``.
    height : float or numpy.ndarray
        Height of the point above the road in metres, for
        ``'centroid_at_height'``: one for every point or ``(N,)``.

    Returns
    -------
    x, y : numpy.ndarray
        ``(N,)`` float64 road coordinates (metres, or pixels without a
        mapping).

    """
    if mapping is None:
        return np.asarray(u, np.float64).copy(), np.asarray(v, np.float64).copy()
    z = plane_height(method, height)
    if len(u) == 0:
        return np.zeros(0), np.zeros(0)
    x, y = mapping.image_to_road(np.asarray(u, np.float64), np.asarray(v, np.float64),
                                 height=z)
    return np.asarray(x, np.float64).reshape(-1), np.asarray(y, np.float64).reshape(-1)
