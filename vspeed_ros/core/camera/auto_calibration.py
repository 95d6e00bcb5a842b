"""
Camera calibration from the traffic itself: vanishing points of the vehicles, one scale cue.

After Dubská et al. 2014 ("Automatic camera calibration for traffic
understanding") and Sochor et al. 2017 ("Traffic surveillance camera
calibration by 3D model bounding box alignment"):

1. **First vanishing point** (the direction of motion): moving image features
   (Shi-Tomasi corners inside the foreground of an OpenCV MOG2 background
   model) are tracked by pyramidal Lucas-Kanade; each long, straight track is
   a line, and vehicles on a straight road move on parallel 3-D lines, so
   the lines meet in ``vp1``. RANSAC on pairs of lines, then least squares
   on the sines of the angles between each track and the direction from its
   midpoint to ``vp1``.
2. **Second and third vanishing points**: line segments on the moving
   vehicles (``cv2.createLineSegmentDetector`` inside the foreground) that do
   not point at ``vp1`` are the vehicles' edges across the motion (``vp2``)
   and vertical (``vp3``). With the principal point ``c`` at the image centre
   and square pixels, the direction ``d1 = K^-1 vp1`` fixes everything but
   the focal length ``f`` and the angle ``psi`` of ``d2`` about ``d1``
   (``d2 . d1 = 0``, ``d3 = d1 x d2``: the orthogonality that gives
   ``f^2 = -(vp1 - c) . (vp2 - c)``). ``(f, psi)`` is found by a grid search
   maximising the edges' support of ``vp2`` or ``vp3`` (each segment counts
   for the nearer one, a truncated quadratic in the sine of its angle), then
   refined on a finer grid. Of ``d2`` and ``d3`` the road's up direction is the
   one that levels the horizon (the smaller roll).
3. **Scale** from one cue: the lane width (lane markings found across the
   road in a bird's-eye view of the median background: the most frequent
   spacing of adjacent markings), a measured distance between two road
   pixels, or the mean length of the vehicles seen.

The road frame: ``y`` along the motion (away from the camera), ``x`` across,
``z`` up, the camera at ``(x_c, 0, H)``: ``x_c = 0`` except with the lane
width cue, which puts ``x = 0`` on the lane marking nearest the camera's foot.
"""

from dataclasses import dataclass, field
import math
from typing import Any, Callable, Iterable

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.signal import find_peaks
from vspeed_ros.core.camera.camera import CameraModel
from vspeed_ros.core.camera.self_calibration import camera_geometry, focal_matrix, image_centre

#: Straight tracks needed for the first vanishing point.
MIN_TRACKS = 15
#: Line segments across the motion needed for the second vanishing point.
MIN_SEGMENTS = 40
#: Smallest share of the long tracks that must be straight.
MIN_STRAIGHT_SHARE = 0.4

# A track is a line when its points are within this many pixels (RMS) of
# the fitted line, or this share of its length.
_STRAIGHT_RMS_PX = 0.6
_STRAIGHT_RMS_SHARE = 0.01
# Inlier angle of a line to a vanishing point.
_VP1_INLIER_DEG = 2.0
_EDGE_INLIER_DEG = 1.0
# Elements per block of the edge score (a block stays in the CPU's cache).
_SCORE_BLOCK = 1 << 16
# Line segments: detected every this many frames, at least this share of
# the image diagonal long.
_SEGMENT_EVERY = 2
_SEGMENT_MIN_SHARE = 0.015
# Segments within this angle of the direction to vp1 are along the motion.
_ALONG_VP1_DEG = 6.0
# Vehicle regions (for the vehicle-length cue): collected every this many
# frames, at least this share of the image height tall.
_BLOB_EVERY = 2
_BLOB_MIN_SHARE = 0.03
#: Vehicles (tracks of measured regions) needed for the vehicle-length cue.
MIN_VEHICLES = 6
# Radial distortion: k1 searched on this grid (at a focal length of half the
# image diagonal). The tracks bend for other reasons too (camera shake, a
# curved road, features sliding on a vehicle's outline), so the lens guard
# asks the road lines of the background first (shake-free, straight in 3-D on
# a straight road; _ROAD_LINES_MIN of them or more): their k1 is applied when
# it makes them meet in one vanishing point better by _LINES_MIN_GAIN (mean
# square sine; robust_urban, k1 -0.2: 69 %; robust_highway, robust_shake,
# highway_oncoming, highway_cctv, urban: 0 to 6 %), and the tracks' k1 is
# refused when it makes them meet worse by _LINES_AGAINST (robust_shake 10 s:
# 1.28, 30 s: 1.46). Between the two (lines that barely depend on k1: urban's
# pass near the image centre, 1.11) the tracks decide: their k1 must lower
# their mean square residual to straight lines by _DISTORTION_MIN_GAIN (urban,
# k1 -0.28: 13 %; robust_highway 1 %), and each half of the footage's k1 the
# other half's by _HELD_OUT_MIN_GAIN (urban: 8 % and 19 %).
_DISTORTION_GRID = np.arange(-0.45, 0.1501, 0.025)
_DISTORTION_MIN_GAIN = 0.10
_ROAD_LINES_MIN = 8
_LINES_MIN_GAIN = 0.25
_LINES_AGAINST = 1.25
_HELD_OUT_MIN_GAIN = 0.05
# Background segments within this angle of the direction to the first
# vanishing point (of the tracks, before the lens is known) are road lines.
_ROAD_LINE_DEG = 6.0


class AutoCalibrationError(ValueError):
    """The footage does not determine the camera; the message says why."""


@dataclass
class Observations:
    """
    What the traffic of a clip shows: motion tracks, edges, a background.

    Attributes
    ----------
    width, height : int
        Image size.
    seconds : float
        Footage used, seconds.
    frames : int
        Frames read.
    tracks : list of numpy.ndarray
        ``(n, 2)`` image positions of each finished long track.
    track_times : list of float
        Time of each track's middle, seconds.
    segments : numpy.ndarray
        ``(S, 5)`` line segments on moving vehicles: ``u1, v1, u2, v2, t``.
    background : numpy.ndarray or None
        Median of sampled frames (BGR): the road without the vehicles.
    blobs : list of tuple
        ``(frame, hull)``: the convex hull (``(k, 2)``, full-size pixels) of
        each moving region (its shadow left out) clear of the image border,
        every ``_BLOB_EVERY`` frames.

    """

    width: int
    height: int
    seconds: float = 0.0
    frames: int = 0
    tracks: list = field(default_factory=list)
    track_times: list = field(default_factory=list)
    segments: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))
    background: np.ndarray | None = None
    blobs: list = field(default_factory=list)


@dataclass(frozen=True)
class MotionLines:
    """
    Straight tracks as image lines.

    Attributes
    ----------
    lines : numpy.ndarray
        ``(N, 3)`` lines ``a u + b v + c = 0``, ``a^2 + b^2 = 1``.
    midpoints : numpy.ndarray
        ``(N, 2)`` middle of each track.
    directions : numpy.ndarray
        ``(N, 2)`` unit direction of each track.
    lengths : numpy.ndarray
        ``(N,)`` length of each track, pixels.
    times : numpy.ndarray
        ``(N,)`` time of each track, seconds.
    n_long : int
        Long tracks seen (straight or not).

    """

    lines: np.ndarray
    midpoints: np.ndarray
    directions: np.ndarray
    lengths: np.ndarray
    times: np.ndarray
    n_long: int


@dataclass(frozen=True)
class AutoCalibration:
    """
    A camera found from the traffic.

    Attributes
    ----------
    camera : CameraModel
        ``K`` (principal point at the centre), pose, the metric scale applied.
    vp1, vp2, vp3 : numpy.ndarray
        Homogeneous vanishing points: motion, across, vertical.
    focal_sigma_px, pitch_sigma_deg : float
        Split-half standard deviations (the footage's two halves solved apart).
    scale_cue : dict
        The cue and what was measured for it.
    n_tracks, n_segments : int
        Straight tracks and edge segments used.
    vp1_rms_deg, edges_rms_deg : float
        RMS angle of the inlier tracks to ``vp1`` and of the inlier edges to
        ``vp2`` / ``vp3``.
    seconds : float
        Footage used.
    distortion : dict
        The radial distortion found from the tracks' curvature: ``k1`` (of
        the camera's plumb_bob model, at its focal length), ``k1_half_diagonal``
        (the same at a focal length of half the image diagonal),
        ``residual_ratio`` (the tracks' RMS pixel residual to their lines
        with it over that without) and ``applied``.

    """

    camera: CameraModel
    vp1: np.ndarray
    vp2: np.ndarray
    vp3: np.ndarray
    focal_sigma_px: float
    pitch_sigma_deg: float
    scale_cue: dict
    n_tracks: int
    n_segments: int
    vp1_rms_deg: float
    edges_rms_deg: float
    seconds: float
    distortion: dict = field(default_factory=dict)


# ------------------------------------------------------------------ observation
def observe_traffic(frames: Iterable[np.ndarray], fps: float, *, max_seconds: float = 60.0,
                    progress: Callable[[str], None] | None = None,
                    vehicle_regions: bool = True) -> Observations:
    """
    Track moving features, collect vehicle edges and the background of a clip.

    Parameters
    ----------
    frames : iterable of numpy.ndarray
        BGR frames.
    fps : float
        Frame rate (for the seconds of footage).
    max_seconds : float
        Stop after this much footage.
    progress : callable, optional
        Called with a progress line now and then.
    vehicle_regions : bool
        Collect the vehicles' outlines (``blobs``, a colour background
        model: only the vehicle-length cue needs them).

    Returns
    -------
    Observations
        Tracks, segments and background.

    """
    subtractor = cv2.createBackgroundSubtractorMOG2(history=300, varThreshold=25,
                                                    detectShadows=False)
    # The vehicles' regions (vehicle-length cue): a colour model (a car's
    # roof can match the road's grey), shadows labelled apart (127).
    colour_model = cv2.createBackgroundSubtractorMOG2(history=300, varThreshold=25,
                                                      detectShadows=True)
    lsd = cv2.createLineSegmentDetector()
    obs: Observations | None = None
    prev_small = None
    points = np.zeros((0, 1, 2), np.float32)
    paths: list[list] = []
    starts: list[int] = []
    samples: list[np.ndarray] = []
    segments: list[np.ndarray] = []
    max_frames = max(1, int(round(max_seconds * fps)))
    index = -1
    for index, image in enumerate(frames):
        if index >= max_frames:
            index -= 1
            break
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
        if obs is None:
            obs = Observations(width=gray.shape[1], height=gray.shape[0])
            # Tracking and the background model run on a frame about 320 px wide.
            scale = max(1, int(round(gray.shape[1] / 320)))
            min_track_px = 0.06 * math.hypot(*gray.shape)
            min_segment_px = max(8.0, _SEGMENT_MIN_SHARE * math.hypot(*gray.shape))
        small = cv2.resize(gray, (gray.shape[1] // scale, gray.shape[0] // scale),
                           interpolation=cv2.INTER_AREA) if scale > 1 else gray
        fg = subtractor.apply(small)
        fg = cv2.morphologyEx(fg, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        warm = index >= min(30, max_frames // 10)
        # Lucas-Kanade: carry the live tracks to this frame (forward-backward check).
        if prev_small is not None and len(points):
            nxt, st, _ = cv2.calcOpticalFlowPyrLK(prev_small, small, points, None,
                                                  winSize=(11, 11), maxLevel=3)
            back, st2, _ = cv2.calcOpticalFlowPyrLK(small, prev_small, nxt, None,
                                                    winSize=(11, 11), maxLevel=3)
            ok = (st.ravel() == 1) & (st2.ravel() == 1) & \
                (np.linalg.norm((back - points).reshape(-1, 2), axis=1) < 0.3)
            keep_points, keep_paths, keep_starts = [], [], []
            full = nxt.reshape(-1, 2) * scale + 0.5 * (scale - 1)
            for k in range(len(points)):
                if ok[k]:
                    paths[k].append(full[k].tolist())
                    keep_points.append(nxt[k])
                    keep_paths.append(paths[k])
                    keep_starts.append(starts[k])
                else:
                    _finish_track(obs, paths[k], starts[k], fps, min_track_px)
            points = np.array(keep_points, np.float32).reshape(-1, 1, 2)
            paths, starts = keep_paths, keep_starts
        if warm and index % 4 == 0 and len(points) < 300:
            # New corners on the moving parts, away from the live tracks.
            free = cv2.dilate(fg, np.ones((3, 3), np.uint8))
            for p in points.reshape(-1, 2):
                cv2.circle(free, (int(p[0]), int(p[1])), 4, 0, -1)
            corners = cv2.goodFeaturesToTrack(small, 300 - len(points), 0.01, 4,
                                              mask=free, blockSize=5)
            if corners is not None:
                corners = corners.astype(np.float32)
                points = np.concatenate([points, corners])
                full = corners.reshape(-1, 2) * scale + 0.5 * (scale - 1)
                paths += [[c.tolist()] for c in full]
                starts += [index] * len(corners)
        if warm and index % _SEGMENT_EVERY == 0 and np.count_nonzero(fg) > 50 // (scale * scale):
            _vehicle_segments(gray, fg, scale, lsd, min_segment_px, index / fps, segments)
        if vehicle_regions and image.ndim == 3:
            colour = cv2.resize(image, (small.shape[1], small.shape[0]),
                                interpolation=cv2.INTER_AREA) if scale > 1 else image
            labels = colour_model.apply(colour)
            if warm and index % _BLOB_EVERY == 0:
                _vehicle_blobs(labels, scale, index, obs.blobs)
        if index % max(1, int(fps)) == 0:
            samples.append(image.copy())
            if len(samples) > 60:
                samples = samples[::2]
        prev_small = small
        if progress is not None and index > 0 and index % max(1, int(10 * fps)) == 0:
            progress(f'{index / fps:.0f} s of footage read, {len(obs.tracks)} tracks, '
                     f'{sum(len(s) for s in segments)} edge segments')
    if obs is None:
        raise AutoCalibrationError('no frames could be read')
    for path, start in zip(paths, starts):
        _finish_track(obs, path, start, fps, min_track_px)
    obs.frames = index + 1
    obs.seconds = obs.frames / fps
    obs.segments = np.concatenate(segments) if segments else np.zeros((0, 5))
    if samples:
        obs.background = np.median(np.stack(samples), axis=0).astype(np.uint8)
    return obs


def _vehicle_segments(gray: np.ndarray, fg: np.ndarray, scale: int, lsd: Any,
                      min_length: float, t: float, out: list) -> None:
    """
    Detect line segments on the moving parts of a frame.

    Parameters
    ----------
    gray : numpy.ndarray
        Full-size grey frame.
    fg : numpy.ndarray
        Foreground mask of the working (downscaled) frame.
    scale : int
        Downscale factor of ``fg``.
    lsd : cv2.LineSegmentDetector
        The detector.
    min_length : float
        Shortest segment kept, full-size pixels.
    t : float
        Time of the frame, seconds.
    out : list
        Receives an ``(S, 5)`` array ``u1, v1, u2, v2, t``.

    """
    near = cv2.dilate(fg, np.ones((5, 5), np.uint8))
    ys, xs = np.nonzero(near)
    if len(xs) == 0:
        return
    # One crop around everything that moves (LSD costs in proportion to area).
    x0, x1 = max(0, xs.min() * scale - 4), min(gray.shape[1], (xs.max() + 1) * scale + 4)
    y0, y1 = max(0, ys.min() * scale - 4), min(gray.shape[0], (ys.max() + 1) * scale + 4)
    found = lsd.detect(gray[y0:y1, x0:x1])[0]
    if found is None:
        return
    s = found.reshape(-1, 4).astype(np.float64) + np.array([x0, y0, x0, y0])
    length = np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1])
    mid = (0.5 * (s[:, :2] + s[:, 2:]) / scale).astype(int)
    inside = near[np.clip(mid[:, 1], 0, near.shape[0] - 1),
                  np.clip(mid[:, 0], 0, near.shape[1] - 1)] > 0
    s = s[inside & (length >= min_length)]
    if len(s):
        out.append(np.column_stack([s, np.full(len(s), t)]))


def _vehicle_blobs(labels: np.ndarray, scale: int, index: int, out: list) -> None:
    """
    Collect the convex hulls of the moving regions of a frame, shadows left out.

    Parameters
    ----------
    labels : numpy.ndarray
        MOG2 output of the working frame (255 foreground, 127 shadow).
    scale : int
        Downscale factor of ``labels``.
    index : int
        Frame index.
    out : list
        Receives ``(index, hull)`` per region; ``hull`` is ``(k, 2)``,
        full-size pixels. Regions touching the image border are left out
        (the vehicle is not all in view).

    """
    mask = np.where(labels == 255, np.uint8(255), np.uint8(0))
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    h, w = mask.shape
    min_rows = max(4.0, _BLOB_MIN_SHARE * h)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    for k in range(1, n):
        x, y, bw, bh, area = stats[k]
        if bh < min_rows or area < 0.3 * bw * bh or x <= 1 or y <= 1 or \
                x + bw >= w - 1 or y + bh >= h - 1:
            continue
        ys, xs = np.nonzero(lab[y:y + bh, x:x + bw] == k)
        pts = np.column_stack([xs + x, ys + y]).astype(np.float32)
        hull = cv2.convexHull(pts).reshape(-1, 2).astype(np.float64)
        # Pixel squares: the hull of the region's pixel centres, grown by half
        # a working pixel, in full-size pixels.
        centre = hull.mean(axis=0)
        away = hull - centre
        away /= np.maximum(np.linalg.norm(away, axis=1, keepdims=True), 1e-9)
        out.append((index, (hull + 0.5 * away + 0.5) * scale - 0.5))


def _finish_track(obs: Observations, path: list, start: int, fps: float,
                  min_track_px: float) -> None:
    """
    Keep a finished track when it is long enough.

    Parameters
    ----------
    obs : Observations
        Collects the track.
    path : list
        ``[u, v]`` positions, one per frame.
    start : int
        Frame of its first position.
    fps : float
        Frame rate.
    min_track_px : float
        Shortest end-to-end displacement kept.

    """
    if len(path) < 8:
        return
    p = np.asarray(path, dtype=np.float64)
    if np.linalg.norm(p[-1] - p[0]) < min_track_px:
        return
    obs.tracks.append(p)
    obs.track_times.append((start + 0.5 * len(p)) / fps)


# ------------------------------------------------------------------ vanishing points
def motion_lines(obs: Observations) -> MotionLines:
    """
    Fit a line to each long track and keep the straight ones.

    Parameters
    ----------
    obs : Observations
        The clip's tracks.

    Returns
    -------
    MotionLines
        The straight tracks as lines.

    """
    rows = []
    for p, t in zip(obs.tracks, obs.track_times):
        centre = p.mean(axis=0)
        _, s, vt = np.linalg.svd(p - centre, full_matrices=False)
        direction = vt[0]
        length = float(np.ptp((p - centre) @ direction))
        rms = float(s[1] / math.sqrt(len(p))) if len(s) > 1 else 0.0
        if rms > max(_STRAIGHT_RMS_PX, _STRAIGHT_RMS_SHARE * length):
            rows.append(None)
            continue
        normal = np.array([-direction[1], direction[0]])
        rows.append((normal[0], normal[1], -normal @ centre, centre[0], centre[1],
                     direction[0], direction[1], length, t))
    good = np.array([r for r in rows if r is not None]).reshape(-1, 9)
    return MotionLines(good[:, 0:3], good[:, 3:5], good[:, 5:7], good[:, 7], good[:, 8],
                       len(rows))


def _sines(points_h: np.ndarray, midpoints: np.ndarray, directions: np.ndarray
           ) -> np.ndarray:
    """
    Sine of the angle between each segment and the direction to each vanishing point.

    Parameters
    ----------
    points_h : numpy.ndarray
        ``(K, 3)`` homogeneous vanishing points (``w = 0``: at infinity).
    midpoints, directions : numpy.ndarray
        ``(S, 2)`` segment midpoints and unit directions.

    Returns
    -------
    numpy.ndarray
        ``(K, S)`` absolute sines.

    """
    dx = points_h[:, None, 0] - points_h[:, None, 2] * midpoints[None, :, 0]
    dy = points_h[:, None, 1] - points_h[:, None, 2] * midpoints[None, :, 1]
    norm = np.hypot(dx, dy) + 1e-300
    return np.abs(directions[None, :, 0] * dy - directions[None, :, 1] * dx) / norm


def _to_sphere(p: np.ndarray, centre: tuple, scale: float) -> np.ndarray:
    """
    Normalise a homogeneous image point: centred, scaled, unit norm.

    Parameters
    ----------
    p : numpy.ndarray
        ``(3,)`` homogeneous pixel.
    centre : tuple of float
        Image centre.
    scale : float
        Pixel scale.

    Returns
    -------
    numpy.ndarray
        ``(3,)`` unit vector.

    """
    q = np.array([(p[0] - centre[0] * p[2]) / scale, (p[1] - centre[1] * p[2]) / scale, p[2]])
    return q / np.linalg.norm(q)


def _from_sphere(q: np.ndarray, centre: tuple, scale: float) -> np.ndarray:
    """
    Undo :func:`_to_sphere`.

    Parameters
    ----------
    q : numpy.ndarray
        ``(3,)`` normalised point.
    centre : tuple of float
        Image centre.
    scale : float
        Pixel scale.

    Returns
    -------
    numpy.ndarray
        ``(3,)`` homogeneous pixel (``w >= 0``).

    """
    p = np.array([q[0] * scale + centre[0] * q[2], q[1] * scale + centre[1] * q[2], q[2]])
    return p if p[2] >= 0 else -p


def first_vanishing_point(lines: MotionLines, centre: tuple, scale: float,
                          rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
    """
    Find the point the motion lines meet in: RANSAC, then least squares.

    Parameters
    ----------
    lines : MotionLines
        Straight tracks.
    centre : tuple of float
        Image centre (conditioning).
    scale : float
        Pixel scale (conditioning).
    rng : numpy.random.Generator
        Random numbers for RANSAC.

    Returns
    -------
    tuple
        ``(vp1, inliers, rms_deg)``: homogeneous point, boolean mask of the
        inlier tracks, RMS angle of the inliers.

    """
    n = len(lines.lines)
    threshold = math.sin(math.radians(_VP1_INLIER_DEG))
    best, best_score = None, -1.0
    for _ in range(400):
        i, j = rng.choice(n, 2, replace=False)
        p = np.cross(lines.lines[i], lines.lines[j])
        if np.linalg.norm(p) < 1e-12:
            continue
        s = _sines(p[None, :], lines.midpoints, lines.directions)[0]
        score = float(np.sum(lines.lengths * np.clip(1.0 - (s / threshold) ** 2, 0.0, None)))
        if score > best_score:
            best, best_score = p, score
    inliers = _sines(best[None, :], lines.midpoints, lines.directions)[0] < threshold

    vp1 = refine_vanishing_point(best, lines.midpoints[inliers], lines.directions[inliers],
                                 lines.lengths[inliers], centre, scale)
    s = _sines(vp1[None, :], lines.midpoints, lines.directions)[0]
    inliers = s < threshold
    rms = math.degrees(math.asin(float(np.sqrt(np.mean(s[inliers] ** 2))))) \
        if np.any(inliers) else math.nan
    return vp1, inliers, rms


def refine_vanishing_point(p0: np.ndarray, midpoints: np.ndarray, directions: np.ndarray,
                           lengths: np.ndarray, centre: tuple, scale: float) -> np.ndarray:
    """
    Refine a vanishing point on lines: least squares of ``L sin(angle)``.

    A line of length ``L`` gives its direction to about ``1 / L``, so each
    line's sine (the angle between it and the direction from its midpoint to
    the point) is weighted by ``L``; soft-L1 loss. The point moves on the
    sphere of normalised homogeneous pixels (it may go to infinity).

    Parameters
    ----------
    p0 : numpy.ndarray
        Initial homogeneous point.
    midpoints, directions : numpy.ndarray
        ``(N, 2)`` line midpoints and unit directions.
    lengths : numpy.ndarray
        ``(N,)`` line lengths, pixels.
    centre : tuple of float
        Image centre (conditioning).
    scale : float
        Pixel scale (conditioning).

    Returns
    -------
    numpy.ndarray
        Homogeneous point.

    """
    def point(x: np.ndarray) -> np.ndarray:
        q = np.array([math.cos(x[0]) * math.cos(x[1]), math.cos(x[0]) * math.sin(x[1]),
                      math.sin(x[0])])
        return _from_sphere(q, centre, scale)

    def residuals(x: np.ndarray) -> np.ndarray:
        return _sines(point(x)[None, :], midpoints, directions)[0] * lengths

    q0 = _to_sphere(p0, centre, scale)
    x0 = np.array([math.asin(np.clip(q0[2], -1.0, 1.0)), math.atan2(q0[1], q0[0])])
    f_scale = math.sin(math.radians(_VP1_INLIER_DEG)) * float(np.median(lengths))
    return point(least_squares(residuals, x0, loss='soft_l1', f_scale=f_scale).x)


def road_lines(background: np.ndarray, vp1: np.ndarray) -> tuple:
    """
    Return the long straight lines of the empty road that point at ``vp1``.

    Lane markings and kerbs run along the traffic: their segments (LSD on
    the median background, at least 4 % of the image diagonal long, within
    :data:`_VP1_INLIER_DEG` of the direction to ``vp1``) pin ``vp1`` down
    better than the vehicles' tracks, which converge at a shallow angle.

    Parameters
    ----------
    background : numpy.ndarray
        BGR median background.
    vp1 : numpy.ndarray
        Homogeneous first vanishing point from the tracks.

    Returns
    -------
    tuple of numpy.ndarray
        ``(midpoints, directions, lengths)``.

    """
    gray = cv2.cvtColor(background, cv2.COLOR_BGR2GRAY)
    found = cv2.createLineSegmentDetector().detect(gray)[0]
    if found is None:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
    seg = found.reshape(-1, 4).astype(np.float64)
    vec = seg[:, 2:] - seg[:, :2]
    length = np.linalg.norm(vec, axis=1)
    keep = length >= 0.04 * math.hypot(*gray.shape)
    mid, dirs, length = 0.5 * (seg[keep, :2] + seg[keep, 2:]), vec[keep] / length[keep, None], \
        length[keep]
    close = _sines(vp1[None, :], mid, dirs)[0] < math.sin(math.radians(_VP1_INLIER_DEG))
    return mid[close], dirs[close], length[close]


def _frame(d1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Return two unit vectors completing ``d1`` to an orthonormal basis.

    Parameters
    ----------
    d1 : numpy.ndarray
        ``(3,)`` unit vector.

    Returns
    -------
    tuple of numpy.ndarray
        ``(e1, e2)``.

    """
    helper = np.array([0.0, 1.0, 0.0]) if abs(d1[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(d1, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(d1, e1)


def _directions(vp1: np.ndarray, f: float, psi: np.ndarray, centre: tuple) -> tuple:
    """
    Return the orthogonal directions ``d1``, ``d2(psi)``, ``d3(psi)`` for a focal length.

    Parameters
    ----------
    vp1 : numpy.ndarray
        Homogeneous first vanishing point.
    f : float
        Focal length, pixels.
    psi : numpy.ndarray
        ``(P,)`` angles of ``d2`` about ``d1``.
    centre : tuple of float
        Principal point.

    Returns
    -------
    tuple
        ``d1`` ``(3,)``, ``d2`` and ``d3`` ``(P, 3)``.

    """
    d1 = np.array([vp1[0] - centre[0] * vp1[2], vp1[1] - centre[1] * vp1[2], f * vp1[2]])
    d1 /= np.linalg.norm(d1)
    if d1[2] < 0:
        d1 = -d1
    e1, e2 = _frame(d1)
    d2 = np.cos(psi)[:, None] * e1[None, :] + np.sin(psi)[:, None] * e2[None, :]
    d3 = np.cross(d1[None, :], d2)
    return d1, d2, d3


def _edge_score(vp1: np.ndarray, f: float, psi: np.ndarray, centre: tuple,
                mid: np.ndarray, dirs: np.ndarray, weights: np.ndarray,
                threshold: float) -> np.ndarray:
    """
    Support of the edges for ``vp2`` and ``vp3`` at each ``psi`` (one focal length).

    Parameters
    ----------
    vp1 : numpy.ndarray
        Homogeneous first vanishing point.
    f : float
        Focal length.
    psi : numpy.ndarray
        ``(P,)`` angles.
    centre : tuple of float
        Principal point.
    mid, dirs : numpy.ndarray
        ``(S, 2)`` segment midpoints and directions.
    weights : numpy.ndarray
        ``(S,)`` segment weights (lengths).
    threshold : float
        Inlier sine.

    Returns
    -------
    numpy.ndarray
        ``(P,)`` scores.

    """
    K = focal_matrix(f, centre)
    _, d2, d3 = _directions(vp1, f, psi, centre)
    # sin^2 = (l . p)^2 / |p_xy - w m|^2 with l the segment's line (unit
    # normal): both are products of a vanishing point's and a segment's
    # features, so whole blocks of psi are two matrix products.
    lines = np.column_stack([-dirs[:, 1], dirs[:, 0],
                             dirs[:, 1] * mid[:, 0] - dirs[:, 0] * mid[:, 1]]).T
    spots = np.stack([np.ones(len(mid)), -2.0 * mid[:, 0], -2.0 * mid[:, 1],
                      np.sum(mid * mid, axis=1)])
    points = np.concatenate([d2 @ K.T, d3 @ K.T])
    quad = np.column_stack([points[:, 0] ** 2 + points[:, 1] ** 2, points[:, 0] * points[:, 2],
                            points[:, 1] * points[:, 2], points[:, 2] ** 2])
    n = len(psi)
    scores = np.empty(n)
    block = max(1, _SCORE_BLOCK // max(1, len(mid)))
    for a in range(0, n, block):
        b = min(n, a + block)
        rows = np.r_[a:b, n + a:n + b]
        cross = points[rows] @ lines
        cross *= cross
        cross /= quad[rows] @ spots + 1e-300
        square = np.minimum(cross[:b - a], cross[b - a:])
        square *= -1.0 / threshold ** 2
        square += 1.0
        np.maximum(square, 0.0, out=square)
        scores[a:b] = square @ weights
    return scores


def second_vanishing_point(vp1: np.ndarray, segments: np.ndarray, width: int, height: int
                           ) -> tuple[float, float, float, int]:
    """
    Find the focal length and the angle of ``d2`` about ``d1`` from the vehicles' edges.

    Parameters
    ----------
    vp1 : numpy.ndarray
        Homogeneous first vanishing point.
    segments : numpy.ndarray
        ``(S, >= 4)`` segments ``u1, v1, u2, v2``.
    width, height : int
        Image size.

    Returns
    -------
    tuple
        ``(f, psi, rms_deg, n_inliers)``.

    Raises
    ------
    AutoCalibrationError
        If too few segments are across the motion.

    """
    centre = image_centre(width, height)
    seg = np.asarray(segments, dtype=np.float64)
    mid = 0.5 * (seg[:, :2] + seg[:, 2:4])
    vec = seg[:, 2:4] - seg[:, :2]
    length = np.linalg.norm(vec, axis=1)
    dirs = vec / length[:, None]
    along = _sines(vp1[None, :], mid, dirs)[0] < math.sin(math.radians(_ALONG_VP1_DEG))
    mid, dirs, length = mid[~along], dirs[~along], length[~along]
    if len(mid) < MIN_SEGMENTS:
        raise AutoCalibrationError(
            f'no second vanishing point: only {len(mid)} edge segments of moving vehicles '
            f'lie across the motion (at least {MIN_SEGMENTS} are needed)')
    if len(mid) > 20000:
        keep = np.random.default_rng(0).choice(len(mid), 20000, replace=False)
        mid, dirs, length = mid[keep], dirs[keep], length[keep]
    threshold = math.sin(math.radians(_EDGE_INLIER_DEG))
    diagonal = math.hypot(width, height)
    f_grid = diagonal * np.exp(np.linspace(math.log(0.2), math.log(5.0), 90))
    psi_grid = np.linspace(0.0, math.pi, 180, endpoint=False)
    scores = np.array([_edge_score(vp1, f, psi_grid, centre, mid, dirs, length, threshold)
                       for f in f_grid])
    i, j = np.unravel_index(int(np.argmax(scores)), scores.shape)
    f, psi = float(f_grid[i]), float(psi_grid[j])
    # Finer grids about the best cell.
    for df, dpsi in ((0.04, math.radians(1.0)), (0.008, math.radians(0.2))):
        fs = f * np.exp(np.linspace(-2.5 * df, 2.5 * df, 11))
        ps = psi + np.linspace(-2.5 * dpsi, 2.5 * dpsi, 11)
        local = np.array([_edge_score(vp1, g, ps, centre, mid, dirs, length, threshold)
                          for g in fs])
        a, b = np.unravel_index(int(np.argmax(local)), local.shape)
        f, psi = float(fs[a]), float(ps[b])
    # Least squares on the inliers, each edge to the vanishing point it is
    # nearer to (robust loss: an edge of neither barely counts).
    K = focal_matrix(f, centre)
    _, d2, d3 = _directions(vp1, f, np.array([psi]), centre)
    s2, s3 = _sines(d2 @ K.T, mid, dirs)[0], _sines(d3 @ K.T, mid, dirs)[0]
    use = np.minimum(s2, s3) < threshold
    to_vp2 = (s2 <= s3)[use]
    # An edge of length L gives its angle to about 1 / L: weight L.
    m, dd, w = mid[use], dirs[use], length[use]

    def residuals(x: np.ndarray) -> np.ndarray:
        g = math.exp(x[0])
        _, e2, e3 = _directions(vp1, g, np.array([x[1]]), centre)
        Kg = focal_matrix(g, centre)
        r2, r3 = _sines(e2 @ Kg.T, m, dd)[0], _sines(e3 @ Kg.T, m, dd)[0]
        return np.where(to_vp2, r2, r3) * w

    if len(m) >= 3:
        x = least_squares(residuals, [math.log(f), psi], loss='soft_l1',
                          f_scale=threshold * float(np.median(w))).x
        if 0.5 * f < math.exp(x[0]) < 2.0 * f:
            f, psi = math.exp(float(x[0])), float(x[1])
    K = focal_matrix(f, centre)
    _, d2, d3 = _directions(vp1, f, np.array([psi]), centre)
    s = np.minimum(_sines(d2 @ K.T, mid, dirs), _sines(d3 @ K.T, mid, dirs))[0]
    inliers = s < threshold
    if np.count_nonzero(inliers) < MIN_SEGMENTS:
        raise AutoCalibrationError(
            f'no second vanishing point: only {np.count_nonzero(inliers)} edge segments '
            f'agree on one (at least {MIN_SEGMENTS} are needed)')
    rms = math.degrees(math.asin(float(np.sqrt(np.mean(s[inliers] ** 2)))))
    return f, psi % math.pi, rms, int(np.count_nonzero(inliers))


def rotation_from_directions(d1: np.ndarray, d2: np.ndarray, d3: np.ndarray,
                             rays: np.ndarray) -> np.ndarray:
    """
    Build the road-to-camera rotation from three orthogonal directions.

    The road's up direction is whichever of ``d2``, ``d3`` gives the smaller
    roll, its sign such that the rays of the tracks go down to the road;
    ``y`` is ``d1`` pointing away from the camera, ``x = y x z``.

    Parameters
    ----------
    d1, d2, d3 : numpy.ndarray
        ``(3,)`` unit directions in the camera frame (motion, two across it).
    rays : numpy.ndarray
        ``(N, 3)`` camera rays of image points on the vehicles.

    Returns
    -------
    numpy.ndarray
        ``(3, 3)`` rotation, ``x_cam = R x_road + t``.

    """
    candidates = []
    for up, other in ((d2, d3), (d3, d2)):
        if np.mean(rays @ up < 0.0) < 0.5:
            up = -up
        roll = abs(math.atan2(-up[0], -up[1]))
        candidates.append((roll, up))
    up = min(candidates, key=lambda c: c[0])[1]
    y_axis = d1 if d1[2] >= 0 else -d1
    x_axis = np.cross(y_axis, up)
    R = np.column_stack([x_axis, y_axis, up])
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


# ------------------------------------------------------------------ scale
def lane_spacing(background: np.ndarray, camera: CameraModel,
                 x_range: tuple[float, float] | None = None) -> dict:
    """
    Measure the spacing of the lane markings across the road, in the camera's units.

    The median background is resampled to a bird's-eye view of the road
    (``x`` across, ``y`` along, on the camera's unit scale); the 85th
    percentile of each column, less a running median, peaks at the
    markings; the most frequent spacing of adjacent peaks is the lane width.
    The near road (image rows 45-98 % of the height, to the 60th percentile
    of its distance) is looked at first; when it shows two markings or
    fewer, a longer stretch (rows 30-98 %, to the 80th percentile) is looked
    at too, and the one with more markings is kept: a dashed separator (a
    3 m dash every 12 m) may have no dash in the near road (robust_urban,
    whose two lanes between the edge lines were then read as one), while the
    far road of a distorting lens reads the spacing a little narrower
    (urban: height 6.31 m for 6.50 on the longer stretch, 6.44 m on the
    near one).

    Parameters
    ----------
    background : numpy.ndarray
        BGR median background.
    camera : CameraModel
        The camera at unit height (``H = 1``).
    x_range : tuple of float, optional
        Lateral extent of the traffic (camera units): markings are looked
        for only there (the verge's texture is not a marking).

    Returns
    -------
    dict
        ``spacing`` (camera units), ``markings`` (peak positions),
        ``lane_markings`` (those at either end of an agreeing spacing),
        ``count`` (spacings agreeing).

    Raises
    ------
    AutoCalibrationError
        If fewer than two lane markings are found.

    """
    try:
        near = _lane_spacing_window(background, camera, x_range, 0.45, 60.0)
    except AutoCalibrationError as err:
        near, failure = None, err
    if near is not None and len(near['markings']) >= 3:
        return near
    try:
        far = _lane_spacing_window(background, camera, x_range, 0.3, 80.0)
    except AutoCalibrationError:
        if near is None:
            raise failure
        return near
    return far if near is None or len(far['markings']) > len(near['markings']) else near


def _lane_spacing_window(background: np.ndarray, camera: CameraModel,
                         x_range: tuple[float, float] | None, top: float,
                         far: float) -> dict:
    """
    Measure the spacing of the lane markings in one stretch of road.

    Parameters
    ----------
    background : numpy.ndarray
        BGR median background.
    camera : CameraModel
        The camera at unit height.
    x_range : tuple of float or None
        Lateral extent of the traffic (camera units).
    top : float
        First image row looked at, a share of the image height.
    far : float
        Percentile of the road distance of those rows the stretch reaches.

    Returns
    -------
    dict
        As :func:`lane_spacing`.

    Raises
    ------
    AutoCalibrationError
        If fewer than two lane markings are found.

    """
    gray = cv2.cvtColor(background, cv2.COLOR_BGR2GRAY).astype(np.float32)
    h, w = gray.shape
    # The road of the image rows from ``top`` to 98 % of the height.
    rows = np.linspace(top * h, 0.98 * (h - 1), 24)
    us = np.linspace(0.0, w - 1.0, 48)
    uu, vv = np.meshgrid(us, rows)
    x, y = camera.image_to_road(uu.ravel(), vv.ravel())
    ok = np.isfinite(x)
    if np.count_nonzero(ok) < 20:
        raise AutoCalibrationError('lane width: the lower image does not see the road')
    y_lo, y_hi = np.percentile(y[ok], [5, far])
    x_lo, x_hi = np.percentile(x[ok], [1, 99])
    if x_range is not None:
        x_lo, x_hi = max(x_lo, x_range[0]), min(x_hi, x_range[1])
    # Cell: the lateral footprint of a pixel in the middle of that range.
    um, vm = camera.road_to_image(np.array([0.0, 0.01]) + 0.5 * (x_lo + x_hi),
                                  np.full(2, 0.5 * (y_lo + y_hi)))
    cell = 0.01 / max(math.hypot(um[1] - um[0], vm[1] - vm[0]), 1e-9) * 0.7
    nx = int(min(2000, max(50, (x_hi - x_lo) / cell)))
    ny = int(min(800, max(20, (y_hi - y_lo) / cell / 2)))
    gx, gy = np.meshgrid(np.linspace(x_lo, x_hi, nx), np.linspace(y_lo, y_hi, ny))
    u, v = camera.road_to_image(gx.ravel(), gy.ravel())
    inside = np.isfinite(u) & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
    bird = cv2.remap(gray, np.where(inside, u, -1).reshape(ny, nx).astype(np.float32),
                     np.where(inside, v, -1).reshape(ny, nx).astype(np.float32),
                     cv2.INTER_LINEAR, borderValue=np.nan)
    bird[~inside.reshape(ny, nx)] = np.nan
    valid = np.sum(np.isfinite(bird), axis=0) >= max(5, ny // 4)
    profile = np.full(nx, np.nan)
    profile[valid] = np.nanpercentile(bird[:, valid], 85, axis=0)
    filled = np.where(np.isfinite(profile), profile, np.nanmedian(profile))
    window = max(5, nx // 12) | 1
    pad = np.pad(filled, window // 2, mode='edge')
    base = np.array([np.median(pad[k:k + window]) for k in range(nx)])
    detail = np.where(valid, filled - base, 0.0)
    noise = 1.4826 * np.median(np.abs(detail[valid] - np.median(detail[valid]))) + 1.0
    peaks, _ = find_peaks(detail, height=max(12.0, 4.0 * noise), distance=3)
    # A kerb or a verge's edge peaks too, but far less than paint: peaks under
    # a quarter of the strongest are not markings (highway_oncoming's kerb, 16
    # against the lines' 78 - 94 grey levels, was taken for a lane line).
    peaks = peaks[detail[peaks] >= 0.25 * detail[peaks].max()] if len(peaks) else peaks
    xs = np.linspace(x_lo, x_hi, nx)[peaks]
    if len(xs) < 2:
        raise AutoCalibrationError(f'lane width: found {len(xs)} lane markings across the '
                                   f'road in the background (2 or more are needed); give '
                                   f'--reference or --vehicle-length instead')
    # A double line (two peaks closer than a quarter of the median gap) is
    # one marking at their middle.
    close = 0.25 * float(np.median(np.diff(xs)))
    groups = [[xs[0]]]
    for x in xs[1:]:
        if x - groups[-1][-1] < close:
            groups[-1].append(x)
        else:
            groups.append([x])
    xs = np.array([np.mean(g) for g in groups])
    if len(xs) < 2:
        raise AutoCalibrationError('lane width: found one lane marking across the road in '
                                   'the background (2 or more are needed); give '
                                   '--reference instead')
    gaps = np.diff(xs)
    # The most frequent gap (agreeing within 8 %) is the lane width.
    counts = [np.sum(np.abs(gaps / g - 1.0) < 0.08) for g in gaps]
    best = int(np.argmax(np.array(counts) + 1e-6 * gaps))
    agree = np.abs(gaps / gaps[best] - 1.0) < 0.08
    # The markings at either end of an agreeing gap: the lane lines.
    lane = np.zeros(len(xs), dtype=bool)
    lane[:-1] |= agree
    lane[1:] |= agree
    return {'spacing': float(np.median(gaps[agree])), 'markings': xs.tolist(),
            'lane_markings': xs[lane].tolist(), 'count': int(np.count_nonzero(agree))}


def reference_scale(camera: CameraModel, pixels: np.ndarray) -> float:
    """
    Return the distance between two road pixels for the camera at unit height.

    Parameters
    ----------
    camera : CameraModel
        Camera at ``H = 1``.
    pixels : numpy.ndarray
        ``(2, 2)`` pixels.

    Returns
    -------
    float
        Distance in camera units.

    Raises
    ------
    AutoCalibrationError
        If a pixel is above the horizon.

    """
    x, y = camera.image_to_road(pixels[:, 0], pixels[:, 1])
    if not np.all(np.isfinite(x)):
        raise AutoCalibrationError('--reference: a pixel is above the horizon found from '
                                   'the traffic')
    return float(math.hypot(x[1] - x[0], y[1] - y[0]))


# ------------------------------------------------------------------ lens distortion
def _half_diagonal_camera(width: int, height: int, k1: float) -> CameraModel:
    """
    Return a camera of focal length half the image diagonal with radial distortion ``k1``.

    Parameters
    ----------
    width, height : int
        Image size.
    k1 : float
        plumb_bob ``k1`` at that focal length.

    Returns
    -------
    CameraModel
        Principal point at the image centre, identity pose.

    """
    s = 0.5 * math.hypot(width, height)
    K = focal_matrix(s, image_centre(width, height))
    return CameraModel(K, [k1, 0.0, 0.0, 0.0, 0.0], np.eye(3), [0.0, 0.0, 1.0], width, height)


def _undistorter(width: int, height: int, k1: float) -> Callable[[np.ndarray], np.ndarray]:
    """
    Return the map from observed pixels to those of the same camera without distortion.

    Parameters
    ----------
    width, height : int
        Image size.
    k1 : float
        plumb_bob ``k1`` at a focal length of half the image diagonal.

    Returns
    -------
    callable
        ``(N, 2)`` pixels -> ``(N, 2)`` pixels of the pinhole camera with
        that focal length.

    """
    cam = _half_diagonal_camera(width, height, k1)
    s, c = cam.K[0, 0], np.asarray(image_centre(width, height))

    def undistort(p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        if k1 == 0.0 or len(p) == 0:
            return p.copy()
        x, y = cam.undistort_normalized(p[:, 0], p[:, 1])
        return np.column_stack([x, y]) * s + c

    return undistort


def _undistortion_jacobian(undistorted: np.ndarray, width: int, height: int,
                           k1: float) -> np.ndarray:
    """
    Return the Jacobian of the undistortion at each point, in closed form.

    With ``p = c + s x (1 + k1 |x|^2)`` (observed) and ``q = c + s x``
    (undistorted; ``s`` half the image diagonal), ``dp / dq = a I + b x x^T``
    with ``a = 1 + k1 |x|^2``, ``b = 2 k1``; its inverse is
    ``(I - b x x^T / (a + b |x|^2)) / a``.

    Parameters
    ----------
    undistorted : numpy.ndarray
        ``(N, 2)`` undistorted pixels ``q``.
    width, height : int
        Image size.
    k1 : float
        plumb_bob ``k1`` at a focal length of half the image diagonal.

    Returns
    -------
    numpy.ndarray
        ``(N, 2, 2)``: ``dq / dp`` (row ``i``, column ``j``: ``dq_j / dp_i``;
        the matrix is symmetric).

    """
    s = 0.5 * math.hypot(width, height)
    x = (undistorted - np.asarray(image_centre(width, height))) / s
    r2 = np.sum(x * x, axis=1)
    a = 1.0 + k1 * r2
    b = 2.0 * k1
    outer = x[:, :, None] * x[:, None, :]
    jinv = np.eye(2)[None] - (b / (a + b * r2))[:, None, None] * outer
    return jinv / a[:, None, None]


def track_curvature_cost(tracks: list, width: int, height: int, k1: float) -> float:
    """
    Return the tracks' mean square residual to straight lines once ``k1`` is undone.

    Each track is undistorted, fitted with a line (SVD), and its residuals
    are taken back to observed pixels through the undistortion's Jacobian
    (``e / |J^T n|``), where the tracking noise is: a residual in the
    undistorted image would favour the stretch of a barrel correction.

    Parameters
    ----------
    tracks : list of numpy.ndarray
        ``(n, 2)`` observed track positions.
    width, height : int
        Image size.
    k1 : float
        plumb_bob ``k1`` at a focal length of half the image diagonal.

    Returns
    -------
    float
        Mean over the tracks of their mean square residual, observed pixels^2.

    """
    undistort = _undistorter(width, height, k1)
    allp = np.concatenate(tracks)
    u = undistort(allp)
    jinv = _undistortion_jacobian(u, width, height, k1)
    counts = np.array([len(t) for t in tracks])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    which = np.repeat(np.arange(len(tracks)), counts)
    # Each track's line (total least squares): its normal is the minor axis
    # of the 2x2 scatter of its points.
    q = u - (np.add.reduceat(u, starts, axis=0) / counts[:, None])[which]
    sxx = np.add.reduceat(q[:, 0] * q[:, 0], starts)
    sxy = np.add.reduceat(q[:, 0] * q[:, 1], starts)
    syy = np.add.reduceat(q[:, 1] * q[:, 1], starts)
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    normal = np.column_stack([-np.sin(theta), np.cos(theta)])[which]
    scale = np.linalg.norm(np.einsum('nij,nj->ni', jinv, normal), axis=1)
    square = (np.sum(q * normal, axis=1) / np.maximum(scale, 1e-12)) ** 2
    return float(np.mean(np.add.reduceat(square, starts) / counts))


def _grid_minimum(cost: Callable[[float], float], low: float = -math.inf
                  ) -> tuple[float, float, float]:
    """
    Minimise a cost of ``k1`` on the distortion grid, refined by a parabola.

    Parameters
    ----------
    cost : callable
        ``k1 -> cost``.
    low : float
        Only the grid's values from ``low`` up are tried.

    Returns
    -------
    tuple of float
        ``(k1, cost(k1), cost(0))``.

    """
    grid = _DISTORTION_GRID[_DISTORTION_GRID >= low - 1e-12]
    costs = np.array([cost(float(k)) for k in grid])
    best = int(np.argmin(costs))
    k = float(grid[best])
    if 0 < best < len(grid) - 1:
        c0, c1, c2 = costs[best - 1:best + 2]
        denom = c0 - 2.0 * c1 + c2
        if denom > 0:
            k += 0.5 * (c0 - c2) / denom * float(grid[1] - grid[0])
    return k, cost(k), cost(0.0)


def fold_radius(width: int, height: int, k1: float) -> float:
    """
    Return the observed radius beyond which a barrel ``k1`` has no inverse.

    ``r_d = r (1 + k1 r^2)`` (radii in units of half the image diagonal)
    grows only up to ``r = 1 / sqrt(-3 k1)``, where ``r_d = (2 / 3) r``:
    an observed point farther from the centre is undistorted to no point
    (the iteration stops anywhere).

    Parameters
    ----------
    width, height : int
        Image size.
    k1 : float
        plumb_bob ``k1`` at a focal length of half the image diagonal.

    Returns
    -------
    float
        The radius in pixels from the image centre; ``inf`` for ``k1 >= 0``.

    """
    if k1 >= 0.0:
        return math.inf
    return 0.5 * math.hypot(width, height) * (2.0 / 3.0) / math.sqrt(-3.0 * k1)


def within_fold(tracks: list, width: int, height: int, k1: float) -> np.ndarray:
    """
    Return which tracks lie wholly inside the fold radius of ``k1``.

    Parameters
    ----------
    tracks : list of numpy.ndarray
        ``(n, 2)`` observed track positions.
    width, height : int
        Image size.
    k1 : float
        plumb_bob ``k1`` at a focal length of half the image diagonal.

    Returns
    -------
    numpy.ndarray
        ``(T,)`` booleans.

    """
    radius = fold_radius(width, height, k1)
    centre = np.asarray(image_centre(width, height))
    return np.array([float(np.max(np.linalg.norm(t - centre, axis=1))) < radius
                     for t in tracks], dtype=bool)


def road_line_segments(background: np.ndarray, vp1: np.ndarray) -> np.ndarray:
    """
    Return the background's long line segments that run roughly towards ``vp1``.

    Parameters
    ----------
    background : numpy.ndarray
        BGR median background.
    vp1 : numpy.ndarray
        Homogeneous first vanishing point (of the distorted image: the
        segments are taken within :data:`_ROAD_LINE_DEG` of it).

    Returns
    -------
    numpy.ndarray
        ``(S, 4)`` segments ``u1, v1, u2, v2``, at least 4 % of the image
        diagonal long.

    """
    gray = cv2.cvtColor(background, cv2.COLOR_BGR2GRAY)
    found = cv2.createLineSegmentDetector().detect(gray)[0]
    if found is None:
        return np.zeros((0, 4))
    seg = found.reshape(-1, 4).astype(np.float64)
    vec = seg[:, 2:] - seg[:, :2]
    length = np.linalg.norm(vec, axis=1)
    long = length >= 0.04 * math.hypot(*gray.shape)
    seg, vec, length = seg[long], vec[long], length[long]
    mid, dirs = 0.5 * (seg[:, :2] + seg[:, 2:]), vec / length[:, None]
    return seg[_sines(vp1[None, :], mid, dirs)[0] < math.sin(math.radians(_ROAD_LINE_DEG))]


def road_line_convergence_cost(segments: np.ndarray, vp1: np.ndarray, width: int,
                               height: int, k1: float) -> float:
    """
    Return how badly the road lines meet in one point once ``k1`` is undone.

    Straight parallel road lines (markings, kerbs) image, without lens
    distortion, to segments through one vanishing point. The segments are
    undistorted, the point refined on them (:func:`refine_vanishing_point`),
    and the cost is the mean square sine of their angles to it, weighted by
    the square of their observed length.

    Parameters
    ----------
    segments : numpy.ndarray
        ``(S, 4)`` observed segments.
    vp1 : numpy.ndarray
        Homogeneous starting point.
    width, height : int
        Image size.
    k1 : float
        plumb_bob ``k1`` at a focal length of half the image diagonal.

    Returns
    -------
    float
        The weighted mean square sine.

    """
    undistort = _undistorter(width, height, k1)
    a, b = undistort(segments[:, :2]), undistort(segments[:, 2:4])
    vec = b - a
    dirs = vec / np.linalg.norm(vec, axis=1, keepdims=True)
    mid = 0.5 * (a + b)
    weight = np.linalg.norm(segments[:, 2:4] - segments[:, :2], axis=1)
    centre = image_centre(width, height)
    vp = refine_vanishing_point(vp1, mid, dirs, weight, centre, 0.5 * math.hypot(width, height))
    s = _sines(vp[None, :], mid, dirs)[0]
    return float(np.sum((weight * s) ** 2) / np.sum(weight ** 2))


def _rough_vp1(obs: Observations, k1: float) -> np.ndarray | None:
    """
    Return the motion vanishing point of the tracks undistorted by ``k1``, in observed pixels.

    Parameters
    ----------
    obs : Observations
        The clip's tracks.
    k1 : float
        plumb_bob ``k1`` at a focal length of half the image diagonal.

    Returns
    -------
    numpy.ndarray or None
        Homogeneous point, None with fewer than :data:`MIN_TRACKS` straight tracks.

    """
    lines = motion_lines(undistort_observations(
        Observations(width=obs.width, height=obs.height, tracks=obs.tracks,
                     track_times=obs.track_times), k1))
    if len(lines.lines) < MIN_TRACKS:
        return None
    centre = image_centre(obs.width, obs.height)
    vp1, _, _ = first_vanishing_point(lines, centre, 0.5 * math.hypot(obs.width, obs.height),
                                      np.random.default_rng(14))
    if k1 == 0.0 or abs(vp1[2]) < 1e-9:
        return vp1
    # Back to observed pixels: the distortion of the half-diagonal camera, whose
    # pose puts the normalised point (x, y) at (x, y, 0).
    cam = _half_diagonal_camera(obs.width, obs.height, k1)
    p = vp1[:2] / vp1[2]
    if not np.all(np.abs(p - np.asarray(centre)) < 2.0 * max(obs.width, obs.height)):
        return vp1
    x, y = (p - np.asarray(centre)) / cam.K[0, 0]
    q = cam.project(np.array([[x, y, 0.0]]))[0]
    return np.array([q[0], q[1], 1.0])


def estimate_distortion(obs: Observations) -> dict:
    """
    Find the radial distortion of the lens, if the evidence supports one.

    Vehicles on a straight road move on straight 3-D lines, and its markings
    and kerbs are straight lines meeting in one vanishing point: without lens
    distortion their images are straight and meet in one point. One
    coefficient (plumb_bob ``k1`` at a focal length of half the image
    diagonal; ``k1 (f / s)^2`` at the camera's ``f``) is searched on a grid,
    the minimum refined by a parabola. The lens guard: the tracks bend for
    other reasons as well (camera shake, a curved road), so with
    :data:`_ROAD_LINES_MIN` road lines in the background or more, the road
    lines are asked first (:func:`road_line_convergence_cost`): when their own
    ``k1`` makes them meet better by :data:`_LINES_MIN_GAIN`, it is applied
    (unless the tracks get less straight with it); when the tracks' ``k1``
    makes them meet worse by more than :data:`_LINES_AGAINST`, there is none.
    Otherwise (no road lines, or lines that barely depend on ``k1``) the
    tracks' ``k1`` is applied when it straightens them by
    :data:`_DISTORTION_MIN_GAIN` and each half of the footage's ``k1``
    straightens the other half's tracks by :data:`_HELD_OUT_MIN_GAIN`.
    Otherwise ``k1`` is 0 and ``reason`` says why.

    Parameters
    ----------
    obs : Observations
        The clip's tracks and background.

    Returns
    -------
    dict
        ``k1_half_diagonal``, ``residual_ratio`` (the tracks' cost at it over
        the cost without distortion), ``applied``, ``evidence`` (``road
        lines`` or ``tracks``), ``road_lines`` (segments used),
        ``lines_ratio`` (their cost at the road lines' ``k1`` over that
        without; 1 without road lines) and ``reason`` (a sentence).

    """
    tracks = [p for p in obs.tracks if len(p) >= 8]
    times = np.array([t for p, t in zip(obs.tracks, obs.track_times) if len(p) >= 8])
    none = {'k1_half_diagonal': 0.0, 'residual_ratio': 1.0, 'applied': False,
            'evidence': 'tracks', 'road_lines': 0, 'lines_ratio': 1.0}
    if len(tracks) < MIN_TRACKS:
        return dict(none, reason=f'too few tracks ({len(tracks)}) to tell the lens distortion')

    def track_cost(group: list) -> Callable[[float], float]:
        return lambda k: track_curvature_cost(group, obs.width, obs.height, k)

    k_tracks, cost_k, cost0 = _grid_minimum(track_cost(tracks))
    # The road lines are picked about the vanishing point of the tracks
    # straightened by this first k1.
    k_first, first_ratio = k_tracks, cost_k / max(cost0, 1e-300)
    low = -math.inf
    if k_tracks < 0.0:
        # A barrel k1 undistorts the points beyond its fold radius to nowhere:
        # tracks near the image's edges bend at random there and pull k1 back
        # towards 0 (urban, k1 -0.28: -0.163 on all tracks). Searched again up
        # to twice that k1 on the tracks inside its fold radius.
        inside = within_fold(tracks, obs.width, obs.height, 2.0 * k_tracks)
        if MIN_TRACKS <= np.count_nonzero(inside) < len(tracks):
            low = 2.0 * k_tracks
            tracks = [p for p, keep in zip(tracks, inside) if keep]
            times = times[inside]
            k_tracks, cost_k, cost0 = _grid_minimum(track_cost(tracks), low)
    ratio = cost_k / max(cost0, 1e-300)
    segments = np.zeros((0, 4))
    if obs.background is not None:
        vp1 = _rough_vp1(obs, k_first) if first_ratio < 1.0 else None
        if vp1 is None:
            vp1 = _rough_vp1(obs, 0.0)
        if vp1 is not None:
            segments = road_line_segments(obs.background, vp1)
    if low > -math.inf and len(segments):
        # The road lines too: only those inside the fold radius (if enough).
        ends = np.concatenate([segments[:, :2], segments[:, 2:4]], axis=1).reshape(-1, 2, 2)
        inside = within_fold(list(ends), obs.width, obs.height, low)
        if np.count_nonzero(inside) >= _ROAD_LINES_MIN:
            segments = segments[inside]
    lines_note = 'no road lines to check it on'
    out = dict(none, residual_ratio=float(ratio))
    if len(segments) >= _ROAD_LINES_MIN:
        def lines_cost(g: float) -> float:
            return road_line_convergence_cost(segments, vp1, obs.width, obs.height, g)

        k, lines_k, lines0 = _grid_minimum(lines_cost, low)
        lines_ratio = lines_k / max(lines0, 1e-300)
        against = lines_cost(k_tracks) / max(lines0, 1e-300)
        out.update(evidence='road lines', road_lines=int(len(segments)),
                   lines_ratio=float(lines_ratio))
        if lines_ratio < 1.0 - _LINES_MIN_GAIN:
            ratio = track_cost(tracks)(k) / max(cost0, 1e-300)
            out['residual_ratio'] = float(ratio)
            if ratio >= 1.0:
                return dict(out, k1_half_diagonal=0.0, applied=False, reason=(
                    f'the road lines ask for k1 {k:.3f} but the tracks get less straight '
                    f'with it ({ratio:.2f} of their residual without)'))
            return dict(out, k1_half_diagonal=float(k), applied=True, reason=(
                f'the {len(segments)} road lines meet in one vanishing point '
                f'{1.0 - lines_ratio:.0%} better and the tracks are {1.0 - ratio:.0%} '
                f'closer to straight lines'))
        if against > _LINES_AGAINST:
            return dict(out, k1_half_diagonal=0.0, applied=False, reason=(
                f"the tracks' bend (best {ratio:.2f} of their residual without, at k1 "
                f'{k_tracks:.3f}) is not taken for the lens (camera shake, a curved road): '
                f'it makes the {len(segments)} road lines meet in one vanishing point '
                f'{against - 1.0:.0%} worse'))
        lines_note = (f'the {len(segments)} road lines neither confirm nor contradict it '
                      f'({against:.2f} of their residual without)')
        out['evidence'] = 'tracks'
    # No decisive road lines: the tracks of each half of the footage must
    # straighten the other half's.
    t_mid = float(np.median(times))
    first = [p for p, t in zip(tracks, times) if t < t_mid]
    second = [p for p, t in zip(tracks, times) if t >= t_mid]
    held_out = []
    for fit, test in ((first, second), (second, first)):
        if len(fit) < MIN_TRACKS // 3 or len(test) < MIN_TRACKS // 3:
            held_out.append(1.0)
            continue
        k_fit = _grid_minimum(track_cost(fit), low)[0]
        held_out.append(track_cost(test)(k_fit) / max(track_cost(test)(0.0), 1e-300))
    out['held_out_ratios'] = [round(float(r), 4) for r in held_out]
    if ratio < 1.0 - _DISTORTION_MIN_GAIN and max(held_out) < 1.0 - _HELD_OUT_MIN_GAIN:
        return dict(out, k1_half_diagonal=float(k_tracks), applied=True, reason=(
            f'{lines_note}; the tracks are {1.0 - ratio:.0%} closer to straight lines, '
            f"each half of the footage straightening the other's ({held_out[0]:.2f}, "
            f'{held_out[1]:.2f})'))
    return dict(out, k1_half_diagonal=0.0, applied=False, reason=(
        f'{lines_note}, and the tracks do not support it: their residual at best '
        f'{ratio:.2f} of that without (below {1.0 - _DISTORTION_MIN_GAIN:.2f} needed), the '
        f'halves of the footage on each other {held_out[0]:.2f} and {held_out[1]:.2f} '
        f'(below {1.0 - _HELD_OUT_MIN_GAIN:.2f} needed)'))


def undistort_observations(obs: Observations, k1: float) -> Observations:
    """
    Return the observations as the same camera without radial distortion would see them.

    Parameters
    ----------
    obs : Observations
        Observed tracks, segments, regions and background.
    k1 : float
        plumb_bob ``k1`` at a focal length of half the image diagonal.

    Returns
    -------
    Observations
        The pinhole camera's (focal length half the diagonal, same size).

    """
    if k1 == 0.0:
        return obs
    undistort = _undistorter(obs.width, obs.height, k1)
    seg = obs.segments.copy()
    if len(seg):
        seg[:, 0:2] = undistort(seg[:, 0:2])
        seg[:, 2:4] = undistort(seg[:, 2:4])
    background = None
    if obs.background is not None:
        cam = _half_diagonal_camera(obs.width, obs.height, k1)
        mx, my = cv2.initUndistortRectifyMap(cam.K, cam.dist, None, cam.K,
                                             (obs.width, obs.height), cv2.CV_32FC1)
        background = cv2.remap(obs.background, mx, my, cv2.INTER_LINEAR)
    return Observations(width=obs.width, height=obs.height, seconds=obs.seconds,
                        frames=obs.frames, tracks=[undistort(p) for p in obs.tracks],
                        track_times=list(obs.track_times), segments=seg,
                        background=background,
                        blobs=[(f, undistort(h)) for f, h in obs.blobs])


# ------------------------------------------------------------------ the whole
def _solve_orientation(obs: Observations, lines: MotionLines, segments: np.ndarray,
                       rng: np.random.Generator) -> dict:
    """
    Solve ``vp1``, ``f`` and the rotation from a set of tracks and segments.

    Parameters
    ----------
    obs : Observations
        Image size.
    lines : MotionLines
        Straight tracks.
    segments : numpy.ndarray
        Edge segments.
    rng : numpy.random.Generator
        Random numbers.

    Returns
    -------
    dict
        ``vp1, f, R, d``, residuals and counts.

    """
    centre = image_centre(obs.width, obs.height)
    scale = 0.5 * math.hypot(obs.width, obs.height)
    vp1, inliers, vp1_rms = first_vanishing_point(lines, centre, scale, rng)
    n_road = 0
    if obs.background is not None:
        mid, dirs, length = road_lines(obs.background, vp1)
        n_road = len(mid)
        if n_road >= 4:
            # Lane markings and kerbs are far straighter than the tracks
            # (their angles scatter by hundredths of a degree, the tracks' by
            # tenths, and the tracks meet at a shallow angle): the road lines
            # alone place vp1, if the tracks agree with it.
            candidate = refine_vanishing_point(vp1, mid, dirs, length, centre, scale)
            tm, td = lines.midpoints[inliers], lines.directions[inliers]
            before = float(np.sqrt(np.mean(_sines(vp1[None, :], tm, td)[0] ** 2)))
            after = float(np.sqrt(np.mean(_sines(candidate[None, :], tm, td)[0] ** 2)))
            if after < 1.25 * before:
                vp1 = candidate
    f, psi, edges_rms, n_edges = second_vanishing_point(vp1, segments, obs.width, obs.height)
    d1, d2, d3 = _directions(vp1, f, np.array([psi]), centre)
    K = focal_matrix(f, centre)
    pts = lines.midpoints[inliers]
    rays = np.column_stack([pts, np.ones(len(pts))]) @ np.linalg.inv(K).T
    R = rotation_from_directions(d1, d2[0], d3[0], rays)
    return {'vp1': vp1, 'f': f, 'R': R, 'K': K, 'vp1_rms': vp1_rms,
            'edges_rms': edges_rms, 'n_tracks': int(np.count_nonzero(inliers)),
            'n_road_lines': n_road,
            'n_edges': n_edges, 'd': (d1, d2[0], d3[0])}


def calibrate_from_traffic(obs: Observations, cue: dict,
                           progress: Callable[[str], None] | None = None, *,
                           correct_distortion: bool = True) -> AutoCalibration:
    """
    Find the camera from a clip's observations and one scale cue.

    Parameters
    ----------
    obs : Observations
        From :func:`observe_traffic`.
    cue : dict
        One of ``{'lane_width_m': M}``, ``{'reference': [[u1, v1], [u2, v2]],
        'meters': M}``, ``{'vehicle_length_m': M}``.
    progress : callable, optional
        Progress lines.
    correct_distortion : bool
        Estimate one radial distortion coefficient from the tracks'
        curvature (:func:`estimate_distortion`) and solve the undistorted
        observations.

    Returns
    -------
    AutoCalibration
        The camera.

    Raises
    ------
    AutoCalibrationError
        With the reason when the footage does not determine the camera.

    """
    rng = np.random.default_rng(14)
    distortion = estimate_distortion(obs) if correct_distortion else \
        {'k1_half_diagonal': 0.0, 'residual_ratio': 1.0, 'applied': False}
    k1_half = distortion['k1_half_diagonal']
    obs = undistort_observations(obs, k1_half)
    if progress is not None and distortion['applied']:
        progress(f'radial distortion k1 {k1_half:.3f} at f = half the diagonal '
                 f'({distortion["reason"]})')
    lines = motion_lines(obs)
    rate = len(lines.lines) / max(obs.seconds, 1e-9)
    need = f'about {MIN_TRACKS / rate:.0f} s of this traffic' if rate > 0 else \
        'footage with moving vehicles'
    if lines.n_long >= MIN_TRACKS and len(lines.lines) < MIN_STRAIGHT_SHARE * lines.n_long:
        raise AutoCalibrationError(
            f'tracks not straight: only {len(lines.lines)} of {lines.n_long} long vehicle '
            f'tracks are straight lines (a curved road, or lens distortion); the first '
            f'vanishing point needs a straight stretch of road')
    if len(lines.lines) < MIN_TRACKS:
        raise AutoCalibrationError(
            f'too few tracks: {len(lines.lines)} straight vehicle tracks in {obs.seconds:.1f} '
            f's of footage (at least {MIN_TRACKS} are needed: give {need})')
    if progress is not None:
        progress(f'{len(lines.lines)} straight tracks of {lines.n_long}, '
                 f'{len(obs.segments)} edge segments')
    solved = _solve_orientation(obs, lines, obs.segments, rng)
    # Split-half uncertainty: solve each half of the footage alone.
    halves = []
    t_mid = 0.5 * obs.seconds
    for first in (True, False):
        pick = (lines.times < t_mid) if first else (lines.times >= t_mid)
        seg = obs.segments[(obs.segments[:, 4] < t_mid) == first]
        part = MotionLines(lines.lines[pick], lines.midpoints[pick], lines.directions[pick],
                           lines.lengths[pick], lines.times[pick], int(np.count_nonzero(pick)))
        try:
            if np.count_nonzero(pick) >= max(4, MIN_TRACKS // 3):
                halves.append(_solve_orientation(obs, part, seg, rng))
        except AutoCalibrationError:
            pass
    K, R = solved['K'], solved['R']
    up = np.array([0.0, 0.0, 1.0])
    unit = CameraModel(K, None, R, -R @ up, obs.width, obs.height)
    if len(halves) == 2:
        fs = [h['f'] for h in halves]
        pitches = [camera_geometry(h['K'], h['R'], -h['R'] @ up).pitch_deg for h in halves]
        # Two independent halves: the spread of their mean is |a - b| / 2.
        f_sigma = abs(fs[0] - fs[1]) / 2.0
        pitch_sigma = abs(pitches[0] - pitches[1]) / 2.0
    else:
        f_sigma = pitch_sigma = math.inf
    # Scale: the camera height that makes the cue's distance right (the
    # road coordinates of a camera at height H are H times those at 1).
    cue_out = dict(cue)
    origin_x = 0.0
    if 'lane_width_m' in cue:
        if obs.background is None:
            raise AutoCalibrationError('lane width: no background image')
        # The traffic's lateral extent: the tracks' midpoints on the road,
        # widened by a third on each side (edge lines, hard shoulders).
        x_track, _ = unit.image_to_road(lines.midpoints[:, 0], lines.midpoints[:, 1])
        x_track = x_track[np.isfinite(x_track)]
        x_range = None
        if len(x_track) >= MIN_TRACKS:
            lo, hi = np.percentile(x_track, [2, 98])
            x_range = (lo - 0.35 * (hi - lo), hi + 0.35 * (hi - lo))
        lanes = lane_spacing(obs.background, unit, x_range)
        height = cue['lane_width_m'] / lanes['spacing']
        cue_out.update(markings_found=len(lanes['markings']),
                       lane_gaps_agreeing=lanes['count'])
        # Put x = 0 on the lane line (a marking whose gap to a neighbour is
        # the lane width) nearest the camera's foot: the grid's x lines every
        # lane width then lie on the lane lines. (The nearest marking of all
        # may be a kerb or a shoulder's edge: highway_cctv's, 1.5 m beside
        # its lane lines, put the grid's lines in the middle of the lanes.)
        marks = np.asarray(lanes['lane_markings'])
        origin_x = float(marks[np.argmin(np.abs(marks))]) * height
    elif 'reference' in cue:
        pixels = _undistorter(obs.width, obs.height, k1_half)(
            np.asarray(cue['reference'], float))
        height = cue['meters'] / reference_scale(unit, pixels)
    elif 'vehicle_length_m' in cue:
        # The median vehicle is taken for the mean car (see vehicle_length_units).
        vehicles = vehicle_length_units(obs, lines, unit)
        height = cue['vehicle_length_m'] / vehicles['length']
        cue_out.update(vehicles_measured=vehicles['vehicles'],
                       boxes_fitted=vehicles['boxes'],
                       length_spread=round(vehicles['spread'], 4))
    else:
        raise AutoCalibrationError('a scale cue is needed: --lane-width, --reference or '
                                   '--vehicle-length')
    centre = np.array([-origin_x, 0.0, height])
    # The distortion at the found focal length: p = c + s D'((f / s) x) with
    # D'(y) = y (1 + k' |y|^2) is c + f x (1 + k' (f / s)^2 |x|^2).
    half = 0.5 * math.hypot(obs.width, obs.height)
    k1 = k1_half * (K[0, 0] / half) ** 2
    camera = CameraModel(K, [k1, 0.0, 0.0, 0.0, 0.0] if k1 else None, R, -R @ centre,
                         obs.width, obs.height)
    distortion = dict(distortion, k1=float(k1))
    _, d2, d3 = solved['d']
    return AutoCalibration(camera=camera, vp1=solved['vp1'], vp2=K @ d2, vp3=K @ d3,
                           focal_sigma_px=float(f_sigma), pitch_sigma_deg=float(pitch_sigma),
                           scale_cue=cue_out, n_tracks=solved['n_tracks'],
                           n_segments=solved['n_edges'], vp1_rms_deg=solved['vp1_rms'],
                           edges_rms_deg=solved['edges_rms'], seconds=obs.seconds,
                           distortion=distortion)


def _tangent_offsets(vps: np.ndarray, points: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """
    Signed distances from a centre to the lines through each vanishing point and each point.

    The lines through a vanishing point are ordered by this distance (for
    lines within 90 deg of the one through the centre), for a finite
    vanishing point and for one at infinity alike: the extremes over a
    region's outline are its two tangents from that point.

    Parameters
    ----------
    vps : numpy.ndarray
        ``(3, 3)`` homogeneous vanishing points, one per row.
    points : numpy.ndarray
        ``(..., N, 2)`` image points.
    centre : numpy.ndarray
        ``(2,)`` the reference point.

    Returns
    -------
    numpy.ndarray
        ``(..., 3, N)`` signed distances, pixels.

    """
    p = points[..., None, :, :]
    d = vps[:, None, :2] - vps[:, None, 2:3] * p            # from each point towards the vp
    # A consistent sense for every point: that of the centre's direction.
    ref = vps[:, :2] - vps[:, 2:3] * centre
    d = d * np.sign(np.sum(d * ref[:, None, :], axis=-1, keepdims=True) + 1e-300)
    d = d / (np.linalg.norm(d, axis=-1, keepdims=True) + 1e-300)
    rel = centre - p
    return d[..., 0] * rel[..., 1] - d[..., 1] * rel[..., 0]


def fit_vehicle_box(camera: CameraModel, hull: np.ndarray) -> dict | None:
    """
    Fit a box on the road, aligned with the motion, to a vehicle region's outline.

    The box (centre ``x, y`` of its footprint, length along ``y``, width,
    height) is the one whose image has the same two tangents from each of
    the three vanishing points as the region (Dubska et al. 2014 construct
    the box from those tangents): six tangents, five unknowns, solved by
    least squares.

    Parameters
    ----------
    camera : CameraModel
        The camera found (any scale: the box comes in its units), no
        distortion.
    hull : numpy.ndarray
        ``(k, 2)`` convex hull of the region, pixels.

    Returns
    -------
    dict or None
        ``x, y, length, width, height`` (camera units) and ``rms_px`` (the
        tangents' residual); None when the region does not fit a box on
        the road in front of the camera.

    """
    K, R, t = camera.K, camera.R, camera.t
    vps = (K @ R).T                                         # road x, y, z directions
    c = hull.mean(axis=0)
    measured = _tangent_offsets(vps, hull, c)
    m_lo, m_hi = measured.min(axis=1), measured.max(axis=1)
    # Start: the centre's ground point, a car's proportions from the
    # region's extent along the road.
    x0, y0 = camera.image_to_road(np.array([c[0]]), np.array([c[1]]))
    if not np.isfinite(x0[0]):
        return None
    gx, gy = camera.image_to_road(hull[:, 0], hull[:, 1])
    if not np.all(np.isfinite(gy)):
        return None
    length0 = max(0.5 * float(np.ptp(gy)), 1e-3 * camera.camera_center[2])
    corners = np.array([[sx, sy, sz] for sx in (-0.5, 0.5) for sy in (-0.5, 0.5)
                        for sz in (0.0, 1.0)])

    def image_corners(q: np.ndarray) -> np.ndarray | None:
        size = np.exp(q[2:5])
        world = np.array([q[0], q[1], 0.0]) + corners * np.array([size[1], size[0], size[2]])
        cam = world @ R.T + t
        if np.any(cam[:, 2] <= 1e-9):
            return None
        img = cam @ K.T
        return img[:, :2] / img[:, 2:3]

    def residuals(q: np.ndarray) -> np.ndarray:
        img = image_corners(q)
        if img is None:
            return np.full(6, 1e3)
        off = _tangent_offsets(vps, img, c)
        return np.concatenate([off.min(axis=1) - m_lo, off.max(axis=1) - m_hi])

    q0 = np.array([x0[0], y0[0] + 0.5 * length0, math.log(length0),
                   math.log(0.42 * length0), math.log(0.33 * length0)])
    try:
        fit = least_squares(residuals, q0, method='lm', x_scale='jac', max_nfev=400)
    except (ValueError, np.linalg.LinAlgError):
        return None
    if not fit.success or image_corners(fit.x) is None:
        return None
    size = np.exp(fit.x[2:5])
    return {'x': float(fit.x[0]), 'y': float(fit.x[1]), 'length': float(size[0]),
            'width': float(size[1]), 'height': float(size[2]),
            'rms_px': float(np.sqrt(np.mean(fit.fun ** 2)))}


def vehicle_length_units(obs: Observations, lines: MotionLines, camera: CameraModel) -> dict:
    """
    Measure the typical length of the vehicles along the road, in the camera's units.

    Each moving region (its shadow left out) is fitted with a box on the
    road aligned with the motion (:func:`fit_vehicle_box`); boxes of
    consecutive sampled frames at nearly the same lateral position and a
    short step along the road are one vehicle; a vehicle's length is the
    median of its boxes', the result the median over the vehicles (vans
    and trucks in a minority do not pull it; two vehicles merged into one
    region for a few frames neither).

    Parameters
    ----------
    obs : Observations
        The clip's observations (its ``blobs``).
    lines : MotionLines
        Straight tracks (unused but for the message).
    camera : CameraModel
        Camera at unit height, no distortion.

    Returns
    -------
    dict
        ``length`` (camera units), ``vehicles`` (measured), ``boxes``
        (fitted), ``spread`` (the vehicles' lengths' interquartile range
        over their median).

    Raises
    ------
    AutoCalibrationError
        If fewer than ``MIN_VEHICLES`` vehicles are measured.

    """
    rows = []
    # The regions come from the working frame (about 320 px wide): a box
    # fits when its tangents are within half a working pixel (RMS), with a
    # vehicle's proportions.
    max_rms = 0.5 * max(1, int(round(obs.width / 320)))
    for frame, hull in obs.blobs:
        box = fit_vehicle_box(camera, hull)
        if box is None or box['rms_px'] > max_rms:
            continue
        if not (0.15 < box['width'] / box['length'] < 1.2 and
                0.1 < box['height'] / box['length'] < 1.5):
            continue
        rows.append((frame, box['x'], box['y'], box['length'], box['width']))
    boxes = np.array(rows).reshape(-1, 5)
    # Link boxes into vehicles: the nearest box of the previous sampled
    # frame within half a width across and one length along the road.
    tracks: list[list] = []
    open_tracks: list[int] = []
    for frame in np.unique(boxes[:, 0]):
        now = boxes[boxes[:, 0] == frame]
        taken: set[int] = set()
        still_open = []
        for k in np.argsort(now[:, 2]):
            b = now[k]
            best, best_d = None, math.inf
            for j in open_tracks:
                if j in taken:
                    continue
                last = tracks[j][-1]
                if frame - last[0] > 2 * _BLOB_EVERY:
                    continue
                dx, dy = abs(b[1] - last[1]), abs(b[2] - last[2])
                if dx < 0.5 * max(b[4], last[4]) and dy < max(b[3], last[3]) and dy < best_d:
                    best, best_d = j, dy
            if best is None:
                tracks.append([b])
                still_open.append(len(tracks) - 1)
            else:
                tracks[best].append(b)
                taken.add(best)
                still_open.append(best)
        open_tracks = still_open + [j for j in open_tracks if j not in taken and
                                    frame - tracks[j][-1][0] <= 2 * _BLOB_EVERY]
    lengths = np.array([np.median([b[3] for b in tr]) for tr in tracks if len(tr) >= 3])
    if len(lengths) < MIN_VEHICLES:
        raise AutoCalibrationError(
            f'vehicle length: {len(lengths)} vehicles measured in {obs.seconds:.1f} s of '
            f'footage ({len(boxes)} vehicle boxes fitted; at least {MIN_VEHICLES} vehicles '
            f'seen whole for 3 or more sampled frames are needed); give --lane-width or '
            f'--reference instead')
    median = float(np.median(lengths))
    q1, q3 = np.percentile(lengths, [25, 75])
    return {'length': median, 'vehicles': int(len(lengths)), 'boxes': int(len(boxes)),
            'spread': float((q3 - q1) / median)}
