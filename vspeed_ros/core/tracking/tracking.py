"""
Multi-vehicle tracking: Kalman filters on the road, Hungarian assignment.

One constant-velocity Kalman filter per vehicle on the road plane, and
blobs assigned to tracks with the Hungarian method.

Each frame:

1. every track predicts its road state ``s = [x, y, vx, vy]`` to the frame's
   stamp, ``s' = F s``, ``P' = F P F^T + Q`` (white-acceleration model);
2. blobs that lie inside one track's predicted box, close to each other
   (:func:`pieces_of_one`), are merged into one (a vehicle's blob split in
   two); a blob that covers the predicted points of
   two or more tracks is a merge of vehicles: those tracks coast through it;
3. the rest are assigned with :func:`scipy.optimize.linear_sum_assignment`
   on ``cost = d / gate + w (1 - IoU)`` (``d`` the road distance between
   predicted and measured position, IoU of the predicted and measured image
   boxes), a pair allowed when ``d <= gate`` or ``IoU >= min_iou``;
4. assigned tracks update, ``K = P' H^T (H P' H^T + R)^-1``,
   ``s = s' + K (z - H s')``; unassigned tracks coast and die after
   ``max_coast_s`` without a blob (a track hidden in a merged blob that
   holds its predicted point is still seen, so it outlives a long passing),
   and the frames they only coasted through after they were last seen are
   dropped from their history;
   unassigned blobs start tentative tracks, which get an id (are born) after
   ``min_hits`` consecutive frames, once one of their blobs was whole (not
   cut by the border: ``confirm_whole``) and they moved ``confirm_travel``
   footprints from where they started (a compression ghost, a flickering
   sign, a parked car's edge do not travel; a vehicle does); with
   ``confirm_whole``, from where their blob was first whole: a blob cut by
   the border has its centroid on the part in view, which moves as the cut
   grows or shrinks (a band of noise along the border, a vehicle entering)
   whether or not anything travels;
5. a clipped blob after :data:`_LEAVING_AFTER` measured frames means the
   vehicle is leaving the view: no later frame is measured (the part left
   inside the image no longer moves with the vehicle). A track born clipped
   is a vehicle entering, whose blob may touch the border again while it
   does: it leaves only once its clipped box is smaller than
   :data:`_LEAVING_SHRINK` of the track's largest;
6. stitching: a confirmed track that dies is held for ``stitch_s`` seconds
   before it is reported. A track confirmed in that time whose first
   position lies where the lost one would be by now, at constant velocity
   ``p = p_end + v_end (t_0 - t_end)``, within ``gate + k |v_end| (t_0 -
   t_end)`` along its heading (``k`` = :data:`_STITCH_SPEED_SHARE`, the
   speed's uncertainty) and ``gate / 2`` across it (less than a lane), and
   moves the same way (within :data:`_STITCH_MAX_TURN_DEG` and a speed ratio
   of :data:`_STITCH_MAX_SPEED_RATIO`), continues it:
   same id, one history (a far vehicle whose blob fades for a second is
   one vehicle, not two).

Road coordinates are metres when a mapping is given, else the image's own
pixels (``x = u, y = v``; headings then turn from +u toward +v).
"""

from dataclasses import dataclass, field, fields
import math
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from vspeed_ros.core.formats.tables import BLOB_DTYPE, VEHICLE_DTYPE
from vspeed_ros.core.tracking.live_speed import adaptive_velocity, LIVE_METHODS, live_speed, \
    rts_velocity, SYSTEMATIC_SHARE, WANDER_S, WINDOW_S, WINDOW_SPANS_S
from vspeed_ros.core.tracking.measure_point import (DEFAULT_MEASURE_POINT, map_points,
                                                    measure_points)

# Cost of a forbidden pairing in the assignment matrix.
_FORBIDDEN = 1e9
# A blob belongs to a track's predicted box when this share of it lies inside.
_INSIDE_SHARE = 0.6
# Blobs inside one track's box are pieces of one vehicle only when their boxes
# lie within this share of the smaller one's size (sqrt of its box area).
_PIECE_GAP_SHARE = 0.25
# A clipped blob's position is this many times less certain (variance).
_CLIPPED_NOISE_FACTOR = 25.0
# A clipped blob after this many measured frames means the vehicle is leaving.
_LEAVING_AFTER = 5
# ...and, for a track born clipped, its box area below this share of its largest.
_LEAVING_SHRINK = 0.8
#: Default ``stable_sigma``: a live speed is stable once its sigma is under this
#: share of the speed (or of one footprint per second, for a slow vehicle).
DEFAULT_STABLE_SIGMA = 0.06
# A stable live speed turns unstable only above this many times the threshold.
_STABLE_HYSTERESIS = 1.5
# A track's footprint is the median of its last this many blob footprints.
_FOOTPRINT_FRAMES = 30

#: Default association gate, in footprints (the track's own footprint size on the road).
DEFAULT_GATE_FOOTPRINTS = 0.6
#: Default standard deviation of a measured road position, in footprints.
DEFAULT_MEAS_NOISE_FOOTPRINTS = 0.025
#: Default white-acceleration spectral density, in footprints^2 / s^3.
DEFAULT_ACCEL_NOISE_FOOTPRINTS = 0.04
#: Default height of the measured point (``centroid_at_height``), in footprints.
DEFAULT_POINT_HEIGHT_FOOTPRINTS = 0.09

# Stitching: the along-track tolerance grows by this share of the distance the
# lost track would have covered in the gap (its speed is known to ~25 %).
_STITCH_SPEED_SHARE = 0.25
# Stitching: the largest angle between the lost and the new track's velocities.
_STITCH_MAX_TURN_DEG = 45.0
# Stitching: the largest ratio of their speeds (the new track's, after min_hits
# frames, is rough; a vehicle does not double its speed while unseen).
_STITCH_MAX_SPEED_RATIO = 2.0


@dataclass
class TrackHistory:
    """
    Everything recorded about one track, one entry per frame it lived.

    Attributes
    ----------
    track_id : int
        Stable track id (0 while tentative).
    frame, t : list
        Frame index and stamp in seconds.
    u, v : list
        Tracked image point (measured, or predicted while coasting).
    x, y : list
        Measured road position (predicted while coasting).
    fx, fy, vx, vy : list
        Filtered road position and velocity (Kalman).
    live_vx, live_vy : list
        The live velocity of the frame (:meth:`_Track.live_velocity`: a line
        fit of the last 1-3 s of measured positions, else the filter's; the
        last measured frame's while unmeasured).
    speed, heading : list
        Its norm and direction (radians, counter-clockwise from +x): what
        the vehicles table carried on that frame.
    speed_sigma, heading_sigma : list
        Their standard deviations (:mod:`vspeed_ros.core.tracking.live_speed`).
    stable : list of bool
        True once ``speed_sigma`` is under the tracker's ``stable_sigma``
        threshold (with hysteresis).
    measured : list of bool
        True where the frame counts for the vehicle's speed: a whole blob,
        not clipped, not merged with another vehicle, not coasting.
    boxes : list of tuple
        Image box ``(x0, y0, w, h)`` of the frame (predicted while coasting).

    """

    track_id: int = 0
    frame: list = field(default_factory=list)
    t: list = field(default_factory=list)
    u: list = field(default_factory=list)
    v: list = field(default_factory=list)
    x: list = field(default_factory=list)
    y: list = field(default_factory=list)
    fx: list = field(default_factory=list)
    fy: list = field(default_factory=list)
    vx: list = field(default_factory=list)
    vy: list = field(default_factory=list)
    live_vx: list = field(default_factory=list)
    live_vy: list = field(default_factory=list)
    speed: list = field(default_factory=list)
    heading: list = field(default_factory=list)
    speed_sigma: list = field(default_factory=list)
    heading_sigma: list = field(default_factory=list)
    stable: list = field(default_factory=list)
    measured: list = field(default_factory=list)
    boxes: list = field(default_factory=list)

    def __len__(self) -> int:
        """
        Return the number of frames recorded.

        Returns
        -------
        int
            Length of every list.

        """
        return len(self.frame)

    def prepend(self, earlier: 'TrackHistory') -> None:
        """
        Put the history of the same vehicle's earlier track before this one (stitching).

        Parameters
        ----------
        earlier : TrackHistory
            The lost track's history; its id becomes this one's.

        """
        for item in fields(self):
            if item.name != 'track_id':
                setattr(self, item.name, getattr(earlier, item.name) + getattr(self, item.name))
        self.track_id = earlier.track_id

    def truncate(self, length: int) -> None:
        """
        Keep the first ``length`` frames only.

        Parameters
        ----------
        length : int
            Frames kept.

        """
        for item in fields(self):
            if item.name != 'track_id':
                del getattr(self, item.name)[length:]

    def arrays(self) -> dict[str, np.ndarray]:
        """
        Return the history as numpy arrays.

        Returns
        -------
        dict
            ``{name: (N,) array}`` for every list attribute but ``boxes``,
            which becomes ``(N, 4)``.

        """
        out = {item.name: np.asarray(getattr(self, item.name)) for item in fields(self)
               if item.name not in ('track_id', 'boxes')}
        out['measured'] = out['measured'].astype(bool)
        out['stable'] = out['stable'].astype(bool)
        out['boxes'] = np.asarray(self.boxes, np.float64).reshape(-1, 4)
        return out


class _Track:
    """One live track: Kalman state, image box and its history."""

    def __init__(self, z: np.ndarray, uv: tuple[float, float], box: np.ndarray,
                 stamp: float, meas_cov: np.ndarray, vel_var: float) -> None:
        self.s = np.array([z[0], z[1], 0.0, 0.0])
        self.P = np.zeros((4, 4))
        self.P[:2, :2] = meas_cov
        self.P[2, 2] = self.P[3, 3] = vel_var
        self.uv = np.array(uv, np.float64)
        self.last_uv = self.uv.copy()      # last measured image point
        self.uv_vel = np.zeros(2)           # image velocity, px/s
        self.box = np.asarray(box, np.float64)
        self.hits = 1
        self.last_stamp = stamp             # stamp of the last update
        self.seen_stamp = stamp             # last update or merged blob holding it
        self.birth_stamp = stamp
        # First measured road position (confirm_whole: of the first whole blob).
        self.birth_z = np.asarray(z, np.float64).copy()
        self.stamp = stamp                  # stamp of the current state
        self.last_z = np.asarray(z, np.float64)
        self.distance = 0.0
        self.history = TrackHistory()
        # Kalman states of the last frames for the smoother:
        # (stamp, s, P, s', P', F), the prediction s', P' = F s, F P F^T + Q before it.
        self.kalman: list = []
        self._pred = (self.s.copy(), self.P.copy(), np.eye(4))
        self.stable = False
        # (stamp, speed) of the smoother's recent speeds, for their spread.
        self.fit_speeds: list = []
        # (velocity, covariance, wander) of the last measured frame's fit: what
        # an unmeasured frame publishes (the window has no new position).
        self.last_fit: tuple | None = None
        # Footprint sizes of its blobs (road units), whole blobs only once one is seen.
        self.footprints: list[float] = []
        self.whole_footprints = False
        # Set once a shrinking clipped blob follows whole ones: the vehicle is
        # leaving the view, and the blob left inside (its rear) no longer
        # moves with it.
        self.leaving = False
        self.peak_area = float(self.box[2] * self.box[3])
        # Born on the border: the vehicle is entering, and its blob may touch
        # the border again while it does; only a shrinking one then leaves.
        self.born_clipped = False

    @property
    def confirmed(self) -> bool:
        return self.history.track_id > 0

    @property
    def footprint(self) -> float:
        # Running median of the last _FOOTPRINT_FRAMES blob footprints.
        return float(np.median(self.footprints[-_FOOTPRINT_FRAMES:]))

    def add_footprint(self, size: float, clipped: bool) -> bool:
        # A clipped blob's footprint counts only until a whole one is seen.
        # True when this is the first whole one.
        if not math.isfinite(size) or size <= 0.0 or (clipped and self.whole_footprints):
            return False
        first_whole = not clipped and not self.whole_footprints
        if first_whole:
            self.footprints, self.whole_footprints = [], True
        self.footprints.append(float(size))
        return first_whole

    def predict(self, stamp: float, accel_noise: float, lateral_noise: float) -> None:
        # Constant velocity: x' = x + vx dt. White acceleration of spectral
        # density matrix A (2x2, road axes) gives, per state pair (p, v),
        # Q = [[dt^3/3 A, dt^2/2 A], [dt^2/2 A, dt A]]. A = q_a e e^T + q_l n n^T:
        # q_a along the heading e (speeding up, braking), q_l across it (n,
        # a lane change); isotropic q_a I while the heading is unknown.
        dt = stamp - self.stamp
        if dt <= 0.0:
            return
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        speed = math.hypot(self.s[2], self.s[3])
        if self.hits >= 2 and speed > 0.0:
            e = self.s[2:4] / speed
            n = np.array([-e[1], e[0]])
            accel = accel_noise * np.outer(e, e) + lateral_noise * np.outer(n, n)
        else:
            accel = accel_noise * np.eye(2)
        big_q = np.block([[dt ** 3 / 3.0 * accel, dt ** 2 / 2.0 * accel],
                          [dt ** 2 / 2.0 * accel, dt * accel]])
        self.s = f @ self.s
        self.P = f @ self.P @ f.T + big_q
        self._pred = (self.s.copy(), self.P.copy(), f)
        self.uv = self.uv + self.uv_vel * dt
        self.box = self.box + np.array([self.uv_vel[0] * dt, self.uv_vel[1] * dt, 0.0, 0.0])
        self.stamp = stamp

    def mahalanobis(self, x: np.ndarray, y: np.ndarray, meas_cov: np.ndarray) -> np.ndarray:
        # Innovation r = z - H s', covariance S = H P' H^T + R ((N, 2, 2) R):
        # d^2 = r^T S^-1 r, with the 2x2 inverse written out.
        rx, ry = x - self.s[0], y - self.s[1]
        a = self.P[0, 0] + meas_cov[:, 0, 0]
        b = self.P[0, 1] + meas_cov[:, 0, 1]
        c = self.P[1, 1] + meas_cov[:, 1, 1]
        det = a * c - b * b
        return np.sqrt(np.maximum((c * rx * rx - 2.0 * b * rx * ry + a * ry * ry) / det, 0.0))

    def update(self, z: np.ndarray, uv: np.ndarray, box: np.ndarray, stamp: float,
               meas_cov: np.ndarray) -> None:
        dt = stamp - self.last_stamp
        if self.hits == 1 and dt > 0.0:
            # Two-point start: the velocity is the first difference, and its
            # variance that of a difference of two positions over dt.
            vel = (z - self.last_z) / dt
            self.s = np.array([z[0], z[1], vel[0], vel[1]])
            self.P = np.zeros((4, 4))
            self.P[:2, :2] = meas_cov
            self.P[2:, 2:] = 2.0 * meas_cov / dt ** 2
        else:
            # Kalman update with H = [I 0]: K = P H^T (H P H^T + R)^-1.
            h = np.zeros((2, 4))
            h[0, 0] = h[1, 1] = 1.0
            innovation_cov = h @ self.P @ h.T + meas_cov
            gain = self.P @ h.T @ np.linalg.inv(innovation_cov)
            self.s = self.s + gain @ (z - h @ self.s)
            self.P = (np.eye(4) - gain @ h) @ self.P
        if dt > 0.0:
            # Image velocity for the box prediction (smoothed first difference).
            new_vel = (np.asarray(uv, np.float64) - self.last_uv) / dt
            self.uv_vel = new_vel if self.hits == 1 else 0.5 * self.uv_vel + 0.5 * new_vel
        self.uv = np.asarray(uv, np.float64)
        self.last_uv = self.uv.copy()
        self.box = np.asarray(box, np.float64)
        self.last_z = np.asarray(z, np.float64)
        self.last_stamp = stamp
        self.hits += 1

    def live_velocity(self, method: str, meas_var: float
                      ) -> tuple[np.ndarray, np.ndarray, bool]:
        """
        Return the velocity a vehicles table carries now, and its covariance.

        ``window``: the line fit of the measured positions of the recent
        span with the smallest expected error, 1 to 3 s
        (:func:`~vspeed_ros.core.tracking.live_speed.adaptive_velocity`); ``rts``: the
        fixed-lag smoother on the Kalman states of the last
        :data:`~vspeed_ros.core.tracking.live_speed.WINDOW_S` seconds. Before the
        window holds enough measured frames, the filter's velocity and ``P``.
        """
        hist = self.history
        t_now = hist.t[-1]
        if method == 'rts':
            recent = [k for k in self.kalman if t_now - k[0] <= WINDOW_S]
            if len(recent) >= 3 and sum(hist.measured[-len(recent):]) >= 3:
                v, cov, _ = rts_velocity([(k[1], k[2]) for k in recent],
                                         [(k[3], k[4]) for k in recent],
                                         [k[5] for k in recent], t_now,
                                         [k[0] for k in recent])
                return v, cov, True
            return self.s[2:4].copy(), self.P[2:4, 2:4].copy(), False
        picked = []
        for k in range(len(hist) - 1, -1, -1):
            if t_now - hist.t[k] > max(WINDOW_SPANS_S):
                break
            if hist.measured[k]:
                picked.append(k)
        picked.reverse()
        fit = None
        if picked:
            t = np.array([hist.t[k] for k in picked])
            xy = np.array([(hist.x[k], hist.y[k]) for k in picked])
            fit = adaptive_velocity(t, xy, meas_var, t_now)
        if fit is None:
            return self.s[2:4].copy(), self.P[2:4, 2:4].copy(), False
        return fit[0], fit[1], True

    def record(self, frame: int, stamp: float, z: np.ndarray, measured: bool, *,
               method: str = 'window', meas_var: float = 0.0, accel: float = 0.0,
               stable_sigma: float = DEFAULT_STABLE_SIGMA) -> None:
        hist = self.history
        if len(hist):
            self.distance += math.hypot(self.s[0] - hist.fx[-1], self.s[1] - hist.fy[-1])
        hist.frame.append(int(frame))
        hist.t.append(float(stamp))
        hist.u.append(float(self.uv[0]))
        hist.v.append(float(self.uv[1]))
        hist.x.append(float(z[0]))
        hist.y.append(float(z[1]))
        hist.fx.append(float(self.s[0]))
        hist.fy.append(float(self.s[1]))
        hist.vx.append(float(self.s[2]))
        hist.vy.append(float(self.s[3]))
        hist.measured.append(bool(measured))
        hist.boxes.append(tuple(float(b) for b in self.box))
        self.kalman.append((float(stamp), self.s.copy(), self.P.copy()) + self._pred)
        self._pred = (self.s.copy(), self.P.copy(), np.eye(4))
        while self.kalman and stamp - self.kalman[0][0] > WINDOW_S:
            self.kalman.pop(0)
        # Coasting or not measured: the last measured frame's fit, frozen (a
        # window that only loses its oldest positions would drift), its
        # velocity a random walk of density q since then, C += q tau I.
        last = next((k for k in range(len(hist) - 1, -1, -1) if hist.measured[k]), None)
        tau = stamp - hist.t[0 if last is None else last]
        if measured or self.last_fit is None:
            velocity, cov, fitted = self.live_velocity(method, meas_var)
            wander = None
        else:
            velocity, cov, wander = self.last_fit
            fitted = False
        live = live_speed(velocity, cov + accel * tau * np.eye(2))
        # The fit's sigma knows the position noise of the window only; the speed
        # also wanders from window to window (a blob growing as the vehicle nears)
        # and has a systematic part (calibration, measured point): their variances
        # add, the wander as the spread of the smoother's speeds of the last
        # WANDER_S seconds, the systematic part SYSTEMATIC_SHARE of the speed.
        if wander is None:
            if fitted:
                self.fit_speeds.append((float(stamp), live.speed))
            self.fit_speeds = [(t, v) for t, v in self.fit_speeds if stamp - t <= WANDER_S]
            recent = [v for _, v in self.fit_speeds]
            wander = float(np.std(recent)) if len(recent) >= 3 else 0.0
            if fitted:
                self.last_fit = (velocity, cov, wander)
        speed_sigma = math.sqrt(live.speed_sigma ** 2 + wander ** 2
                                + (SYSTEMATIC_SHARE * live.speed) ** 2)
        # Stable once sigma < stable_sigma max(speed, one footprint per second);
        # unstable again only above _STABLE_HYSTERESIS times that.
        footprint = self.footprint if self.footprints else 0.0
        threshold = stable_sigma * max(live.speed, footprint)
        if self.stable:
            self.stable = speed_sigma <= _STABLE_HYSTERESIS * threshold
        else:
            self.stable = speed_sigma < threshold and sum(hist.measured) >= 5
        hist.live_vx.append(live.vx)
        hist.live_vy.append(live.vy)
        hist.speed.append(live.speed)
        hist.heading.append(live.heading)
        hist.speed_sigma.append(speed_sigma)
        hist.heading_sigma.append(live.heading_sigma)
        hist.stable.append(bool(self.stable))


def _maps_heights(mapping: Any) -> bool:
    """Return True when a mapping maps pixels onto planes above the road (not a homography)."""
    if mapping is None:
        return False
    try:
        mapping.image_to_road(np.zeros(1), np.zeros(1), height=1e-3)
    except ValueError:
        return False
    return True


def _boxes(blobs: np.ndarray) -> np.ndarray:
    """Return ``(N, 4)`` boxes ``x0, y0, x1, y1`` (exclusive ends) of blobs."""
    x0 = blobs['x0'].astype(np.float64)
    y0 = blobs['y0'].astype(np.float64)
    return np.stack([x0, y0, x0 + blobs['w'], y0 + blobs['h']], axis=1)


def _xyxy(box: np.ndarray) -> np.ndarray:
    return np.array([box[0], box[1], box[0] + box[2], box[1] + box[3]])


def _intersection(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return intersection areas of ``(N, 4)`` boxes ``a`` with ``(M, 4)`` ``b``."""
    w = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    h = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    return np.clip(w, 0.0, None) * np.clip(h, 0.0, None)


def _area(a: np.ndarray) -> np.ndarray:
    return (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])


def pieces_of_one(boxes: np.ndarray, share: float = _PIECE_GAP_SHARE) -> np.ndarray:
    """
    Return the largest group of blob boxes that lie close enough to be one vehicle's pieces.

    A vehicle whose mask breaks (a uniform middle, a window) leaves pieces a
    few pixels apart; two vehicles of one lane inside one track's box are
    apart by more than a share of their size. Two boxes are linked when the
    distance between them (0 when they overlap) is at most ``share``
    times the size ``sqrt(w h)`` of the smaller one; the groups are the
    connected sets of links.

    Parameters
    ----------
    boxes : numpy.ndarray
        ``(N, 4)`` boxes ``x0, y0, x1, y1``.
    share : float
        Largest gap between linked boxes, as a share of the smaller one's size.

    Returns
    -------
    numpy.ndarray
        Indices into ``boxes`` of the group with the largest total box area
        (ties: the group of the lowest index), ascending.

    """
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    n = len(boxes)
    if n == 0:
        return np.zeros(0, np.intp)
    area = _area(boxes)
    size = np.sqrt(np.maximum(area, 0.0))
    # Gap between two boxes: the length of the shortest segment joining them.
    gap_u = np.maximum(boxes[:, None, 0], boxes[None, :, 0]) - np.minimum(boxes[:, None, 2],
                                                                          boxes[None, :, 2])
    gap_v = np.maximum(boxes[:, None, 1], boxes[None, :, 1]) - np.minimum(boxes[:, None, 3],
                                                                          boxes[None, :, 3])
    gap = np.hypot(np.maximum(gap_u, 0.0), np.maximum(gap_v, 0.0))
    linked = gap <= share * np.minimum(size[:, None], size[None, :])
    # Groups numbered in the order of their lowest index; argmax takes the first of a tie.
    _, group = connected_components(csr_matrix(linked), directed=False)
    return np.flatnonzero(group == np.argmax(np.bincount(group, area)))


def merge_blobs(blobs: np.ndarray) -> np.ndarray:
    """
    Merge blobs into one: union box, area-weighted centroid and flow.

    Parameters
    ----------
    blobs : numpy.ndarray
        Non-empty blob table (:data:`BLOB_DTYPE`).

    Returns
    -------
    numpy.ndarray
        A blob table of length 1; ``clipped`` when any part is clipped.

    """
    out = np.zeros(1, dtype=BLOB_DTYPE)
    area = blobs['area'].astype(np.float64)
    weight = area / area.sum()
    for name in ('u', 'v', 'flow_u', 'flow_v'):
        out[name] = np.sum(weight * blobs[name])
    boxes = _boxes(blobs)
    x0, y0 = boxes[:, 0].min(), boxes[:, 1].min()
    out['x0'], out['y0'] = x0, y0
    out['w'], out['h'] = boxes[:, 2].max() - x0, boxes[:, 3].max() - y0
    out['area'] = area.sum()
    out['clipped'] = int(blobs['clipped'].any())
    return out


class Tracker:
    """
    Track vehicles from per-frame blob tables.

    Parameters
    ----------
    mapping : object or None
        ``image_to_road(u, v, height=0.0) -> (x, y)`` (a calibration's
        mapping), or None to track in image space (pixels).
    measure_point : str
        Image point of a blob mapped to the road, see
        :func:`vspeed_ros.core.tracking.measure_point.measure_points`.
    point_height_m : float
        Height of the point for ``'centroid_at_height'``.
    min_hits : int
        Consecutive associated frames before a track gets an id.
    max_coast_s : float
        Seconds a track lives without a blob.
    gate : float
        Largest road distance from the prediction for an association.
    min_iou : float
        Box overlap that allows an association beyond the gate.
    accel_noise : float
        Process noise, white acceleration spectral density (units^2 / s^3).
    meas_noise : float
        Standard deviation of a measured road position.
    iou_weight : float
        Weight of ``1 - IoU`` in the assignment cost.
    lateral_accel_noise : float or None
        Process noise across the heading (a lane change), units^2 / s^3;
        None: ``accel_noise`` (isotropic).
    gate_sigma : float
        Mahalanobis gate: a blob is associated only when its innovation is
        within this many standard deviations of the Kalman innovation
        covariance (anisotropic with ``lateral_accel_noise`` < ``accel_noise``:
        a track cannot jump lanes inside a merged blob); 0 turns it off.
    meas_noise_px : float
        Image noise of a measured point, pixels, added to ``meas_noise``
        through the mapping's Jacobian (anisotropic: large along the view in
        the far field); 0 turns it off.
    gate_footprints, meas_noise_footprints : float
        ``gate`` and ``meas_noise`` in footprints (the track's running
        footprint size, :meth:`blob_footprints`) when those are 0.
    accel_noise_footprints : float
        ``accel_noise`` in footprints^2 / s^3 when it is 0.
    point_height_footprints : float
        ``point_height_m`` in footprints when it is 0.
    stable_sigma : float
        A live speed is stable once its sigma is under this share of
        ``max(speed, one footprint per second)``.
    live_method : str
        The live speed's smoother, ``'window'`` or ``'rts'``
        (:mod:`vspeed_ros.core.tracking.live_speed`).
    stitch_s : float
        Seconds a dead confirmed track waits for a new track to continue it
        (step 6 above) before it is reported; 0 turns stitching off.
    confirm_whole : bool
        A track gets its id only once one of its blobs was whole (step 4).
    confirm_travel : float
        ...and once its measured position is this many footprints from its
        first one (with ``confirm_whole``, from the first whole blob's); 0
        turns it off.

    """

    def __init__(self, mapping: Any = None, *, measure_point: str = DEFAULT_MEASURE_POINT,
                 point_height_m: float = 0.0, min_hits: int = 3, max_coast_s: float = 0.5,
                 gate: float = 0.0, min_iou: float = 0.3, accel_noise: float = 0.0,
                 meas_noise: float = 0.0, iou_weight: float = 1.0,
                 lateral_accel_noise: float | None = None, gate_sigma: float = 0.0,
                 meas_noise_px: float = 0.0, stitch_s: float = 0.0,
                 gate_footprints: float = DEFAULT_GATE_FOOTPRINTS,
                 meas_noise_footprints: float = DEFAULT_MEAS_NOISE_FOOTPRINTS,
                 accel_noise_footprints: float = DEFAULT_ACCEL_NOISE_FOOTPRINTS,
                 point_height_footprints: float = DEFAULT_POINT_HEIGHT_FOOTPRINTS,
                 stable_sigma: float = DEFAULT_STABLE_SIGMA, live_method: str = 'window',
                 confirm_whole: bool = False, confirm_travel: float = 0.0) -> None:
        lateral = accel_noise if lateral_accel_noise is None else lateral_accel_noise
        if (min_hits < 1 or max_coast_s < 0 or gate < 0 or meas_noise < 0 or accel_noise < 0
                or lateral < 0 or gate_sigma < 0 or meas_noise_px < 0 or stitch_s < 0
                or point_height_m < 0 or point_height_footprints < 0 or confirm_travel < 0
                or min(gate_footprints, meas_noise_footprints, accel_noise_footprints) <= 0):
            raise ValueError('Tracker: min_hits >= 1; max_coast_s, gate, meas_noise, '
                             'accel_noise, lateral_accel_noise, gate_sigma, meas_noise_px, '
                             'stitch_s, point_height_m, point_height_footprints, '
                             'confirm_travel >= 0 and '
                             'gate_footprints, meas_noise_footprints, '
                             'accel_noise_footprints > 0 are required')
        measure_points(np.zeros(0, BLOB_DTYPE), measure_point)   # checks the name
        if live_method not in LIVE_METHODS or not stable_sigma > 0.0:
            raise ValueError(f'Tracker: live_method must be one of {", ".join(LIVE_METHODS)} '
                             f'(got {live_method!r}) and stable_sigma > 0 (got {stable_sigma})')
        self.live_method = live_method
        self.stable_sigma = float(stable_sigma)
        self.mapping = mapping
        self.measure_point = measure_point
        self.point_height_m = float(point_height_m)
        self.min_hits = int(min_hits)
        self.max_coast_s = float(max_coast_s)
        self.gate = float(gate)
        self.min_iou = float(min_iou)
        self.accel_noise = float(accel_noise)
        self.lateral_accel_noise = float(lateral)
        self.gate_sigma = float(gate_sigma)
        self.meas_noise_px = float(meas_noise_px)
        self.stitch_s = float(stitch_s)
        self.confirm_whole = bool(confirm_whole)
        self.confirm_travel = float(confirm_travel)
        self.meas_noise = float(meas_noise)
        self.iou_weight = float(iou_weight)
        self.gate_footprints = float(gate_footprints)
        self.meas_noise_footprints = float(meas_noise_footprints)
        self.accel_noise_footprints = float(accel_noise_footprints)
        self.point_height_footprints = float(point_height_footprints)
        # A plane homography knows only the road: points are mapped onto z = 0.
        self._heights = _maps_heights(mapping)
        self._tracks: list[_Track] = []
        self._finished: list[TrackHistory] = []
        # Dead confirmed tracks waiting stitch_s for a continuation.
        self._lost: list[_Track] = []
        self._next_id = 1
        self.n_merged_frames = 0
        self.n_split_frames = 0
        self.n_stitched = 0

    # -- public -----------------------------------------------------------------------

    @property
    def live_histories(self) -> list[TrackHistory]:
        """
        Return the histories of the live tracks that have an id.

        Returns
        -------
        list of TrackHistory
            Confirmed tracks only, oldest first.

        """
        return [trk.history for trk in self._tracks if trk.confirmed]

    def pop_finished(self) -> list[TrackHistory]:
        """
        Return the histories of the vehicles whose tracks ended since the last call.

        Returns
        -------
        list of TrackHistory
            Confirmed tracks that died (tentative ones are forgotten).

        """
        done, self._finished = self._finished, []
        return done

    def finish(self) -> list[TrackHistory]:
        """
        End every live track (end of input or a time reset).

        Returns
        -------
        list of TrackHistory
            Every ended vehicle not yet returned by :meth:`pop_finished`.

        """
        # Lost tracks waiting for a continuation are ended too: none can come.
        for trk in self._lost + [trk for trk in self._tracks if trk.confirmed]:
            self._retire(trk)
        self._tracks, self._lost = [], []
        return self.pop_finished()

    def update(self, blobs: np.ndarray, stamp: float, frame_index: int) -> np.ndarray:
        """
        Advance every track to a frame and associate its blobs.

        Parameters
        ----------
        blobs : numpy.ndarray
            The frame's blobs (:data:`BLOB_DTYPE`).
        stamp : float
            The frame's stamp in seconds, later than the previous call's
            (see :class:`vspeed_ros.core.intake.timebase.Timebase`).
        frame_index : int
            The frame's index in its input.

        Returns
        -------
        numpy.ndarray
            One row per live track with an id (:data:`VEHICLE_DTYPE`),
            coasting ones included with ``measured = 0``.

        """
        blobs = np.asarray(blobs)
        if blobs.dtype != BLOB_DTYPE:
            raise ValueError(f'Tracker.update: blobs must have BLOB_DTYPE, got {blobs.dtype}')
        for trk in self._tracks:
            trk.predict(stamp, *self.accel_of(trk.footprint))
        waiting = [trk for trk in self._lost if stamp - trk.history.t[-1] <= self.stitch_s]
        for trk in self._lost:
            if trk not in waiting:
                self._retire(trk)
        self._lost = waiting
        blobs, coast_only, consumed = self._split_merge(blobs)
        u, v = measure_points(blobs, self.measure_point)
        foot = self.blob_footprints(blobs, u, v)
        height = self.height_of(foot)
        x, y = map_points(self.mapping, u, v, self.measure_point, height)
        on_road = np.isfinite(x) & np.isfinite(y) & np.isfinite(foot)
        meas_cov = self._meas_cov(blobs, u, v, on_road, foot, height)
        pairs = self._associate(blobs, x, y, on_road, coast_only, meas_cov, foot, (u, v))
        assigned_blobs = set()
        for ti, bi in pairs:
            trk = self._tracks[ti]
            assigned_blobs.add(bi)
            clipped = bool(blobs['clipped'][bi])
            first_whole = trk.add_footprint(foot[bi], clipped)
            # The measurement on the plane of the track's own height (not the blob's).
            one = slice(bi, bi + 1)
            size = np.array([trk.footprint])
            track_height = self.height_of(size)
            xt, yt = map_points(self.mapping, u[one], v[one], self.measure_point, track_height)
            z = np.array([xt[0], yt[0]]) if np.isfinite(xt[0] + yt[0]) else \
                np.array([x[bi], y[bi]])
            box = np.array([blobs['x0'][bi], blobs['y0'][bi], blobs['w'][bi], blobs['h'][bi]],
                           np.float64)
            cov = self._meas_cov(blobs[one], u[one], v[one], on_road[one], size,
                                 track_height)[0]
            trk.update(z, np.array([u[bi], v[bi]]), box, stamp, cov)
            if first_whole and self.confirm_whole:
                # Travel counts from the first whole blob (step 4).
                trk.birth_z = z.copy()
            # A continuation of a lost vehicle needs no travel of its own (step 6).
            if (not trk.confirmed and self._eligible(trk)
                    and not self._stitch(trk) and self._travelled(trk, z)):
                trk.history.track_id = self._next_id
                self._next_id += 1
            area = float(box[2] * box[3])
            if (clipped and sum(trk.history.measured) >= _LEAVING_AFTER
                    and (not trk.born_clipped or area < _LEAVING_SHRINK * trk.peak_area)):
                trk.leaving = True
            trk.peak_area = max(trk.peak_area, area)
            self._record(trk, frame_index, stamp, z, not (clipped or trk.leaving))
        survivors = []
        assigned_tracks = {ti for ti, _ in pairs}
        for ti in coast_only | self._hidden(blobs, assigned_tracks):
            # Hidden in a merged blob that holds its predicted point: still seen.
            self._tracks[ti].seen_stamp = stamp
        for ti, trk in enumerate(self._tracks):
            if ti in assigned_tracks:
                trk.seen_stamp = stamp
                survivors.append(trk)
            elif ((trk.confirmed or trk.hits >= self.min_hits)
                  and stamp - trk.seen_stamp <= self.max_coast_s):
                # A track waiting only for its whole blob or its travel coasts too:
                # a far, slow vehicle whose blob flickers keeps where it started.
                self._record(trk, frame_index, stamp, trk.s[:2], False)
                survivors.append(trk)
            else:
                self._end(trk)
        self._tracks = survivors
        for bi in range(len(blobs)):
            if bi in assigned_blobs or bi in consumed or not on_road[bi]:
                continue
            if self._inside_track(blobs[bi:bi + 1]):
                continue
            box = np.array([blobs['x0'][bi], blobs['y0'][bi], blobs['w'][bi], blobs['h'][bi]],
                           np.float64)
            trk = _Track(np.array([x[bi], y[bi]]), (u[bi], v[bi]), box, stamp,
                         meas_cov[bi], (10.0 * self.gate_of(foot[bi])) ** 2)
            trk.add_footprint(foot[bi], bool(blobs['clipped'][bi]))
            trk.born_clipped = bool(blobs['clipped'][bi])
            if self._eligible(trk) and self._travelled(trk, trk.birth_z):
                trk.history.track_id = self._next_id
                self._next_id += 1
            self._record(trk, frame_index, stamp, np.array([x[bi], y[bi]]),
                         not bool(blobs['clipped'][bi]))
            self._tracks.append(trk)
        return self._vehicle_table()

    # -- steps ------------------------------------------------------------------------

    def _record(self, trk: _Track, frame: int, stamp: float, z: np.ndarray,
                measured: bool) -> None:
        """Record a track's frame with its live speed at the track's own scale."""
        footprint = trk.footprint if trk.footprints else float('nan')
        sigma = float(self.meas_sigma_of(footprint)) if math.isfinite(footprint) else 0.0
        accel = self.accel_of(footprint)[0] if math.isfinite(footprint) else 0.0
        trk.record(frame, stamp, z, measured, method=self.live_method,
                   meas_var=sigma ** 2, accel=accel, stable_sigma=self.stable_sigma)

    def _eligible(self, trk: _Track) -> bool:
        """
        Tell whether a track had ``min_hits`` frames and (``confirm_whole``) a whole blob.

        Parameters
        ----------
        trk : _Track
            The tentative track, updated with this frame's blob.

        Returns
        -------
        bool
            True when it may get an id, or continue a lost one (step 4).

        """
        return trk.hits >= self.min_hits and (not self.confirm_whole or trk.whole_footprints)

    def _travelled(self, trk: _Track, z: np.ndarray) -> bool:
        """
        Tell whether a track moved ``|z - z_0| >= confirm_travel * footprint`` (step 4).

        ``z_0`` is the track's first position, or with ``confirm_whole`` its
        first whole blob's.

        Parameters
        ----------
        trk : _Track
            The tentative track.
        z : numpy.ndarray
            This frame's measured road position.

        Returns
        -------
        bool
            Always True with ``confirm_travel`` 0.

        """
        if self.confirm_travel <= 0.0:
            return True
        footprint = trk.footprint if trk.footprints else float('nan')
        moved = math.hypot(z[0] - trk.birth_z[0], z[1] - trk.birth_z[1])
        return math.isfinite(footprint) and moved >= self.confirm_travel * footprint

    def _retire(self, trk: _Track) -> None:
        """
        Report a dead track: its history, less the frames it only coasted through.

        The frames after it was last seen are the filter's prediction alone
        (the vehicle had left, or the blob was never one); a track hidden in a
        merged blob is seen.
        """
        hist = trk.history
        keep = len(hist)
        while keep > 1 and hist.t[keep - 1] > trk.seen_stamp:
            keep -= 1
        hist.truncate(keep)
        self._finished.append(hist)

    def _end(self, trk: _Track) -> None:
        if not trk.confirmed:
            return
        if self.stitch_s > 0.0:
            self._lost.append(trk)
        else:
            self._retire(trk)

    def _stitch(self, trk: _Track) -> bool:
        """
        Continue a lost track with a track being confirmed (step 6); True if one was.

        The lost track's last filtered state ``(t_end, p_end, v_end)``
        predicts ``p = p_end + v_end (t_0 - t_end)`` at the new track's
        first stamp ``t_0``; the residual of its first position is split
        along and across the lost heading and must be within the tolerances.
        The lost track that fits best (sum of the residuals over their
        tolerances) gives its id and history; the new track keeps its state.
        """
        if not self._lost:
            return False
        new = trk.history
        t0, p0 = new.t[0], np.array([new.x[0], new.y[0]])
        v_new = trk.s[2:4]
        best, best_cost = None, math.inf
        for lost in self._lost:
            old = lost.history
            gap = t0 - old.t[-1]
            v_end = np.array([old.vx[-1], old.vy[-1]])
            speed, speed_new = float(np.hypot(*v_end)), float(np.hypot(*v_new))
            if gap <= 0.0 or min(speed, speed_new) <= 0.0 \
                    or max(speed, speed_new) > _STITCH_MAX_SPEED_RATIO * min(speed, speed_new):
                continue
            turn = math.degrees(math.acos(np.clip(v_end @ v_new / (speed * speed_new),
                                                  -1.0, 1.0)))
            if turn > _STITCH_MAX_TURN_DEG:
                continue
            heading = v_end / speed
            residual = p0 - (np.array([old.fx[-1], old.fy[-1]]) + v_end * gap)
            along = abs(float(residual @ heading))
            across = abs(float(residual[0] * -heading[1] + residual[1] * heading[0]))
            gate = self.gate_of(lost.footprint)
            tol_along = gate + _STITCH_SPEED_SHARE * speed * gap
            tol_across = 0.5 * gate
            if along <= tol_along and across <= tol_across:
                cost = along / tol_along + across / tol_across
                if cost < best_cost:
                    best, best_cost = lost, cost
        if best is None:
            return False
        self._lost.remove(best)
        old = best.history
        new.prepend(old)
        trk.distance += best.distance + math.hypot(new.fx[len(old)] - old.fx[-1],
                                                   new.fy[len(old)] - old.fy[-1])
        trk.birth_stamp = best.birth_stamp
        self.n_stitched += 1
        return True

    def _predicted_boxes(self, tracks: list[_Track]) -> np.ndarray:
        return np.array([_xyxy(trk.box) for trk in tracks], np.float64).reshape(-1, 4)

    def _split_merge(self, blobs: np.ndarray) -> tuple[np.ndarray, set, set]:
        """
        Merge a vehicle's split blob; find blobs that cover several vehicles.

        Returns the new blob table, the indices of tracks that coast through
        a merged blob, and the indices of blobs consumed by such merges.
        """
        tracks = [trk for trk in self._tracks if trk.hits >= 2]
        if not tracks or len(blobs) == 0:
            return blobs, set(), set()
        index_of = {id(trk): i for i, trk in enumerate(self._tracks)}
        pred = self._predicted_boxes(tracks)
        boxes = _boxes(blobs)
        share = _intersection(boxes, pred) / np.maximum(_area(boxes), 1e-9)[:, None]
        inside = share >= _INSIDE_SHARE                       # (blobs, tracks)
        # Split: several blobs inside one track's box and no other's.
        owners = inside.sum(axis=1)
        keep = np.ones(len(blobs), bool)
        merged = []
        for ti in range(len(tracks)):
            members = np.flatnonzero(inside[:, ti] & (owners == 1))
            if len(members) >= 2:
                # Only pieces close to each other are one vehicle's; a track
                # whose box still spans two vehicles of a lane (from a merged
                # blob) would otherwise merge them again on every frame.
                members = members[pieces_of_one(boxes[members])]
            if len(members) >= 2:
                merged.append(merge_blobs(blobs[members]))
                keep[members] = False
                self.n_split_frames += 1
        if merged:
            blobs = np.concatenate([blobs[keep]] + merged)
            boxes = _boxes(blobs)
        # Merge: one blob holding the predicted points of two or more
        # confirmed tracks (vehicles passing or side by side).
        coast_only: set = set()
        consumed: set = set()
        confirmed = [trk for trk in tracks if trk.confirmed]
        for bi in range(len(blobs)):
            b = boxes[bi]
            holders = [trk for trk in confirmed
                       if b[0] <= trk.box[0] + trk.box[2] / 2 <= b[2]
                       and b[1] <= trk.box[1] + trk.box[3] / 2 <= b[3]]
            if len(holders) >= 2:
                consumed.add(bi)
                coast_only.update(index_of[id(trk)] for trk in holders)
                self.n_merged_frames += 1
        return blobs, coast_only, consumed

    def _meas_cov(self, blobs: np.ndarray, u: np.ndarray, v: np.ndarray,
                  on_road: np.ndarray, footprint: np.ndarray, height: Any = 0.0) -> np.ndarray:
        """
        Return the ``(N, 2, 2)`` measurement covariances ``R`` of the blobs' road points.

        ``R = r^2 I + s^2 J J^T``: ``r`` the standard deviation of a road
        position (:meth:`meas_sigma_of` the footprint), ``s`` =
        ``meas_noise_px`` (pixels) through ``J = d(x, y)/d(u, v)`` of the
        mapping at the point on the plane ``height`` (central differences at
        +-1/2 px): a pixel of the far field spans metres along the view. Times
        ``_CLIPPED_NOISE_FACTOR`` for clipped blobs.
        """
        n = len(blobs)
        cov = np.zeros((n, 2, 2))
        sigma = np.where(np.isfinite(footprint), self.meas_sigma_of(footprint), 0.0)
        cov[:, 0, 0] = cov[:, 1, 1] = sigma ** 2
        if self.meas_noise_px > 0.0 and self.mapping is not None and n:
            jac = self._jacobian(np.where(on_road, u, 0.0), np.where(on_road, v, 0.0), height)
            cov += self.meas_noise_px ** 2 * jac @ np.transpose(jac, (0, 2, 1))
        factor = np.where(blobs['clipped'] > 0, _CLIPPED_NOISE_FACTOR, 1.0)
        return cov * factor[:, None, None]

    def _jacobian(self, u: np.ndarray, v: np.ndarray, height: Any) -> np.ndarray:
        """Return ``(N, 2, 2)`` ``d(x, y)/d(u, v)`` on the plane ``height`` (0 if not finite)."""
        if self.mapping is None:
            return np.broadcast_to(np.eye(2), (len(u), 2, 2)).copy()
        # One mapping call for the four points (u +- 1/2, v) and (u, v +- 1/2).
        n = len(u)
        shift = np.array([[0.5, 0.0], [-0.5, 0.0], [0.0, 0.5], [0.0, -0.5]])
        x, y = map_points(self.mapping, np.concatenate([u + du for du, _ in shift]),
                          np.concatenate([v + dv for _, dv in shift]), self.measure_point,
                          np.tile(np.broadcast_to(np.asarray(height, np.float64), (n,)), 4))
        x, y = x.reshape(4, n), y.reshape(4, n)
        jac = np.stack([np.stack([x[0] - x[1], x[2] - x[3]], axis=1),
                        np.stack([y[0] - y[1], y[2] - y[3]], axis=1)], axis=1)
        return np.where(np.isfinite(jac), jac, 0.0)         # (N, 2, 2): [dx/du dx/dv; ...]

    # -- scale: every distance and noise relative to the vehicle's footprint -------------

    def blob_footprints(self, blobs: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """
        Return the footprint size of each blob on the road, in road units.

        The blob's pixel area through the mapping's area scale at its measured
        point on the road plane, ``f = sqrt(A |det J|)`` with ``J = d(x, y)/d(u,
        v)`` on z = 0: the side of a square of the blob's road area. It is a
        vehicle's size as the camera sees it (flow spill included): toy cars
        and trucks differ by it, and so do their gates, noises and centroid
        heights. Without a mapping, ``sqrt(A)`` pixels. NaN where the point
        misses the road.

        Parameters
        ----------
        blobs : numpy.ndarray
            Blob table.
        u, v : numpy.ndarray
            Their measured image points.

        Returns
        -------
        numpy.ndarray
            ``(N,)`` footprint sizes.

        """
        if len(blobs) == 0:
            return np.zeros(0)
        area = blobs['area'].astype(np.float64)
        if self.mapping is None:
            return np.sqrt(area)
        x0, y0 = map_points(self.mapping, u, v, 'centroid', 0.0)
        ok = np.isfinite(x0) & np.isfinite(y0)
        jac = self._jacobian(np.where(ok, u, 0.0), np.where(ok, v, 0.0), 0.0)
        det = np.abs(jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0])
        size = np.sqrt(area * det)
        return np.where(ok & (size > 0), size, np.nan)

    def gate_of(self, footprint: Any) -> Any:
        """
        Return the association gate of a footprint size.

        Parameters
        ----------
        footprint : float or numpy.ndarray
            Footprint size(s), road units.

        Returns
        -------
        float or numpy.ndarray
            ``gate`` when set, else ``gate_footprints * footprint``.

        """
        return self.gate if self.gate > 0.0 else self.gate_footprints * footprint

    def meas_sigma_of(self, footprint: Any) -> Any:
        """
        Return the standard deviation of a measured road position.

        Parameters
        ----------
        footprint : float or numpy.ndarray
            Footprint size(s), road units.

        Returns
        -------
        float or numpy.ndarray
            ``meas_noise`` when set, else ``meas_noise_footprints * footprint``.

        """
        if self.meas_noise > 0.0:
            return self.meas_noise + 0.0 * np.asarray(footprint, np.float64)
        return self.meas_noise_footprints * np.asarray(footprint, np.float64)

    def accel_of(self, footprint: float) -> tuple[float, float]:
        """
        Return the process noise densities along and across the heading.

        Parameters
        ----------
        footprint : float
            The track's footprint size, road units.

        Returns
        -------
        tuple of float
            ``(q_a, q_l)``: ``accel_noise`` and ``lateral_accel_noise`` when
            set, else ``accel_noise_footprints * footprint^2`` (units^2/s^3).

        """
        relative = self.accel_noise_footprints * footprint ** 2
        along = self.accel_noise if self.accel_noise > 0.0 else relative
        across = self.lateral_accel_noise if self.lateral_accel_noise > 0.0 else along
        return along, across

    def height_of(self, footprint: Any) -> Any:
        """
        Return the height of the plane the measured point is mapped onto.

        Parameters
        ----------
        footprint : float or numpy.ndarray
            Footprint size(s), road units.

        Returns
        -------
        float or numpy.ndarray
            ``point_height_m`` when set, else ``point_height_footprints *
            footprint``; 0 for a mapping that knows only the road (a
            homography) and without a mapping. Used for ``centroid_at_height``.

        """
        value = np.asarray(footprint, np.float64)
        if not self._heights:
            return np.zeros_like(value)
        if self.point_height_m > 0.0:
            return np.full_like(value, self.point_height_m)
        return np.where(np.isfinite(value), self.point_height_footprints * value, 0.0)

    def _associate(self, blobs: np.ndarray, x: np.ndarray, y: np.ndarray, on_road: np.ndarray,
                   coast_only: set, meas_cov: np.ndarray, foot: np.ndarray,
                   image_points: tuple[np.ndarray, np.ndarray] | None = None
                   ) -> list[tuple[int, int]]:
        """
        Return (track index, blob index) pairs of the Hungarian assignment.

        With a footprint-relative centroid height each track's distances are
        to the blobs mapped on the plane of its own height (``image_points``,
        the blobs' measured points): a merged or cut blob, whose footprint
        and so whose own height differ from the vehicle's, is still
        compared where the track measures its vehicle.
        """
        if not self._tracks or len(blobs) == 0:
            return []
        pred_xy = np.array([trk.s[:2] for trk in self._tracks])
        dist = np.hypot(pred_xy[:, None, 0] - x[None, :], pred_xy[:, None, 1] - y[None, :])
        if (image_points is not None and self._heights and self.point_height_m <= 0.0
                and self.measure_point == 'centroid_at_height'):
            rows = np.array([ti for ti, trk in enumerate(self._tracks) if trk.footprints],
                            np.intp)
            if len(rows):
                # Every (track, blob) pair in one mapping call: the blobs' points on
                # each track's height plane.
                heights = self.height_of(np.array([self._tracks[ti].footprint for ti in rows]))
                u, v = (np.broadcast_to(a, (len(rows), len(blobs))).ravel() for a in image_points)
                xt, yt = map_points(self.mapping, u, v, self.measure_point,
                                    np.repeat(heights, len(blobs)))
                own = np.hypot(pred_xy[rows, 0, None] - xt.reshape(len(rows), -1),
                               pred_xy[rows, 1, None] - yt.reshape(len(rows), -1))
                dist[rows] = np.where(np.isfinite(own), own, dist[rows])
        pred = self._predicted_boxes(self._tracks)
        boxes = _boxes(blobs)
        inter = _intersection(pred, boxes)
        iou = inter / np.maximum(_area(pred)[:, None] + _area(boxes)[None, :] - inter, 1e-9)
        dist = np.where(on_road[None, :], dist, np.inf)
        gate = np.array([self.gate_of(trk.footprint) for trk in self._tracks])[:, None]
        allowed = (dist <= gate) | (iou >= max(self.min_iou, 1e-9))
        allowed &= on_road[None, :]
        if self.gate_sigma > 0.0:
            # Mahalanobis gate, d^2 = r^T S^-1 r <= gate_sigma^2 (clipped blobs
            # with their larger R), for tracks with a velocity (two points).
            xf, yf = np.where(on_road, x, 0.0), np.where(on_road, y, 0.0)
            for ti, trk in enumerate(self._tracks):
                if trk.hits >= 2:
                    allowed[ti] &= trk.mahalanobis(xf, yf, meas_cov) <= self.gate_sigma
        for ti in coast_only:
            allowed[ti, :] = False
        # Distances in units of each blob's own gate: tracks competing for one
        # blob compare on one scale, whatever their own gates.
        if self.gate > 0.0:
            scale = np.full(len(blobs), self.gate)
        else:
            scale = np.where(np.isfinite(foot) & (foot > 0), self.gate_of(foot), 1.0)
        cost = np.where(allowed, np.minimum(dist / scale[None, :], 1.0)
                        + self.iou_weight * (1.0 - iou), _FORBIDDEN)
        rows, cols = linear_sum_assignment(cost)
        return [(int(r), int(c)) for r, c in zip(rows, cols) if allowed[r, c]]

    def _hidden(self, blobs: np.ndarray, assigned: set) -> set:
        """
        Return the confirmed, unassigned tracks whose predicted point lies in a blob's box.

        With the Mahalanobis gate a track may refuse a merged blob that holds
        it (the merge's centroid lies in another lane): it is still seen there.
        """
        if self.gate_sigma <= 0.0 or len(blobs) == 0:
            return set()
        boxes = _boxes(blobs)
        hidden = set()
        for ti, trk in enumerate(self._tracks):
            if ti in assigned or not trk.confirmed:
                continue
            cu, cv = trk.box[0] + trk.box[2] / 2, trk.box[1] + trk.box[3] / 2
            if np.any((boxes[:, 0] <= cu) & (cu <= boxes[:, 2])
                      & (boxes[:, 1] <= cv) & (cv <= boxes[:, 3])):
                hidden.add(ti)
        return hidden

    def _inside_track(self, blob: np.ndarray) -> bool:
        """Return True when a blob lies mostly inside a confirmed track's box."""
        tracks = [trk for trk in self._tracks if trk.confirmed]
        if not tracks:
            return False
        box = _boxes(blob)
        share = _intersection(box, self._predicted_boxes(tracks))[0] / max(_area(box)[0], 1e-9)
        return bool(np.any(share >= _INSIDE_SHARE))

    def _vehicle_table(self) -> np.ndarray:
        live = [trk for trk in self._tracks if trk.confirmed]
        table = np.zeros(len(live), dtype=VEHICLE_DTYPE)
        for row, trk in zip(table, live):
            hist = trk.history
            row['x'], row['y'], row['z'] = trk.s[0], trk.s[1], 0.0
            row['vx'], row['vy'] = hist.live_vx[-1], hist.live_vy[-1]
            row['speed'] = hist.speed[-1]
            row['heading'] = hist.heading[-1]
            row['id'] = hist.track_id
            row['u'], row['v'] = hist.u[-1], hist.v[-1]
            row['age'] = hist.t[-1] - trk.birth_stamp
            row['distance'] = trk.distance
            row['measured'] = int(hist.measured[-1])
            row['speed_sigma'] = hist.speed_sigma[-1]
            row['heading_sigma'] = hist.heading_sigma[-1]
            row['stable'] = int(hist.stable[-1])
        return table
