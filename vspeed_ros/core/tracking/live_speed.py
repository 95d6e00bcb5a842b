"""
The live speed of a track, with its standard deviation.

Two smoothers of a track's recent past give the velocity ``v`` the vehicles
table carries on each frame, and its 2x2 covariance ``C``:

* ``window`` (the default): a straight line fitted to the measured road
  positions of a recent span, ``p(t) = p0 + v (t - t_mean)``, by least
  squares, once more with the points whose residual is over
  :data:`REJECT_SIGMA` robust standard deviations left out (a blob that
  jumped). The span is the one of :data:`WINDOW_SPANS_S` (3, 2 or 1 s) with
  the smallest expected error (:func:`adaptive_velocity`): the longest for a
  vehicle that keeps its speed, a short one when a parabola over 3 s shows an
  acceleration beyond :data:`ACCEL_SIGMA` sigmas (a line lags it by half its
  span). ``v = sum dt_i (p_i - p_mean) / sum dt_i^2`` and ``C = S /
  sum dt_i^2``, ``S`` the residual covariance of a position: the sample one
  ``sum r r^T / (n - 2)`` pooled with the tracker's measurement noise ``R``
  as :data:`PRIOR_DOF` degrees of freedom (so three lucky points do not give
  a tiny sigma), times ``(1 + rho) / (1 - rho)`` for residuals correlated from
  frame to frame (lag-1 autocorrelation ``rho``, at most :data:`MAX_RHO`);
* ``rts``: a fixed-lag Rauch-Tung-Striebel smoother on the tracker's
  constant-velocity Kalman filter. Over the last :data:`WINDOW_S` seconds of
  filtered states ``s_k, P_k`` and predictions ``s'_k, P'_k = F_k P_{k-1}
  F_k^T + Q_k``, backwards from the newest, ``G_k = P_k F_{k+1}^T
  P'_{k+1}^-1``, ``s^s_k = s_k + G_k (s^s_{k+1} - s'_{k+1})``, ``P^s_k = P_k
  + G_k (P^s_{k+1} - P'_{k+1}) G_k^T``; the velocity of the smoothed state at
  the window's middle is propagated to now at constant velocity (its
  covariance by the white-acceleration growth ``q dt``).

While a track coasts (or its blob does not count: clipped, merged) it keeps
the velocity and covariance of its last measured frame, and they grow:
after ``tau`` seconds without a
measured position the velocity covariance gains ``q tau I`` (white
acceleration of density ``q``: the velocity is a random walk). Speed and
heading follow to first order: ``sigma_speed^2 = e^T C e`` and
``sigma_heading^2 = n^T C n / |v|^2`` (``e`` along ``v``, ``n`` across).
The tracker adds to the speed's variance the spread of the smoother's own
speeds over the last :data:`WANDER_S` seconds (a window's residuals do not
show a blob that grows as the vehicle nears) and a systematic part,
:data:`SYSTEMATIC_SHARE` of the speed.

Measured (``bench/accuracy.py``'s scenes, blobs computed once, extrinsics):
``window`` against ``rts`` (its raw sigma, before the spread and the
systematic part), live |error| p95 from the stable frame, with a 1 s window:
highway 16.3 against 40.3 km/h, urban 12.7 / 13.0, hd 9.2 / 29.0; on the
replicas the ``rts`` sigma (from the model's ``R`` and ``q``) never falls
under the threshold. ``window`` is the default. Per track, most of the live
error of a well-segmented vehicle is its blob's centroid wandering on it by
1-2 m over about a second (the mask's spill changes with the flow): a 1 s
line follows that wander, a 3 s one averages it (live p50 / p95 on highway
5.1 / 25.0 -> 3.1 / 19.4 km/h, urban 1.4 / 6.9 -> 1.0 / 4.8, hd 2.9 / 13.6
-> 2.0 / 13.0; ``python bench/accuracy.py highway urban hd --variants
extrinsics``). What is left is vehicles whose blob is merged with another's
or cut by an occlusion on many frames (highway's car 1 with the car
overtaking it, hd's truck): their positions move smoothly and no window of
them shows the error.
"""

from dataclasses import dataclass
import math

import numpy as np

#: Seconds of a track's past that the smoothers use (the shortest window).
WINDOW_S = 1.0
#: An acceleration counts only beyond this many of its standard deviations.
ACCEL_SIGMA = 4.0
#: Window spans the ``window`` fit tries, longest first (seconds): the longest
#: over which the vehicle kept its speed (:func:`adaptive_velocity`).
WINDOW_SPANS_S = (3.0, 2.0, WINDOW_S)
#: Fewest measured positions for a window fit (before: the filter's velocity).
MIN_FRAMES = 5
#: Residuals beyond this many robust standard deviations are left out of the refit.
REJECT_SIGMA = 3.0
#: Degrees of freedom given to the measurement-noise prior of the residual covariance.
PRIOR_DOF = 3.0
#: Largest lag-1 autocorrelation of the residuals credited (variance factor 19).
MAX_RHO = 0.9
#: The live speed's sigma holds this share of the speed as a systematic part
#: (calibration, measured point: what no window of positions shows).
SYSTEMATIC_SHARE = 0.03
#: Seconds of the smoother's own recent speeds whose spread adds to the sigma.
WANDER_S = 0.5
#: Smoothers by name (``tracking.live_method``).
LIVE_METHODS = ('window', 'rts')


@dataclass(frozen=True)
class LiveSpeed:
    """
    A velocity with its uncertainty, as the vehicles table carries it.

    Attributes
    ----------
    vx, vy : float
        Velocity, road units per second.
    speed, speed_sigma : float
        ``|v|`` and its standard deviation.
    heading, heading_sigma : float
        Direction of ``v`` (radians counter-clockwise from +x) and its
        standard deviation (radians; pi while the speed is within one sigma
        of zero).

    """

    vx: float
    vy: float
    speed: float
    speed_sigma: float
    heading: float
    heading_sigma: float


def live_speed(velocity: np.ndarray, cov: np.ndarray) -> LiveSpeed:
    """
    Return the speed and heading of a velocity, with their standard deviations.

    Parameters
    ----------
    velocity : numpy.ndarray
        ``(2,)`` velocity.
    cov : numpy.ndarray
        ``(2, 2)`` its covariance.

    Returns
    -------
    LiveSpeed
        First-order propagation: ``sigma_speed^2 = e^T C e``,
        ``sigma_heading = sqrt(n^T C n) / |v|``.

    """
    vx, vy = float(velocity[0]), float(velocity[1])
    speed = math.hypot(vx, vy)
    cov = 0.5 * (np.asarray(cov, np.float64) + np.asarray(cov, np.float64).T)
    if speed > 0.0:
        e = np.array([vx, vy]) / speed
    else:
        e = np.array([1.0, 0.0])
    n = np.array([-e[1], e[0]])
    speed_sigma = math.sqrt(max(float(e @ cov @ e), 0.0))
    across = math.sqrt(max(float(n @ cov @ n), 0.0))
    heading_sigma = math.pi if speed <= across else min(math.pi, math.atan2(across, speed))
    return LiveSpeed(vx, vy, speed, speed_sigma, math.atan2(vy, vx), heading_sigma)


def window_velocity(t: np.ndarray, xy: np.ndarray, meas_var: float
                    ) -> tuple[np.ndarray, np.ndarray] | None:
    """
    Fit a line to positions by least squares, once more without outliers.

    Parameters
    ----------
    t : numpy.ndarray
        ``(N,)`` stamps, seconds.
    xy : numpy.ndarray
        ``(N, 2)`` measured road positions.
    meas_var : float
        Variance of one position coordinate from the measurement model (the
        prior of the residual covariance).

    Returns
    -------
    tuple of numpy.ndarray or None
        ``(v, C)``: ``(2,)`` velocity and ``(2, 2)`` covariance; None with
        fewer than :data:`MIN_FRAMES` points or no time span.

    """
    keep = np.ones(len(t), bool)
    for _ in range(2):
        tk, pk = t[keep], xy[keep]
        n = len(tk)
        if n < MIN_FRAMES:
            return None
        dt = tk - tk.mean()
        sxx = float(dt @ dt)
        if sxx <= 0.0:
            return None
        mean = pk.mean(axis=0)
        v = (dt @ (pk - mean)) / sxx
        resid = xy - (mean + np.outer(t - tk.mean(), v))
        dist = np.hypot(resid[:, 0], resid[:, 1])
        # Robust scale of the residual distances (median absolute, Rayleigh: 1.18 sigma).
        scale = max(float(np.median(dist[keep])) / 1.1774, math.sqrt(meas_var), 1e-12)
        new_keep = dist <= REJECT_SIGMA * scale
        if np.array_equal(new_keep, keep) or new_keep.sum() < MIN_FRAMES:
            break
        keep = new_keep
    r = resid[keep]
    sample = r.T @ r / max(n - 2, 1)
    pooled = ((n - 2) * sample + PRIOR_DOF * meas_var * np.eye(2)) / (n - 2 + PRIOR_DOF)
    # Residuals of a blob's centroid are correlated from frame to frame (the
    # blob grows and shrinks smoothly): with lag-1 autocorrelation rho the
    # slope's variance is (1 + rho) / (1 - rho) times the independent one.
    return v, pooled / sxx * _ar_factor(r)


def _ar_factor(r: np.ndarray) -> float:
    """
    Return the variance factor of correlated residuals.

    Parameters
    ----------
    r : numpy.ndarray
        ``(N, 2)`` residuals in time order.

    Returns
    -------
    float
        ``(1 + rho) / (1 - rho)``, ``rho`` their lag-1 autocorrelation in
        ``[0, MAX_RHO]``.

    """
    total = float(np.sum(r * r))
    rho = float(np.sum(r[1:] * r[:-1]) / total) if total > 0.0 else 0.0
    rho = min(max(rho, 0.0), MAX_RHO)
    return (1.0 + rho) / (1.0 - rho)


def acceleration(t: np.ndarray, xy: np.ndarray, meas_var: float
                 ) -> tuple[float, float] | None:
    """
    Return the acceleration of positions along their motion, with its variance.

    A parabola per coordinate, ``p(t) = c0 + c1 dt + c2 dt^2`` (``dt`` from
    the mean stamp), is fitted by least squares; the acceleration is ``a =
    2 e . c2`` along the unit velocity ``e`` (of ``c1``), its variance
    ``4 e^T S e [(X^T X)^-1]_22`` times the autocorrelation factor, ``S`` the
    residual covariance pooled with the measurement noise as in
    :func:`window_velocity`.

    Parameters
    ----------
    t : numpy.ndarray
        ``(N,)`` stamps, seconds.
    xy : numpy.ndarray
        ``(N, 2)`` measured road positions.
    meas_var : float
        Variance of one position coordinate from the measurement model.

    Returns
    -------
    tuple of float or None
        ``(a, var_a)``; None with fewer than :data:`MIN_FRAMES` + 1 points,
        no time span or no motion.

    """
    n = len(t)
    if n < MIN_FRAMES + 1:
        return None
    dt = t - t.mean()
    x = np.column_stack([np.ones(n), dt, dt * dt])
    xtx = x.T @ x
    if not np.isfinite(xtx).all() or np.linalg.cond(xtx) > 1e12:
        return None
    inv = np.linalg.inv(xtx)
    coef = inv @ x.T @ xy                       # (3, 2)
    r = xy - x @ coef
    sample = r.T @ r / max(n - 3, 1)
    pooled = ((n - 3) * sample + PRIOR_DOF * meas_var * np.eye(2)) / (n - 3 + PRIOR_DOF)
    speed = math.hypot(float(coef[1, 0]), float(coef[1, 1]))
    if speed <= 0.0:
        return None
    e = coef[1] / speed
    accel = 2.0 * float(e @ coef[2])
    var = 4.0 * float(e @ pooled @ e) * float(inv[2, 2]) * _ar_factor(r)
    return accel, var


def adaptive_velocity(t: np.ndarray, xy: np.ndarray, meas_var: float, t_now: float
                      ) -> tuple[np.ndarray, np.ndarray, float] | None:
    """
    Fit a line to the recent span that gives the smallest expected error.

    A line fitted to the last ``s`` seconds gives the velocity at the span's
    mean stamp, ``lag = t_now - t_mean`` behind: a vehicle accelerating at
    ``a`` is read ``a lag`` off. Of the spans of :data:`WINDOW_SPANS_S`, the
    one with the smallest ``(a lag)^2 + e^T C e`` is taken, ``a^2``
    estimated without bias as ``max(a_hat^2 - var_a, 0)`` from a parabola
    over the longest span (:func:`acceleration`). A vehicle at a constant
    speed gets the long window (a measured point that wanders on the vehicle
    averages out); one that speeds up or brakes a short one. The chosen
    span's squared lag error is added to ``C`` along the velocity.

    Parameters
    ----------
    t : numpy.ndarray
        ``(N,)`` stamps of the measured positions, seconds, oldest first.
    xy : numpy.ndarray
        ``(N, 2)`` measured road positions.
    meas_var : float
        Variance of one position coordinate from the measurement model.
    t_now : float
        The current stamp (the spans end there).

    Returns
    -------
    tuple or None
        ``(v, C, span)``: velocity, covariance and the span taken, seconds;
        None when even the shortest span has too few points.

    """
    longest = t >= t_now - max(WINDOW_SPANS_S)
    accel = acceleration(t[longest], xy[longest], meas_var)
    a2 = 0.0
    if accel is not None and accel[0] ** 2 > ACCEL_SIGMA ** 2 * accel[1]:
        a2 = accel[0] ** 2 - accel[1]
    best, best_mse = None, math.inf
    for span in sorted(set(WINDOW_SPANS_S), reverse=True):
        sel = t >= t_now - span
        fit = window_velocity(t[sel], xy[sel], meas_var)
        if fit is None:
            continue
        v, cov = fit
        speed = math.hypot(float(v[0]), float(v[1]))
        e = v / speed if speed > 0.0 else np.array([1.0, 0.0])
        bias2 = a2 * (t_now - float(t[sel].mean())) ** 2
        mse = bias2 + float(e @ cov @ e)
        if mse < best_mse:
            best, best_mse = (v, cov, span), mse
    return best


def rts_velocity(filtered: list, predicted: list, transitions: list, t_now: float,
                 stamps: list) -> tuple[np.ndarray, np.ndarray, float]:
    """
    Smooth the filter's last states backwards and return the middle state's velocity.

    Parameters
    ----------
    filtered : list of tuple
        ``(s_k, P_k)`` filtered states (``(4,)``, ``(4, 4)``), oldest first.
    predicted : list of tuple
        ``(s'_k, P'_k)``, the prediction that led to each filtered state.
    transitions : list of numpy.ndarray
        ``F_k`` of each prediction (``(4, 4)``).
    t_now : float
        Stamp of the newest state.
    stamps : list of float
        Stamp of each state.

    Returns
    -------
    tuple
        ``(v, C, age)``: the smoothed velocity at the middle of the window,
        its ``(2, 2)`` covariance and its age ``t_now - t_mid`` in seconds.

    """
    s_s, p_s = filtered[-1]
    mid = len(filtered) // 2
    for k in range(len(filtered) - 2, mid - 1, -1):
        s_k, p_k = filtered[k]
        s_pred, p_pred = predicted[k + 1]
        gain = p_k @ transitions[k + 1].T @ np.linalg.pinv(p_pred)
        s_s = s_k + gain @ (s_s - s_pred)
        p_s = p_k + gain @ (p_s - p_pred) @ gain.T
    return s_s[2:4].copy(), p_s[2:4, 2:4].copy(), float(t_now - stamps[mid])
