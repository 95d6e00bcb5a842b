"""
A vehicle's speed and heading over the part of its track that is measured well.

Two estimates are made from the measured road positions ``p_i = (x_i, y_i)``
at stamps ``t_i`` (frames where the blob is whole: not clipped by the image
border or the region of interest, not merged with another vehicle, not
coasting):

* ``path``, the seed's equations 5.3-5.7: the summed distance between
  successive positions, ``D = sum |p_{i+1} - p_i|`` (already scaled by the
  calibration's ctod), over the elapsed time ``T = t_last - t_first``,
  ``speed = D / T``;
* ``fit``: a robust straight-line fit of each coordinate against time,
  ``x(t) = x0 + vx t`` and ``y(t) = y0 + vy t`` with the Theil-Sen estimator
  (:func:`scipy.stats.theilslopes`, the median of pairwise slopes), speed
  ``|(vx, vy)|``. For a vehicle that accelerates uniformly the median pairwise
  slope is the mean velocity, so both estimates agree on the average speed;
  the fit is far less sensitive to position noise (which inflates ``D``) and
  to a single outlier.

``auto`` takes the fit unless the track turns: when the headings of robust
fits to its first and second halves differ by more than :data:`TURN_DEG`
(a line under-reads a curved path), it takes the path estimate. Position
noise does not trigger it, as it would a chord / path ratio.
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy.stats import theilslopes

#: Heading change between the halves of a track above which ``auto`` takes
#: the path estimate, degrees.
TURN_DEG = 10.0

#: Standard normal quantile of a two-sided 95 % interval.
INTERVAL_Z = 1.959964

#: The methods of :func:`vehicle_speed`.
SPEED_METHODS = ('auto', 'fit', 'path')


@dataclass(frozen=True)
class SpeedEstimate:
    """
    Speed of one vehicle over its well-measured span.

    Attributes
    ----------
    speed : float
        The chosen estimate (m/s, or px/s in image space); NaN when the
        span is too short.
    speed_path : float
        The seed's distance / time.
    speed_fit : float
        The Theil-Sen line fit's speed.
    method : str
        ``'fit'`` or ``'path'``: which one :attr:`speed` is; ``'none'`` when
        there is no speed.
    heading : float
        Direction of motion in radians counter-clockwise from +x (of the fit
        velocity, or of the chord for ``path``); NaN without a speed.
    distance : float
        Path length over the span (the seed's ``D``).
    duration : float
        Elapsed time of the span in seconds.
    n_measured : int
        Number of well-measured frames used.
    first_stamp, last_stamp : float
        Stamps bounding the span (NaN when empty).
    interval : tuple of float
        95 % interval ``(low, high)`` of :attr:`speed` (NaN without a speed),
        from the Theil-Sen slopes' 95 % intervals (:data:`INTERVAL_Z`).

    """

    speed: float
    speed_path: float
    speed_fit: float
    method: str
    heading: float
    distance: float
    duration: float
    n_measured: int
    first_stamp: float
    last_stamp: float
    interval: tuple = (float('nan'), float('nan'))


def vehicle_speed(t: np.ndarray, x: np.ndarray, y: np.ndarray, measured: np.ndarray, *,
                  method: str = 'auto', min_frames: int = 5,
                  min_duration_s: float = 0.2) -> SpeedEstimate:
    """
    Estimate a vehicle's speed and heading from its track.

    Parameters
    ----------
    t : numpy.ndarray
        ``(N,)`` stamps in seconds, strictly increasing.
    x, y : numpy.ndarray
        ``(N,)`` measured road positions.
    measured : numpy.ndarray
        ``(N,)`` bool, True where the frame counts for the speed.
    method : str
        ``'auto'``, ``'fit'`` or ``'path'`` (see the module notes).
    min_frames : int
        Fewest measured frames for a speed (at least 2).
    min_duration_s : float
        Shortest measured span in seconds for a speed.

    Returns
    -------
    SpeedEstimate
        NaN speeds (and ``method='none'``) when the span is too short.

    Raises
    ------
    ValueError
        On an unknown method, arrays of different lengths or stamps that do
        not increase.

    """
    if method not in SPEED_METHODS:
        raise ValueError(f'speed method {method!r} is not one of {", ".join(SPEED_METHODS)}')
    t = np.asarray(t, np.float64)
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    measured = np.asarray(measured, bool)
    if not (t.shape == x.shape == y.shape == measured.shape) or t.ndim != 1:
        raise ValueError(f'vehicle_speed: t, x, y, measured must be (N,) arrays of one length, '
                         f'got {t.shape}, {x.shape}, {y.shape}, {measured.shape}')
    if np.any(np.diff(t) <= 0):
        raise ValueError('vehicle_speed: stamps must increase strictly')
    keep = measured & np.isfinite(x) & np.isfinite(y)
    t, x, y = t[keep], x[keep], y[keep]
    n = len(t)
    nan = float('nan')
    if n == 0:
        return SpeedEstimate(nan, nan, nan, 'none', nan, 0.0, 0.0, 0, nan, nan)
    duration = float(t[-1] - t[0])
    # The seed's D = sum |p_{i+1} - p_i| (eq. 5.3-5.6).
    distance = float(np.sum(np.hypot(np.diff(x), np.diff(y))))
    if n < max(2, min_frames) or duration < max(min_duration_s, 1e-9):
        return SpeedEstimate(nan, nan, nan, 'none', nan, distance, duration, n,
                             float(t[0]), float(t[-1]))
    # Seed eq. 5.7: speed = D / T.
    speed_path = distance / duration
    # Theil-Sen: v = median over i < j of (p_j - p_i) / (t_j - t_i).
    fit_x, fit_y = theilslopes(x, t), theilslopes(y, t)
    vx, vy = float(fit_x.slope), float(fit_y.slope)
    speed_fit = math.hypot(vx, vy)
    # 95 % interval: each slope's interval as +-1.96 sigma, then to first order
    # sigma_speed^2 = (vx sigma_x)^2 + (vy sigma_y)^2 / |v|^2.
    sx = (fit_x.high_slope - fit_x.low_slope) / (2.0 * INTERVAL_Z)
    sy = (fit_y.high_slope - fit_y.low_slope) / (2.0 * INTERVAL_Z)
    sigma = (math.hypot(vx * sx, vy * sy) / speed_fit if speed_fit > 0.0
             else math.hypot(sx, sy))
    chosen = method if method != 'auto' else ('path' if _turns(t, x, y) else 'fit')
    if chosen == 'fit':
        speed, heading = speed_fit, math.atan2(vy, vx)
    else:
        speed, heading = speed_path, math.atan2(y[-1] - y[0], x[-1] - x[0])
    interval = (max(float(speed) - INTERVAL_Z * sigma, 0.0), float(speed) + INTERVAL_Z * sigma)
    return SpeedEstimate(float(speed), float(speed_path), float(speed_fit), chosen,
                         float(heading), distance, duration, n, float(t[0]), float(t[-1]),
                         interval)


def _turns(t: np.ndarray, x: np.ndarray, y: np.ndarray) -> bool:
    """Return True when the Theil-Sen headings of the track's halves differ > TURN_DEG."""
    half = len(t) // 2
    if half < 3:
        return False
    headings = []
    for part in (slice(0, half), slice(half, None)):
        vx = theilslopes(x[part], t[part]).slope
        vy = theilslopes(y[part], t[part]).slope
        headings.append(math.degrees(math.atan2(vy, vx)))
    return abs((headings[1] - headings[0] + 180.0) % 360.0 - 180.0) > TURN_DEG


def heading_degrees(heading_rad: float) -> float:
    """
    Return a heading in degrees in ``[0, 360)``.

    Parameters
    ----------
    heading_rad : float
        Heading in radians, counter-clockwise from +x.

    Returns
    -------
    float
        The same direction in degrees, ``[0, 360)``; NaN stays NaN.

    """
    if not math.isfinite(heading_rad):
        return float('nan')
    return math.degrees(heading_rad) % 360.0
