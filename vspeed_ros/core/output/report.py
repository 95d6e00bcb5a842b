"""
Per-vehicle reports: JSON, CSV, text tables and the accuracy table.

The JSON of ``DESIGN.md``, a CSV row per vehicle, the table ``estimate``
prints and the accuracy table against measured (true) speeds.

Report JSON (the design's schema; keys after ``trajectory`` and the
top-level ``units`` / ``stamps`` are additions)::

    {"source": str, "fps": float, "frames": int,
     "calibration": {"mode": str, "reprojection_error_px": float|null} | null,
     "units": "m" | "px", "stamps": {"accepted": int, "duplicate": int, ...},
     "vehicles": [{"id", "first_frame", "last_frame", "n_frames", "first_stamp",
                   "last_stamp", "distance_m", "duration_s", "speed_mps", "speed_kmh",
                   "heading_deg", "speed_interval_mps": [low, high] | null,
                   "trajectory": [{"frame", "t", "u", "v", "x", "y", "speed_mps",
                                   "speed_sigma_mps", "stable", "measured"}],
                   "speed_path_mps", "speed_fit_mps", "speed_method", "n_measured"}]}

``distance_m``, ``duration_s``, ``speed_*`` and ``heading_deg`` are over the
well-measured span; ``first_/last_stamp`` and ``first_/last_frame`` over the
whole track. Numbers that do not exist (a too-short span) are ``null``.
Without a calibration ``units`` is ``"px"`` and every ``_m`` / ``_mps`` value
is in pixels and px/s (``speed_kmh`` is then null).

Files are written atomically (a temporary file in the same folder, then
:func:`os.replace`), and an existing file is only replaced when this process
wrote it or the caller says ``overwrite=True``.
"""

import csv
import io
import json
import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from vspeed_ros.core.formats.text_files import read_text_file
from vspeed_ros.core.output.output_files import write_text_atomic
from vspeed_ros.core.tracking.speed import heading_degrees, SpeedEstimate
from vspeed_ros.core.tracking.tracking import TrackHistory

MPS_TO_KMH = 3.6

#: Keys of a report, a vehicle and a trajectory point, with their JSON types
#: (``None`` in a tuple: the value may be null).
REPORT_KEYS = {'source': (str,), 'fps': (float, int, None), 'frames': (int,),
               'calibration': (dict, None), 'vehicles': (list,)}
CALIBRATION_KEYS = {'mode': (str,), 'reprojection_error_px': (float, int, None)}
VEHICLE_KEYS = {'id': (int,), 'first_frame': (int,), 'last_frame': (int,),
                'n_frames': (int,), 'first_stamp': (float, int), 'last_stamp': (float, int),
                'distance_m': (float, int, None), 'duration_s': (float, int, None),
                'speed_mps': (float, int, None), 'speed_kmh': (float, int, None),
                'heading_deg': (float, int, None), 'speed_interval_mps': (list, None),
                'trajectory': (list,)}
POINT_KEYS = {'frame': (int,), 't': (float, int), 'u': (float, int), 'v': (float, int),
              'x': (float, int, None), 'y': (float, int, None),
              'speed_mps': (float, int, None), 'speed_sigma_mps': (float, int, None),
              'stable': (bool,)}

#: Columns of the per-vehicle CSV.
CSV_COLUMNS = ('id', 'first_frame', 'last_frame', 'n_frames', 'first_stamp', 'last_stamp',
               'distance_m', 'duration_s', 'speed_mps', 'speed_kmh', 'heading_deg',
               'speed_path_mps', 'speed_fit_mps', 'speed_method', 'n_measured')


def _num(value: float, digits: int = 4) -> float | None:
    """Return a rounded finite float, or None for NaN / infinity."""
    value = float(value)
    return round(value, digits) if math.isfinite(value) else None


def vehicle_record(history: TrackHistory, estimate: SpeedEstimate,
                   units: str = 'm') -> dict[str, Any]:
    """
    Return one vehicle of the report.

    Parameters
    ----------
    history : TrackHistory
        The vehicle's track.
    estimate : SpeedEstimate
        Its speed over the well-measured span
        (:func:`vspeed_ros.core.tracking.speed.vehicle_speed`).
    units : str
        ``'m'`` (road metres) or ``'px'`` (image space); km/h only for metres.

    Returns
    -------
    dict
        The vehicle's report entry, JSON-ready.

    """
    a = history.arrays()
    trajectory = [{'frame': int(f), 't': _num(t, 6), 'u': _num(u, 2), 'v': _num(v, 2),
                   'x': _num(x), 'y': _num(y), 'speed_mps': _num(s),
                   'speed_sigma_mps': _num(sd), 'stable': bool(st), 'measured': bool(m)}
                  for f, t, u, v, x, y, s, sd, st, m in zip(
                      a['frame'], a['t'], a['u'], a['v'], a['x'], a['y'], a['speed'],
                      a['speed_sigma'], a['stable'], a['measured'])]
    kmh = estimate.speed * MPS_TO_KMH if units == 'm' else float('nan')
    low, high = estimate.interval
    return {
        'id': int(history.track_id),
        'first_frame': int(a['frame'][0]), 'last_frame': int(a['frame'][-1]),
        'n_frames': int(len(a['frame'])),
        'first_stamp': _num(a['t'][0], 6), 'last_stamp': _num(a['t'][-1], 6),
        'distance_m': _num(estimate.distance), 'duration_s': _num(estimate.duration),
        'speed_mps': _num(estimate.speed), 'speed_kmh': _num(kmh),
        'heading_deg': _num(heading_degrees(estimate.heading), 2),
        'speed_interval_mps': None if not math.isfinite(low + high) else [_num(low), _num(high)],
        'trajectory': trajectory,
        'speed_path_mps': _num(estimate.speed_path), 'speed_fit_mps': _num(estimate.speed_fit),
        'speed_method': estimate.method, 'n_measured': int(estimate.n_measured),
    }


def build_report(source: str, fps: float | None, frames: int,
                 calibration: Mapping[str, Any] | None, vehicles: Iterable[Mapping[str, Any]],
                 *, units: str = 'm', stamps: Mapping[str, int] | None = None
                 ) -> dict[str, Any]:
    """
    Assemble a report.

    Parameters
    ----------
    source : str
        The input (file, folder, glob, bag and topic, or ROS topic).
    fps : float or None
        Frame rate (frames per second of stamp time), or None if unknown.
    frames : int
        Number of input frames read.
    calibration : mapping or None
        ``{'mode': ..., 'reprojection_error_px': ...}``, None without one.
    vehicles : iterable of dict
        Entries from :func:`vehicle_record`; sorted by id.
    units : str
        ``'m'`` or ``'px'``.
    stamps : mapping, optional
        Frames accepted and dropped for their stamps, by verdict.

    Returns
    -------
    dict
        The report, valid for :func:`validate_report`.

    """
    cal = None
    if calibration is not None:
        cal = {'mode': str(calibration['mode']),
               'reprojection_error_px': _num(calibration.get('reprojection_error_px',
                                                             float('nan')))}
    report = {'source': str(source), 'fps': None if fps is None else _num(fps),
              'frames': int(frames), 'calibration': cal,
              'vehicles': sorted((dict(v) for v in vehicles), key=lambda v: v['id']),
              'units': units}
    if stamps is not None:
        report['stamps'] = {str(k): int(v) for k, v in stamps.items()}
    return report


def _check_keys(obj: Any, keys: Mapping[str, tuple], where: str) -> None:
    if not isinstance(obj, dict):
        raise ValueError(f'report: {where} is not an object')
    for key, types in keys.items():
        if key not in obj:
            raise ValueError(f'report: {where} has no {key!r}')
        value = obj[key]
        if value is None:
            if None not in types:
                raise ValueError(f'report: {where}.{key} is null')
            continue
        allowed = tuple(t for t in types if t is not None)
        if (isinstance(value, bool) and bool not in allowed) or not isinstance(value, allowed):
            raise ValueError(f'report: {where}.{key} has type {type(value).__name__}')


def validate_report(report: Mapping[str, Any]) -> None:
    """
    Check a report against the schema of ``DESIGN.md``.

    Parameters
    ----------
    report : mapping
        A parsed report.

    Raises
    ------
    ValueError
        Naming the first key that is missing or of the wrong type.

    """
    _check_keys(report, REPORT_KEYS, 'top level')
    if report['calibration'] is not None:
        _check_keys(report['calibration'], CALIBRATION_KEYS, 'calibration')
    for i, vehicle in enumerate(report['vehicles']):
        _check_keys(vehicle, VEHICLE_KEYS, f'vehicles[{i}]')
        if vehicle['n_frames'] != len(vehicle['trajectory']):
            raise ValueError(f'report: vehicles[{i}].n_frames is not the trajectory length')
        for j, point in enumerate(vehicle['trajectory']):
            _check_keys(point, POINT_KEYS, f'vehicles[{i}].trajectory[{j}]')


def write_report_json(path: str | Path, report: Mapping[str, Any], *,
                      overwrite: bool = False) -> Path:
    """
    Write a report as JSON, atomically.

    Parameters
    ----------
    path : str or pathlib.Path
        Output file; folders are created.
    report : mapping
        From :func:`build_report`.
    overwrite : bool
        Replace an existing file this process did not write.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    FileExistsError
        When the file exists, was not written by this process and
        ``overwrite`` is False.

    """
    text = json.dumps(report, indent=1, allow_nan=False) + '\n'
    return write_text_atomic(path, text, overwrite)


def vehicles_csv_text(report: Mapping[str, Any], *, header: bool = True) -> str:
    """
    Return the per-vehicle CSV of a report, one row per vehicle.

    Parameters
    ----------
    report : mapping
        From :func:`build_report`.
    header : bool
        Start with the header line :data:`CSV_COLUMNS` (False: rows to
        append to a file that has it).

    Returns
    -------
    str
        CSV text; empty cells for null.

    """
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator='\n')
    if header:
        writer.writerow(CSV_COLUMNS)
    for vehicle in report['vehicles']:
        writer.writerow(['' if vehicle.get(c) is None else vehicle.get(c)
                         for c in CSV_COLUMNS])
    return buffer.getvalue()


def write_vehicles_csv(path: str | Path, report: Mapping[str, Any], *,
                       overwrite: bool = False) -> Path:
    """
    Write the per-vehicle CSV of a report, atomically.

    Parameters
    ----------
    path : str or pathlib.Path
        Output file.
    report : mapping
        From :func:`build_report`.
    overwrite : bool
        Replace an existing file this process did not write.

    Returns
    -------
    pathlib.Path
        The path written.

    """
    return write_text_atomic(path, vehicles_csv_text(report), overwrite)


def _fmt(value: Any, spec: str) -> str:
    return '-' if value is None else format(value, spec)


def format_vehicle_table(report: Mapping[str, Any], *, hide_unmeasured: bool = True) -> str:
    """
    Return the per-vehicle table printed by ``estimate``.

    Parameters
    ----------
    report : mapping
        From :func:`build_report`.
    hide_unmeasured : bool
        Leave out tracks without a speed (no well-measured span: clipped
        all along, or too short), counting them on a last line instead.

    Returns
    -------
    str
        One header line and one line per vehicle: id, heading, speed
        (km/h and m/s, or px/s), distance, duration and frames.

    """
    px = report.get('units') == 'px'
    unit, dist = ('px/s', 'px') if px else ('m/s', 'm')
    lines = [f'{"id":>4} {"heading":>8} {"km/h":>7} {unit:>8} {dist:>8} {"s":>6} '
             f'{"frames":>6}']
    hidden = 0
    for v in report['vehicles']:
        if hide_unmeasured and v['speed_mps'] is None:
            hidden += 1
            continue
        lines.append(f'{v["id"]:>4} {_fmt(v["heading_deg"], "7.1f")}\u00b0 '
                     f'{_fmt(v["speed_kmh"], "7.1f")} {_fmt(v["speed_mps"], "8.2f")} '
                     f'{_fmt(v["distance_m"], "8.1f")} {_fmt(v["duration_s"], "6.2f")} '
                     f'{v["n_frames"]:>6}')
    if hidden:
        lines.append(f'({hidden} more tracks without a well-measured span, in the report)')
    return '\n'.join(lines)


# -- truth and the accuracy table ----------------------------------------------------

_ID_COLUMNS = ('id', 'vehicle_id', 'vehicle')
_START_COLUMNS = ('t_start', 'start_s', 't0', 'enter_t', 'first_stamp', 'start')
_END_COLUMNS = ('t_end', 'end_s', 't1', 'exit_t', 'last_stamp', 'end')
_MPS_COLUMNS = ('speed_mps', 'measured_mps', 'true_speed_mps')
_KMH_COLUMNS = ('speed_kmh', 'measured_kmh', 'true_speed_kmh')
_HEADING_COLUMNS = ('heading_deg',)
_FIRST_FRAME_COLUMNS = ('first_frame', 'frame_start')
_LAST_FRAME_COLUMNS = ('last_frame', 'frame_end')


def _pick(header: Sequence[str], names: Sequence[str]) -> str | None:
    return next((name for name in names if name in header), None)


def read_truth_csv(path: str | Path) -> list[dict[str, float]]:
    """
    Read measured (true) speeds: one row per vehicle.

    Parameters
    ----------
    path : str or pathlib.Path
        CSV with a header. A speed column (``speed_mps`` or ``speed_kmh``;
        ``measured_`` and ``true_speed_`` prefixes too) and either an ``id``
        column (the report's vehicle ids) or a time window (``t_start`` and
        ``t_end`` in seconds of stamp time; ``enter_t`` / ``exit_t`` and
        ``first_stamp`` / ``last_stamp`` too) or a frame window
        (``first_frame``, ``last_frame``: the ``truth.csv`` of ``simulate``);
        ``heading_deg`` is used when present to tell vehicles of one time
        apart.

    Returns
    -------
    list of dict
        ``{'truth_id', 'id', 'speed_mps', 't_start', 't_end', 'f_start',
        'f_end', 'heading_deg'}`` per row (NaN where absent).

    Raises
    ------
    ValueError
        Naming the file: unreadable, no speed column, neither id nor time
        window, or a value that is not a number.

    """
    path = Path(path)
    text = read_text_file(path, 'truth file')
    reader = csv.DictReader(io.StringIO(text))
    header = [h.strip() for h in (reader.fieldnames or [])]
    reader.fieldnames = header
    mps, kmh = _pick(header, _MPS_COLUMNS), _pick(header, _KMH_COLUMNS)
    id_col = _pick(header, _ID_COLUMNS)
    start, end = _pick(header, _START_COLUMNS), _pick(header, _END_COLUMNS)
    heading = _pick(header, _HEADING_COLUMNS)
    f_start, f_end = _pick(header, _FIRST_FRAME_COLUMNS), _pick(header, _LAST_FRAME_COLUMNS)
    if mps is None and kmh is None:
        raise ValueError(f'{path}: no speed column (speed_mps or speed_kmh)')
    if id_col is None and (start is None or end is None) and (f_start is None or f_end is None):
        raise ValueError(f'{path}: needs an id column, a time window (t_start, t_end) or a '
                         f'frame window (first_frame, last_frame)')
    rows = []
    for line, row in enumerate(reader, start=2):
        try:
            def value(col: str | None) -> float:
                cell = (row.get(col) or '').strip() if col else ''
                return float(cell) if cell else float('nan')
            speed = value(mps) if mps else value(kmh) / MPS_TO_KMH
            rows.append({'truth_id': value(id_col) if id_col else float(len(rows) + 1),
                         'id': value(id_col), 'speed_mps': speed,
                         't_start': value(start), 't_end': value(end),
                         'f_start': value(f_start), 'f_end': value(f_end),
                         'heading_deg': value(heading)})
        except ValueError as err:
            raise ValueError(f'{path}: line {line}: not a number ({err})') from err
    return rows


def read_truth_json(path: str | Path) -> list[dict[str, Any]]:
    """
    Read the per-frame truth of a rendered scene (``simulate``'s ``truth.json``).

    Parameters
    ----------
    path : str or pathlib.Path
        JSON with ``vehicles``: each an ``id``, ``speed_mps``,
        ``heading_deg`` and ``frames`` (``frame``, ``x``, ``y``,
        ``speed_mps`` per frame).

    Returns
    -------
    list of dict
        As :func:`read_truth_csv`, plus ``track``: ``{frame: (x, y,
        speed_mps)}``; vehicles are then matched by position.

    Raises
    ------
    ValueError
        Naming the file: unreadable, not JSON or without that layout.

    """
    path = Path(path)
    try:
        document = json.loads(path.read_text())
    except OSError as err:
        raise ValueError(f'{path}: cannot read truth file ({err.strerror})') from err
    except json.JSONDecodeError as err:
        raise ValueError(f'{path}: not valid JSON ({err})') from err
    nan = float('nan')
    rows = []
    try:
        for vehicle in document['vehicles']:
            track = {int(f['frame']): (float(f['x']), float(f['y']), float(f['speed_mps']))
                     for f in vehicle['frames']}
            speed = vehicle.get('speed_mps')
            rows.append({'truth_id': float(vehicle['id']), 'id': nan,
                         'speed_mps': nan if speed is None else float(speed),
                         't_start': nan, 't_end': nan, 'f_start': float(min(track, default=0)),
                         'f_end': float(max(track, default=0)),
                         'heading_deg': float(vehicle.get('heading_deg', nan)), 'track': track})
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f'{path}: not a truth file with vehicles and frames ({err!r})') from err
    return rows


def read_truth(path: str | Path) -> list[dict[str, Any]]:
    """
    Read measured speeds: :func:`read_truth_json` for ``.json``, else CSV.

    Parameters
    ----------
    path : str or pathlib.Path
        Truth file.

    Returns
    -------
    list of dict
        One row per true vehicle.

    """
    if Path(path).suffix.lower() == '.json':
        return read_truth_json(path)
    return read_truth_csv(path)


def _track_distance(vehicle: Mapping[str, Any], track: Mapping[int, tuple]) -> float:
    """Return the median road distance of a vehicle from a true track (inf if apart)."""
    gaps = [math.hypot(p['x'] - track[p['frame']][0], p['y'] - track[p['frame']][1])
            for p in vehicle['trajectory']
            if p['measured'] and p['frame'] in track and p['x'] is not None]
    return float(np.median(gaps)) if len(gaps) >= 3 else math.inf


def _true_speed(vehicle: Mapping[str, Any], row: Mapping[str, Any]) -> float:
    """Return the true speed over the vehicle's measured frames, or the row's speed."""
    track = row.get('track')
    if track:
        speeds = [track[p['frame']][2] for p in vehicle['trajectory']
                  if p['measured'] and p['frame'] in track]
        if speeds:
            return float(np.mean(speeds))
    return row['speed_mps']


def _heading_gap(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def match_truth(vehicles: Sequence[Mapping[str, Any]],
                truth: Sequence[Mapping[str, float]]) -> list[tuple[int, int | None]]:
    """
    Pair truth rows with report vehicles.

    Parameters
    ----------
    vehicles : sequence of dict
        Report vehicles.
    truth : sequence of dict
        From :func:`read_truth_csv`.

    Returns
    -------
    list of tuple
        ``(truth index, vehicle index or None)`` for every truth row. With
        per-frame true positions (:func:`read_truth_json`), a Hungarian
        assignment minimising the median distance between the vehicle's
        measured positions and the true ones. Else with time (or frame)
        windows, a Hungarian assignment maximising the
        overlap of the truth window with the vehicle's ``[first_stamp,
        last_stamp]`` (``[first_frame, last_frame]``); pairs must overlap,
        and headings, when known, agree within 45 degrees. Without windows,
        by id.

    """
    def has(a: str, b: str) -> bool:
        return bool(truth) and all(math.isfinite(r[a]) and math.isfinite(r[b]) for r in truth)

    if truth and vehicles and all(r.get('track') for r in truth):
        dist = np.array([[_track_distance(v, r['track']) for v in vehicles] for r in truth])
        rows, cols = linear_sum_assignment(np.where(np.isfinite(dist), dist, 1e12))
        pairs = {int(r): int(c) for r, c in zip(rows, cols) if np.isfinite(dist[r, c])}
        return [(ti, pairs.get(ti)) for ti in range(len(truth))]
    if has('t_start', 't_end'):
        keys = ('t_start', 't_end', 'first_stamp', 'last_stamp')
    elif has('f_start', 'f_end'):
        keys = ('f_start', 'f_end', 'first_frame', 'last_frame')
    else:
        by_id = {v['id']: i for i, v in enumerate(vehicles)}
        return [(ti, by_id.get(int(r['id'])) if math.isfinite(r['id']) else None)
                for ti, r in enumerate(truth)]
    if not truth or not vehicles:
        return [(ti, None) for ti in range(len(truth))]
    overlap = np.zeros((len(truth), len(vehicles)))
    for ti, r in enumerate(truth):
        for vi, v in enumerate(vehicles):
            ov = min(r[keys[1]], v[keys[3]]) - max(r[keys[0]], v[keys[2]])
            h = v.get('heading_deg')
            if (math.isfinite(r['heading_deg']) and h is not None
                    and _heading_gap(r['heading_deg'], h) > 45.0):
                ov = 0.0
            overlap[ti, vi] = max(ov, 0.0)
    rows, cols = linear_sum_assignment(-overlap)
    pairs = {int(r): int(c) for r, c in zip(rows, cols) if overlap[r, c] > 0.0}
    return [(ti, pairs.get(ti)) for ti in range(len(truth))]


def accuracy_table(vehicles: Sequence[Mapping[str, Any]],
                   truth: Sequence[Mapping[str, float]]) -> dict[str, Any]:
    """
    Compare computed speeds with measured ones, as the seed's accuracy table.

    Parameters
    ----------
    vehicles : sequence of dict
        Report vehicles.
    truth : sequence of dict
        From :func:`read_truth`. With per-frame truth the measured speed
        is the true speed averaged over the vehicle's measured frames.

    Returns
    -------
    dict
        ``rows``: per truth row ``truth_id, id, measured_kmh, computed_kmh,
        abs_error_kmh, pct_error`` (None where no vehicle matched);
        ``summary``: ``mean, median, p95`` of ``abs_error_kmh`` and of
        ``pct_error`` over matched rows, and ``matched``, ``missed`` counts.

    """
    rows = []
    for ti, vi in match_truth(vehicles, truth):
        r = truth[ti]
        measured = (r['speed_mps'] if vi is None else _true_speed(vehicles[vi], r)) * MPS_TO_KMH
        row = {'truth_id': int(r['truth_id']), 'id': None, 'measured_kmh': _num(measured, 3),
               'computed_kmh': None, 'abs_error_kmh': None, 'pct_error': None}
        if vi is not None and vehicles[vi]['speed_mps'] is not None:
            computed = vehicles[vi]['speed_mps'] * MPS_TO_KMH
            err = abs(computed - measured)
            row.update(id=int(vehicles[vi]['id']), computed_kmh=_num(computed, 3),
                       abs_error_kmh=_num(err, 3),
                       pct_error=_num(100.0 * err / measured, 3) if measured else None)
        rows.append(row)
    summary: dict[str, Any] = {'matched': sum(r['id'] is not None for r in rows),
                               'missed': sum(r['id'] is None for r in rows)}
    for key in ('abs_error_kmh', 'pct_error'):
        values = np.array([r[key] for r in rows if r[key] is not None], np.float64)
        for stat, fn in (('mean', np.mean), ('median', np.median),
                         ('p95', lambda a: np.percentile(a, 95))):
            summary[f'{stat}_{key}'] = _num(fn(values), 3) if len(values) else None
    return {'rows': rows, 'summary': summary}


def format_accuracy_table(table: Mapping[str, Any]) -> str:
    """
    Return the accuracy table as text.

    Parameters
    ----------
    table : mapping
        From :func:`accuracy_table`.

    Returns
    -------
    str
        One line per truth row (measured, computed, |error|, % error) and
        the mean, median and 95th percentile of the errors.

    """
    lines = [f'{"truth":>5} {"id":>4} {"measured":>9} {"computed":>9} {"|error|":>8} '
             f'{"% error":>8}   (km/h)']
    for r in table['rows']:
        lines.append(f'{r["truth_id"]:>5} {_fmt(r["id"], "4d")} '
                     f'{_fmt(r["measured_kmh"], "9.2f")} {_fmt(r["computed_kmh"], "9.2f")} '
                     f'{_fmt(r["abs_error_kmh"], "8.2f")} {_fmt(r["pct_error"], "8.2f")}')
    s = table['summary']
    for stat in ('mean', 'median', 'p95'):
        lines.append(f'{stat:>10} {"":>19} {_fmt(s[f"{stat}_abs_error_kmh"], "9.2f")} '
                     f'{_fmt(s[f"{stat}_pct_error"], "8.2f")}')
    lines.append(f'matched {s["matched"]} of {s["matched"] + s["missed"]} vehicles')
    return '\n'.join(lines)
