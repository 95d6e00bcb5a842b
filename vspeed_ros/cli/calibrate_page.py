"""
``calibrate page``: calibrate by clicking, on a page served by the tool itself.

::

    calibrate page clip.mp4 [--calibration road.yaml | --intrinsics camera.yaml]
                   [--output road.yaml] [--points points.csv] [--roi-output roi.yaml]
                   [--port 8765] [--host 127.0.0.1]

A standard-library HTTP server (``http.server.ThreadingHTTPServer``) on
127.0.0.1 serves one page with no external assets (inline script and style,
see :mod:`vspeed_ros.cli.calibrate_page_html`) and a JSON API:

``GET /api/state``
    Image size, frame count, the points, reference and ROI to start from,
    where Save writes.
``GET /api/frame?index=N``
    Frame ``N`` of the clip as PNG.
``POST /api/solve``
    ``{"points": [{"pixel": [u, v], "world": [x, y] | null}], "reference":
    {"pixels": [[u1, v1], [u2, v2]], "meters": d} | null, "roi": [[u, v], ...],
    "spacing": 1.0}``: the calibration solved by
    :func:`~vspeed_ros.core.camera.calibration.solve_ground_calibration` (the code of
    ``calibrate road``), with the road grid, the horizon, the camera height and
    pitch and each point's errors (:mod:`vspeed_ros.core.camera.calibration_view`).
``POST /api/save``
    The same body; writes the calibration file (``save_calibration``), the
    points CSV (``u,v,x,y``, what ``calibrate road --points`` reads) and, with
    ``--roi-output``, a parameter file setting ``blobs.roi``.

Every request is validated (body size, JSON, key names, counts, finite numbers
in range); a bad one is answered 400 with the reason and changes nothing. The
page never names a path: the server writes only the files fixed on the
command line, and a default path that resolves outside the working directory
(a symbolic link) is refused.
"""

import argparse
from dataclasses import dataclass, field
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
import ipaddress
import json
import math
from pathlib import Path
import sys
import threading
from typing import Any
from urllib.parse import parse_qs, urlsplit

import cv2
import numpy as np
from vspeed_ros.cli.calibrate import read_points_csv, require_positive
from vspeed_ros.cli.calibrate_page_html import PAGE_HTML
from vspeed_ros.core.camera.calibration import (Calibration, check_image_size, Intrinsics,
                                                load_calibration, load_intrinsics,
                                                save_calibration, solve_ground_calibration)
from vspeed_ros.core.camera.calibration_view import (camera_pose, check_points, grid_runs,
                                                     horizon_runs)
from vspeed_ros.core.camera.road_grid import visible_road_extent
from vspeed_ros.core.output.output_files import atomic_output, check_overwrite
from vspeed_ros.core.pipeline.params import load_params_yaml, validate_params
from vspeed_ros.core.render.road_region import roi_params_text

PROG = 'calibrate page'
DEFAULT_HOST = '127.0.0.1'
DEFAULT_PORT = 8765
DEFAULT_OUTPUT = 'road.yaml'
DEFAULT_POINTS = 'points.csv'

#: Largest request body, in bytes.
MAX_BODY_BYTES = 256 * 1024
#: Most ground points, ROI vertices and grid lines a request may ask for.
MAX_POINTS = 200
MAX_ROI_VERTICES = 100
MAX_GRID_LINES = 600
#: Road coordinates and the reference length are limited to this, in metres.
MAX_ROAD_M = 1e6
#: Grid spacing range, in metres.
SPACING_RANGE = (0.001, 1000.0)
_REQUEST_KEYS = ('points', 'reference', 'roi', 'spacing')
# Grid runs are simplified to within this many pixels before they are sent.
_RUN_TOLERANCE_PX = 0.2


class RequestError(ValueError):
    """A request that is refused (HTTP 400) with the reason as the message."""


# ------------------------------------------------------------------------ frames
class FrameSource:
    """
    The frames of an image or a video, read on demand (thread-safe).

    Parameters
    ----------
    path : str or pathlib.Path
        Image or video file.

    Raises
    ------
    ValueError
        If the file is neither a readable image nor a readable video.

    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        self._capture = None
        self._cache: tuple[int, bytes] | None = None
        if not self.path.is_file():
            raise ValueError(f'{path}: no such file')
        image = cv2.imread(str(self.path), cv2.IMREAD_COLOR)
        if image is not None:
            self._image = image
            self.count, self.fps = 1, 0.0
        else:
            capture = cv2.VideoCapture(str(self.path))
            ok, image = capture.read() if capture.isOpened() else (False, None)
            if not ok:
                capture.release()
                raise ValueError(f'{path}: not a readable image or video')
            self._capture = capture
            self._image = image
            self._position = 1
            self.count = max(1, int(capture.get(cv2.CAP_PROP_FRAME_COUNT)))
            fps = float(capture.get(cv2.CAP_PROP_FPS))
            self.fps = fps if math.isfinite(fps) and fps > 0.0 else 0.0
        self.height, self.width = self._image.shape[:2]

    def read(self, index: int) -> np.ndarray:
        """
        Return frame ``index`` (BGR).

        Parameters
        ----------
        index : int
            0-based frame index, ``0 <= index < count``.

        Returns
        -------
        numpy.ndarray
            The frame.

        Raises
        ------
        RequestError
            If the index is out of range or the frame cannot be decoded.

        """
        if not 0 <= index < self.count:
            raise RequestError(f'index: frame {index} is outside 0..{self.count - 1}')
        if self._capture is None or index == 0:
            return self._image
        with self._lock:
            if index != self._position:
                self._capture.set(cv2.CAP_PROP_POS_FRAMES, index)
            ok, image = self._capture.read()
            self._position = index + 1 if ok else -1
        if not ok or image is None or image.shape[:2] != (self.height, self.width):
            raise RequestError(f'index: frame {index} of {self.path.name} cannot be read '
                               f'(the clip may be shorter than its header says)')
        return image

    def png(self, index: int) -> bytes:
        """
        Return frame ``index`` encoded as PNG.

        Parameters
        ----------
        index : int
            0-based frame index.

        Returns
        -------
        bytes
            The PNG file.

        """
        cached = self._cache
        if cached is not None and cached[0] == index:
            return cached[1]
        ok, data = cv2.imencode('.png', self.read(index))
        if not ok:
            raise RequestError(f'index: frame {index} cannot be encoded')
        self._cache = (index, data.tobytes())
        return self._cache[1]

    def close(self) -> None:
        """Release the video."""
        if self._capture is not None:
            self._capture.release()


# ------------------------------------------------------------------------ outputs
def output_path(path: str | Path, given: bool, option: str,
                cwd: Path | None = None) -> Path:
    """
    Check an output path: a default must stay inside the working directory.

    Parameters
    ----------
    path : str or pathlib.Path
        The path.
    given : bool
        True when the user named it on the command line (then it may be
        anywhere).
    option : str
        Option named in messages (``--output``).
    cwd : pathlib.Path, optional
        Working directory (default :func:`pathlib.Path.cwd`).

    Returns
    -------
    pathlib.Path
        The path, absolute.

    Raises
    ------
    ValueError
        If a path not given on the command line resolves outside ``cwd``, the
        path is a directory, or its folder does not exist.

    """
    cwd = (cwd or Path.cwd()).resolve()
    target = Path(path) if Path(path).is_absolute() else cwd / path
    resolved = target.resolve()
    if not given and not resolved.is_relative_to(cwd):
        raise ValueError(f'{option}: {path} resolves to {resolved}, outside the working '
                         f'directory {cwd}; name it on the command line to write there')
    if resolved.is_dir():
        raise ValueError(f'{option}: {path} is a directory')
    if not resolved.parent.is_dir():
        raise ValueError(f'{option}: folder {resolved.parent} does not exist')
    return target


@dataclass(frozen=True)
class PageOutputs:
    """
    The files Save writes, all fixed on the command line.

    Attributes
    ----------
    calibration : pathlib.Path
        Calibration YAML (``--output``).
    points : pathlib.Path
        Ground points CSV (``--points``).
    roi : pathlib.Path or None
        ROS parameter file with ``blobs.roi`` (``--roi-output``).
    given : frozenset of pathlib.Path
        Those the user named (may lie outside the working directory).
    overwrite : bool
        Replace any existing file (``--force``).
    replaceable : frozenset of pathlib.Path
        Resolved files the page started from (``--calibration``, the points
        CSV and ROI file read): Save may replace them without ``--force``.

    """

    calibration: Path
    points: Path
    roi: Path | None = None
    given: frozenset = field(default_factory=frozenset)
    overwrite: bool = False
    replaceable: frozenset = field(default_factory=frozenset)

    def paths(self) -> list[Path]:
        """
        Return every output path.

        Returns
        -------
        list of pathlib.Path
            Calibration, points and (when set) ROI file.

        """
        return [p for p in (self.calibration, self.points, self.roi) if p is not None]


def points_csv_text(pixels: np.ndarray, world: np.ndarray) -> str:
    """
    Write ground points as the ``u,v,x,y`` CSV that ``calibrate road --points`` reads.

    Parameters
    ----------
    pixels, world : numpy.ndarray
        ``(N, 2)`` pixels and road points.

    Returns
    -------
    str
        A header and one row per point, numbers at full precision.

    """
    rows = ['u,v,x,y'] + [','.join(repr(float(c)) for c in (*p, *w))
                          for p, w in zip(pixels, world)]
    return '\n'.join(rows) + '\n'


# ------------------------------------------------------------------------ requests
def _number(value: Any, name: str, low: float, high: float) -> float:
    """
    Read a finite JSON number within ``[low, high]``.

    Parameters
    ----------
    value : object
        The JSON value.
    name : str
        Field named in the message.
    low, high : float
        Allowed range.

    Returns
    -------
    float
        The number.

    Raises
    ------
    RequestError
        If it is not a number (booleans are not), not finite or out of range.

    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RequestError(f'{name}: expected a number, got {json.dumps(value)[:40]}')
    number = float(value)
    if not math.isfinite(number):
        raise RequestError(f'{name}: must be finite, got {number}')
    if not low <= number <= high:
        raise RequestError(f'{name}: {number:g} is outside [{low:g}, {high:g}]')
    return number


def _pair(value: Any, name: str, low: tuple, high: tuple) -> tuple[float, float]:
    """
    Read a ``[a, b]`` JSON pair of numbers.

    Parameters
    ----------
    value : object
        The JSON value.
    name : str
        Field named in the message.
    low, high : tuple of float
        Range of each element.

    Returns
    -------
    tuple of float
        ``(a, b)``.

    Raises
    ------
    RequestError
        If it is not a list of two numbers in range.

    """
    if not isinstance(value, list) or len(value) != 2:
        raise RequestError(f'{name}: expected [a, b], got {json.dumps(value)[:40]}')
    return (_number(value[0], f'{name}[0]', low[0], high[0]),
            _number(value[1], f'{name}[1]', low[1], high[1]))


def _list(value: Any, name: str, most: int) -> list:
    """
    Read a JSON list of at most ``most`` items (null is an empty list).

    Parameters
    ----------
    value : object
        The JSON value.
    name : str
        Field named in the message.
    most : int
        Largest length.

    Returns
    -------
    list
        The items.

    Raises
    ------
    RequestError
        If it is not a list or too long.

    """
    if value is None:
        return []
    if not isinstance(value, list):
        raise RequestError(f'{name}: expected a list, got {type(value).__name__}')
    if len(value) > most:
        raise RequestError(f'{name}: {len(value)} items, at most {most} are accepted')
    return value


@dataclass(frozen=True)
class PageRequest:
    """
    A validated solve or save request.

    Attributes
    ----------
    pixels : numpy.ndarray
        ``(N, 2)`` clicked pixels.
    world : numpy.ndarray
        ``(N, 2)`` road points typed for them (NaN rows: not typed yet).
    reference : dict or None
        A ``reference_distance`` block.
    roi : tuple of float
        ``blobs.roi``: ``u1, v1, u2, v2, ...`` (empty: no region).
    spacing : float
        Grid spacing in metres.

    """

    pixels: np.ndarray
    world: np.ndarray
    reference: dict | None
    roi: tuple
    spacing: float

    @property
    def typed(self) -> np.ndarray:
        """
        Return the indices of the points with road coordinates.

        Returns
        -------
        numpy.ndarray
            Indices into ``pixels``.

        """
        return np.flatnonzero(np.all(np.isfinite(self.world), axis=1))


def parse_request(body: Any, width: int, height: int) -> PageRequest:
    """
    Validate the JSON body of ``/api/solve`` and ``/api/save``.

    Parameters
    ----------
    body : object
        The parsed JSON.
    width, height : int
        Image size: pixels must lie on the image (``-0.5 .. size - 0.5``).

    Returns
    -------
    PageRequest
        The request.

    Raises
    ------
    RequestError
        Naming the field that is missing, unknown, of the wrong type, too
        long, not finite or out of range.

    """
    if not isinstance(body, dict):
        raise RequestError('request: expected a JSON object')
    unknown = sorted(set(body) - set(_REQUEST_KEYS))
    if unknown:
        raise RequestError(f'request: unknown field {unknown[0]!r} (expected '
                           f'{", ".join(_REQUEST_KEYS)})')
    lo, hi = (-0.5, -0.5), (width - 0.5, height - 0.5)
    road_lo, road_hi = (-MAX_ROAD_M, -MAX_ROAD_M), (MAX_ROAD_M, MAX_ROAD_M)
    pixels, world = [], []
    for i, entry in enumerate(_list(body.get('points'), 'points', MAX_POINTS)):
        if not isinstance(entry, dict) or 'pixel' not in entry \
                or set(entry) - {'pixel', 'world'}:
            raise RequestError(f'points[{i}]: expected {{"pixel": [u, v], "world": [x, y] '
                               f'or null}}')
        pixels.append(_pair(entry['pixel'], f'points[{i}].pixel', lo, hi))
        road = entry.get('world')
        world.append((math.nan, math.nan) if road is None else
                     _pair(road, f'points[{i}].world', road_lo, road_hi))
    reference = body.get('reference')
    if reference is not None:
        if not isinstance(reference, dict) or set(reference) != {'pixels', 'meters'}:
            raise RequestError('reference: expected {"pixels": [[u1, v1], [u2, v2]], '
                               '"meters": d} or null')
        ends = _list(reference['pixels'], 'reference.pixels', 2)
        if len(ends) != 2:
            raise RequestError(f'reference.pixels: expected 2 points, got {len(ends)}')
        ends = [list(_pair(p, f'reference.pixels[{k}]', lo, hi)) for k, p in enumerate(ends)]
        if ends[0] == ends[1]:
            raise RequestError('reference.pixels: the two ends are the same pixel')
        meters = _number(reference['meters'], 'reference.meters', 0.0, MAX_ROAD_M)
        if meters <= 0.0:
            raise RequestError('reference.meters: must be positive')
        reference = {'pixels': ends, 'meters': meters}
    vertices = [_pair(p, f'roi[{k}]', lo, hi)
                for k, p in enumerate(_list(body.get('roi'), 'roi', MAX_ROI_VERTICES))]
    if 0 < len(vertices) < 3:
        raise RequestError(f'roi: a polygon needs at least 3 vertices, got {len(vertices)}')
    try:
        roi = validate_params({'blobs.roi': [c for p in vertices for c in p]})['blobs.roi']
    except ValueError as err:
        raise RequestError(str(err)) from err
    spacing = body.get('spacing', 1.0)
    spacing = _number(spacing, 'spacing', *SPACING_RANGE)
    return PageRequest(np.array(pixels, dtype=np.float64).reshape(-1, 2),
                       np.array(world, dtype=np.float64).reshape(-1, 2),
                       reference, roi, spacing)


def parse_body(raw: bytes) -> Any:
    """
    Parse a request body as strict JSON (no NaN or Infinity).

    Parameters
    ----------
    raw : bytes
        The body.

    Returns
    -------
    object
        The parsed value.

    Raises
    ------
    RequestError
        If it is not UTF-8, not JSON, or holds a non-finite constant.

    """
    def refuse(constant: str) -> None:
        raise RequestError(f'request: {constant} is not a number; numbers must be finite')

    try:
        return json.loads(raw.decode('utf-8'), parse_constant=refuse)
    except UnicodeDecodeError as err:
        raise RequestError(f'request: not UTF-8 text (byte {err.start})') from err
    except json.JSONDecodeError as err:
        raise RequestError(f'request: not JSON ({err.msg} at line {err.lineno}, '
                           f'column {err.colno})') from err
    except RecursionError as err:
        raise RequestError('request: JSON nested too deeply') from err


# ------------------------------------------------------------------------ the page
def _rounded(values: Any, digits: int = 4) -> Any:
    """
    Return numbers as JSON-ready lists rounded to ``digits`` (NaN as None).

    Parameters
    ----------
    values : array_like
        Numbers.
    digits : int
        Decimals kept.

    Returns
    -------
    object
        A float, None or nested lists of them.

    """
    array = np.asarray(values, dtype=np.float64)
    if array.ndim == 0:
        value = float(array)
        return round(value, digits) if math.isfinite(value) else None
    return [_rounded(v, digits) for v in array]


def _simplified(run: np.ndarray) -> list:
    """
    Simplify a pixel run to within a fraction of a pixel (Douglas-Peucker).

    Parameters
    ----------
    run : numpy.ndarray
        ``(K, 2)`` pixels.

    Returns
    -------
    list
        ``[[u, v], ...]`` rounded to 0.01 px.

    """
    points = cv2.approxPolyDP(run.astype(np.float32).reshape(-1, 1, 2), _RUN_TOLERANCE_PX,
                              False).reshape(-1, 2)
    return _rounded(points, 2)


def _display(path: Path) -> str:
    """
    Return a path as the page shows it: relative to the working directory if inside.

    Parameters
    ----------
    path : pathlib.Path
        Absolute path.

    Returns
    -------
    str
        The path.

    """
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


class CalibrationPage:
    """
    The state and the API of the page, independent of HTTP.

    Parameters
    ----------
    source : FrameSource
        The clip.
    outputs : PageOutputs
        Where Save writes.
    intrinsics : Intrinsics, optional
        With them the pose is solved; without, a plane homography.
    start : dict, optional
        What the page starts from: ``points`` (``[{'pixel', 'world'}]``),
        ``reference`` and ``roi`` (``[[u, v], ...]``).
    shown : Calibration, optional
        A calibration drawn while fewer than 4 points have road coordinates
        (the ``--calibration`` file when it holds a pose).
    tolerance_px : float
        Left-out error under which a point always agrees.

    Raises
    ------
    ValueError
        If the intrinsics are for another image size.

    """

    def __init__(self, source: FrameSource, outputs: PageOutputs, *,
                 intrinsics: Intrinsics | None = None, start: dict | None = None,
                 shown: Calibration | None = None, tolerance_px: float = 2.0) -> None:
        self.source = source
        self.outputs = outputs
        self.intrinsics = intrinsics
        self.start = start or {}
        self.shown = shown
        self.tolerance_px = float(tolerance_px)
        self.width, self.height = source.width, source.height
        self._save_lock = threading.Lock()
        if intrinsics is not None and (intrinsics.width, intrinsics.height) != \
                (self.width, self.height):
            raise ValueError(f'image_width/image_height: the intrinsics are for '
                             f'{intrinsics.width}x{intrinsics.height} images, '
                             f'{source.path.name} is {self.width}x{self.height}')

    # -------------------------------------------------------------- state
    def state(self) -> dict:
        """
        Return what the page starts from.

        Returns
        -------
        dict
            ``width``, ``height``, ``frames``, ``fps``, ``source``, ``mode``
            (``'pose_from_points'`` with intrinsics, else ``'homography'``),
            ``points``, ``reference``, ``roi``, ``outputs`` and ``tolerance_px``.

        """
        return {'width': self.width, 'height': self.height, 'frames': self.source.count,
                'fps': self.source.fps, 'source': self.source.path.name,
                'mode': 'pose_from_points' if self.intrinsics is not None else 'homography',
                'points': self.start.get('points', []),
                'reference': self.start.get('reference'),
                'roi': self.start.get('roi', []),
                'outputs': {'calibration': _display(self.outputs.calibration),
                            'points': _display(self.outputs.points),
                            'roi': None if self.outputs.roi is None
                            else _display(self.outputs.roi)},
                'tolerance_px': self.tolerance_px}

    # -------------------------------------------------------------- solving
    def _solve(self, request: PageRequest) -> Calibration:
        """
        Solve the calibration from the typed points (``calibrate road``'s code).

        Parameters
        ----------
        request : PageRequest
            The request.

        Returns
        -------
        Calibration
            The calibration.

        Raises
        ------
        ValueError
            What the solver refuses (too few points, collinear...).

        """
        typed = request.typed
        return solve_ground_calibration(request.pixels[typed], request.world[typed],
                                        intrinsics=self.intrinsics,
                                        size=(self.width, self.height),
                                        reference=request.reference)

    def _view(self, cal: Calibration, request: PageRequest, source: str) -> dict:
        """
        Describe a calibration for the page.

        Parameters
        ----------
        cal : Calibration
            The calibration.
        request : PageRequest
            The request (its points are checked against ``cal``).
        source : str
            ``'points'`` (solved now) or ``'file'`` (the ``--calibration``).

        Returns
        -------
        dict
            Mode, RMS, grid, horizon, pose, scale and one entry per point.

        Raises
        ------
        RequestError
            If the grid spacing would draw too many lines.

        """
        extent = visible_road_extent(cal.mapping, self.width, self.height)
        if extent is not None:
            lines = ((extent[1] - extent[0]) + (extent[3] - extent[2])) / request.spacing
            if lines > MAX_GRID_LINES:
                raise RequestError(f'spacing: {request.spacing:g} m draws about '
                                   f'{lines:.0f} lines over the visible road (at most '
                                   f'{MAX_GRID_LINES}); choose a larger spacing')
        n = len(request.pixels)
        points = [{'error_px': None, 'left_out_px': None, 'disagrees': False,
                   'reprojected': None, 'road': None} for _ in range(n)]
        if n:
            x, y = cal.mapping.image_to_road(request.pixels[:, 0], request.pixels[:, 1])
            for i in range(n):
                points[i]['road'] = _rounded([x[i], y[i]])
        if source == 'points':
            check = check_points(cal, self.tolerance_px)
            for k, i in enumerate(request.typed):
                points[i].update({'error_px': _rounded(check.errors_px[k]),
                                  'left_out_px': _rounded(check.left_out_px[k]),
                                  'disagrees': bool(check.disagrees[k]),
                                  'reprojected': _rounded(check.reprojected[k])})
        grid = [{'major': line['major'], 'label': line['label'],
                 'runs': [_simplified(run) for run in line['runs']]}
                for line in grid_runs(cal, request.spacing)]
        return {'ok': True, 'source': source, 'mode': cal.mode,
                'rms_px': None if source != 'points' else _rounded(cal.reprojection_error_px),
                'used': int(len(request.typed)), 'scale': _rounded(cal.scale, 6),
                'camera': camera_pose(cal), 'points': points, 'grid': grid,
                'horizon': [_simplified(run) for run in horizon_runs(cal)],
                'roi_param': self._roi_text(request.roi)}

    @staticmethod
    def _roi_text(roi: tuple) -> str | None:
        """
        Return the ``blobs.roi`` line for a polygon.

        Parameters
        ----------
        roi : tuple of float
            ``u1, v1, ...``.

        Returns
        -------
        str or None
            ``'blobs.roi: [u1, v1, ...]'``, None without a polygon.

        """
        if not roi:
            return None
        return 'blobs.roi: [' + ', '.join(f'{c:.1f}' for c in roi) + ']'

    def solve(self, body: Any) -> dict:
        """
        Answer ``/api/solve``.

        Parameters
        ----------
        body : object
            The parsed JSON body.

        Returns
        -------
        dict
            The view of the solved calibration, or ``{'ok': False, 'error':
            reason}`` (with the per-point road positions of the ``--calibration``
            pose, if any) when the points do not fix it yet.

        Raises
        ------
        RequestError
            On a malformed request.

        """
        request = parse_request(body, self.width, self.height)
        try:
            cal = self._solve(request)
        except ValueError as err:
            if self.shown is not None and len(request.typed) < 4:
                view = self._view(self.shown, request, 'file')
                view['note'] = f'showing the --calibration pose; {err}'
                return view
            return {'ok': False, 'error': str(err), 'used': int(len(request.typed)),
                    'roi_param': self._roi_text(request.roi)}
        return self._view(cal, request, 'points')

    def save(self, body: Any) -> dict:
        """
        Answer ``/api/save``: solve, then write the files of the command line.

        Parameters
        ----------
        body : object
            The parsed JSON body.

        Returns
        -------
        dict
            The solve view plus ``written``: the paths written.

        Raises
        ------
        RequestError
            On a malformed request, points without road coordinates, a
            calibration that cannot be solved, or an output that may not be
            written; nothing is written then. A write that fails on the disk
            names the files written before it.

        """
        request = parse_request(body, self.width, self.height)
        typed = set(request.typed.tolist())
        missing = [i for i in range(len(request.pixels)) if i not in typed]
        if missing:
            raise RequestError(f'points: {", ".join(str(i) for i in missing)} have no road '
                               f'x, y; type them or delete the points before saving')
        try:
            cal = self._solve(request)
        except ValueError as err:
            raise RequestError(f'nothing saved: {err}') from err
        view = self._view(cal, request, 'points')
        targets = [(self.outputs.calibration, lambda p: save_calibration(cal, p)),
                   (self.outputs.points, lambda p: p.write_text(
                       points_csv_text(request.pixels, request.world), encoding='utf-8'))]
        if self.outputs.roi is not None and request.roi:
            targets.append((self.outputs.roi, lambda p: p.write_text(
                roi_params_text(list(request.roi)), encoding='utf-8')))
        with self._save_lock:
            for path, _ in targets:
                self._check_writable(path)
            written: list[str] = []
            for path, write in targets:
                try:
                    with atomic_output(path, overwrite=True) as tmp:  # checked above
                        write(tmp)
                except OSError as err:
                    raise RequestError(f'{_display(path)}: cannot write ({err.strerror or err});'
                                       f' written before it: {", ".join(written) or "none"}'
                                       ) from err
                written.append(_display(path))
        view['written'] = written
        return view

    def _check_writable(self, path: Path) -> None:
        """
        Refuse, before anything is written, an output that may not be written now.

        Parameters
        ----------
        path : pathlib.Path
            An output of :attr:`outputs`.

        Raises
        ------
        RequestError
            If it now resolves outside the working directory without having
            been named on the command line, or exists and may not be replaced.

        """
        try:
            output_path(path, path in self.outputs.given, 'output')
            check_overwrite(path, self.outputs.overwrite
                            or path.resolve() in self.outputs.replaceable)
        except (ValueError, FileExistsError) as err:
            raise RequestError(f'nothing saved: {err}') from err


# ------------------------------------------------------------------------ HTTP
def _is_loopback(host: str) -> bool:
    """
    Tell whether a bind address is a loopback address.

    Parameters
    ----------
    host : str
        Address or name.

    Returns
    -------
    bool
        True for 127.0.0.0/8, ::1 and ``localhost``.

    """
    if host == 'localhost':
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class PageServer(ThreadingHTTPServer):
    """
    The HTTP server of one :class:`CalibrationPage`.

    Parameters
    ----------
    page : CalibrationPage
        What it serves.
    host : str
        Bind address (default 127.0.0.1).
    port : int
        Port (0: any free one).
    quiet : bool
        No log line per refused request.

    """

    daemon_threads = True

    def __init__(self, page: CalibrationPage, host: str = DEFAULT_HOST,
                 port: int = DEFAULT_PORT, quiet: bool = False) -> None:
        self.page = page
        self.quiet = quiet
        super().__init__((host, port), _Handler)
        self.port = self.server_address[1]
        self.loopback = _is_loopback(host)
        # Bound to loopback, only these Host headers are answered: a web page
        # elsewhere cannot reach the server through a name it controls (DNS
        # rebinding).
        self.allowed_hosts = {f'{name}:{self.port}' for name in
                              ('127.0.0.1', 'localhost', '[::1]', host)}

    @property
    def url(self) -> str:
        """
        Return the address of the page.

        Returns
        -------
        str
            ``http://HOST:PORT/``.

        """
        host = self.server_address[0]
        return f'http://{"127.0.0.1" if host in ("0.0.0.0", "") else host}:{self.port}/'


class _Handler(BaseHTTPRequestHandler):
    """Routes the page's requests; every refusal is a JSON ``{"error": reason}``."""

    server: PageServer
    server_version = 'vspeed-calibrate-page'
    _CSP = ("default-src 'none'; img-src 'self'; connect-src 'self'; "
            "script-src 'unsafe-inline'; style-src 'unsafe-inline'; base-uri 'none'; "
            "form-action 'none'; frame-ancestors 'none'")

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - base name
        """Log nothing per request (refusals are logged by :meth:`_refuse`)."""

    def _send(self, status: int, body: bytes, content_type: str) -> None:
        self.send_response(status)
        self.send_header('Content-Type', content_type)
        self.send_header('Content-Length', str(len(body)))
        self.send_header('Cache-Control', 'no-store')
        self.send_header('X-Content-Type-Options', 'nosniff')
        if content_type.startswith('text/html'):
            self.send_header('Content-Security-Policy', self._CSP)
        self.end_headers()
        if self.command != 'HEAD':
            self.wfile.write(body)

    def _json(self, status: int, value: Any) -> None:
        self._send(status, json.dumps(value, allow_nan=False).encode('utf-8'),
                   'application/json; charset=utf-8')

    def _refuse(self, status: int, reason: str) -> None:
        if not self.server.quiet:
            print(f'calibrate: {self.command} {urlsplit(self.path).path}: {reason}',
                  file=sys.stderr, flush=True)
        self._json(status, {'error': reason})

    def _host_ok(self) -> bool:
        if not self.server.loopback:
            return True
        if self.headers.get('Host', '') not in self.server.allowed_hosts:
            self._refuse(HTTPStatus.BAD_REQUEST, f'Host header {self.headers.get("Host")!r} '
                         'is not the address of this server')
            return False
        return True

    def do_GET(self) -> None:  # noqa: N802 - http.server's name
        """Serve the page, the state and the frames."""
        if not self._host_ok():
            return
        url = urlsplit(self.path)
        try:
            if url.path == '/':
                self._send(HTTPStatus.OK, PAGE_HTML.encode('utf-8'), 'text/html; charset=utf-8')
            elif url.path == '/favicon.ico':
                self.send_response(HTTPStatus.NO_CONTENT)
                self.end_headers()
            elif url.path == '/api/state':
                self._json(HTTPStatus.OK, self.server.page.state())
            elif url.path == '/api/frame':
                query = parse_qs(url.query, max_num_fields=4)
                values = query.get('index', ['0'])
                if len(values) != 1 or not values[0].isdigit() or len(values[0]) > 9:
                    raise RequestError(f'index: expected one frame number, got {values}')
                self._send(HTTPStatus.OK, self.server.page.source.png(int(values[0])),
                           'image/png')
            else:
                self._refuse(HTTPStatus.NOT_FOUND, f'no such page {url.path!r}')
        except RequestError as err:
            self._refuse(HTTPStatus.BAD_REQUEST, str(err))
        except ValueError as err:  # query string with too many fields
            self._refuse(HTTPStatus.BAD_REQUEST, f'request: {err}')

    do_HEAD = do_GET

    def do_POST(self) -> None:  # noqa: N802 - http.server's name
        """Answer ``/api/solve`` and ``/api/save``."""
        if not self._host_ok():
            return
        url = urlsplit(self.path)
        handlers = {'/api/solve': self.server.page.solve, '/api/save': self.server.page.save}
        if url.path not in handlers:
            self._refuse(HTTPStatus.NOT_FOUND, f'no such API {url.path!r}')
            return
        try:
            origin = self.headers.get('Origin')
            if origin is not None and origin != f'http://{self.headers.get("Host")}':
                raise RequestError(f'Origin {origin!r} is not this page')
            content_type = self.headers.get('Content-Type', '').split(';')[0].strip()
            if content_type != 'application/json':
                raise RequestError(f'Content-Type: expected application/json, got '
                                   f'{content_type!r}')
            length = self.headers.get('Content-Length', '')
            if not length.isdigit():
                raise RequestError('Content-Length: missing or not a number')
            if int(length) > MAX_BODY_BYTES:
                raise RequestError(f'request: body of {int(length)} bytes, at most '
                                   f'{MAX_BODY_BYTES} are accepted')
            body = parse_body(self.rfile.read(int(length)))
            result = handlers[url.path](body)
        except RequestError as err:
            self.close_connection = True
            self._refuse(HTTPStatus.BAD_REQUEST, str(err))
            return
        except Exception as err:  # noqa: B902 - one line to the page and the log, no traceback
            self._refuse(HTTPStatus.INTERNAL_SERVER_ERROR,
                         f'internal error ({type(err).__name__}: {err})')
            return
        if url.path == '/api/save' and not self.server.quiet:
            print(f'calibrate: wrote {", ".join(result["written"])}', file=sys.stderr,
                  flush=True)
        self._json(HTTPStatus.OK, result)


# ------------------------------------------------------------------------ command
def _start(args: argparse.Namespace, source: FrameSource) -> tuple:
    """
    Read the calibration, intrinsics, points and ROI the page starts from.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.
    source : FrameSource
        The clip.

    Returns
    -------
    tuple
        ``(intrinsics, start, shown)`` for :class:`CalibrationPage`.

    Raises
    ------
    ValueError
        Naming the file that cannot be read or does not fit the clip.

    """
    intrinsics, shown, start = None, None, {}
    if args.calibration:
        cal = load_calibration(args.calibration)
        try:
            check_image_size(cal, source.width, source.height)
        except ValueError as err:
            raise ValueError(f'{args.calibration}: {err} ({args.input})') from err
        intrinsics = cal.intrinsics
        if cal.ground_pixels is not None:
            start['points'] = [{'pixel': p.tolist(), 'world': w.tolist()}
                               for p, w in zip(cal.ground_pixels, cal.ground_world)]
        elif cal.camera is not None:
            shown = cal
        if cal.reference is not None:
            start['reference'] = {'pixels': cal.reference.pixels.tolist(),
                                  'meters': cal.reference.meters}
    if args.intrinsics:
        intrinsics = load_intrinsics(args.intrinsics)
    points = Path(args.points or DEFAULT_POINTS)
    if points.is_file():
        pixels, world = read_points_csv(str(points))
        start['points'] = [{'pixel': p.tolist(), 'world': w.tolist()}
                           for p, w in zip(pixels, world)]
    if args.roi_output and Path(args.roi_output).is_file():
        roi = load_params_yaml(args.roi_output)['blobs.roi']
        start['roi'] = np.asarray(roi, dtype=np.float64).reshape(-1, 2).tolist()
    return intrinsics, start, shown


def cmd_page(args: argparse.Namespace) -> int:
    """
    Run ``calibrate page``: serve the page until Ctrl-C.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        Exit status (0 after Ctrl-C).

    """
    if not 0 <= args.port <= 65535:
        raise ValueError(f'--port: must be 0..65535, got {args.port}')
    require_positive(args.tolerance_px, f'--tolerance-px: must be positive, got '
                     f'{args.tolerance_px}')
    calibration = output_path(args.output or DEFAULT_OUTPUT, args.output is not None,
                              '--output')
    points = output_path(args.points or DEFAULT_POINTS, args.points is not None, '--points')
    roi = None if args.roi_output is None else output_path(args.roi_output, True,
                                                           '--roi-output')
    given = [p for p, arg in ((calibration, args.output), (points, args.points),
                              (roi, args.roi_output)) if arg is not None]
    if len({p.resolve() for p in (calibration, points, roi) if p is not None}) != \
            3 - (roi is None):
        raise ValueError('--output/--points/--roi-output: two outputs are the same file')
    source = FrameSource(args.input)
    intrinsics, start, shown = _start(args, source)
    started_from = [Path(p) for p in (args.calibration, points, roi) if p is not None]
    outputs = PageOutputs(calibration, points, roi, given=frozenset(given),
                          overwrite=args.force,
                          replaceable=frozenset(p.resolve() for p in started_from
                                                if p.is_file()))
    for path in outputs.paths():
        if path.exists() and not (args.force or path.resolve() in outputs.replaceable):
            print(f'calibrate: warning: {_display(path)} exists; Save will not replace it '
                  f'without --force', file=sys.stderr)
    page = CalibrationPage(source, outputs, intrinsics=intrinsics, start=start, shown=shown,
                           tolerance_px=args.tolerance_px)
    if not _is_loopback(args.host):
        print(f'calibrate: warning: serving on {args.host}, not only this machine: anyone '
              f'who can reach port {args.port} can see the frames and save the '
              f'calibration', file=sys.stderr, flush=True)
    try:
        server = PageServer(page, args.host, args.port)
    except OSError as err:
        raise ValueError(f'--host/--port: cannot listen on {args.host}:{args.port} '
                         f'({err.strerror or err})') from err
    mode = 'pose from points' if intrinsics is not None else 'homography (no intrinsics)'
    print(f'calibrate: {source.path.name}: {source.width}x{source.height}, '
          f'{source.count} frame(s), {mode}; Save writes '
          f'{", ".join(_display(p) for p in outputs.paths())}', file=sys.stderr)
    print(f'calibrate: open {server.url} (Ctrl-C to stop)', file=sys.stderr, flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print('calibrate: stopped', file=sys.stderr)
    finally:
        server.server_close()
        source.close()
    return 0


def add_page_parser(sub: Any) -> None:
    """
    Register the ``page`` sub-command of ``calibrate``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The sub-command set of the ``calibrate`` parser.

    """
    p = sub.add_parser(
        'page', help='calibrate by clicking, on a local web page',
        description='Serve a page (on 127.0.0.1 by default) showing a frame of the clip: '
        'click ground points and type their road x, y; the calibration is solved as '
        '"calibrate road" solves it after every change and the road grid, horizon, '
        'camera height and pitch and the error of each point are redrawn. Save writes the '
        'calibration file and the points CSV named here, nothing else.',
        epilog='Open the printed address in a browser (over SSH: ssh -L 8765:127.0.0.1:8765 '
        'HOST). Without --intrinsics or a --calibration holding them, the road is a plane '
        'homography.')
    p.add_argument('input', metavar='VIDEO_OR_IMAGE', help='a clip or a frame of the camera')
    p.add_argument('--calibration', metavar='ROAD.yaml',
                   help='calibration to start from (its intrinsics, points, reference)')
    p.add_argument('--intrinsics', metavar='CAMERA.yaml',
                   help='intrinsics from "calibrate intrinsics" (solves the pose)')
    p.add_argument('-o', '--output', metavar='ROAD.yaml',
                   help=f'calibration file Save writes (default {DEFAULT_OUTPUT})')
    p.add_argument('--points', metavar='POINTS.csv',
                   help=f'ground points CSV u,v,x,y: read at start if it exists, written by '
                   f'Save (default {DEFAULT_POINTS})')
    p.add_argument('--roi-output', metavar='ROI.yaml',
                   help='parameter file setting blobs.roi that Save writes when a region '
                   'of interest is drawn (read at start if it exists)')
    p.add_argument('--force', action='store_true',
                   help='let Save replace files that existed before it ran')
    p.add_argument('--tolerance-px', type=float, default=2.0,
                   help='a point predicted by the others within this many pixels always '
                   'agrees (default 2)')
    p.add_argument('--host', default=DEFAULT_HOST,
                   help='address to listen on (default 127.0.0.1: this machine only; '
                   'anything else is reachable from the network, with a warning)')
    p.add_argument('--port', type=int, default=DEFAULT_PORT,
                   help=f'port (default {DEFAULT_PORT}; 0: any free port)')
    p.set_defaults(func=cmd_page)
